"""Indoor textures: periodic albedo tiles for rooms and furniture, and the albedo of an indoor surface.

The tiles are :class:`~pipeline.synth.textures.Texture` objects (laid out in metres, mip-mapped) made from
the street world's FFT noise (:func:`~pipeline.synth.textures.fractal_noise`) and simple drawn patterns:
plaster, wallpaper, floor planks, ceramic tiles, carpet, ceiling tiles, wood grain, fabric weave, granite,
brushed metal, leaves, book spines, rugs and paintings. Most tiles are grey multipliers of the triangle's
colour (one tile serves every paint, carpet or fabric colour; fabrics may carry a print, by the triangle's
``param``); wood, leaves and paintings carry their own colour. Everything is a function of the seed.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from pipeline.synth.indoor_scene import EMISSIVE, IndoorMaterial
from pipeline.synth.meshes import Mesh, TriangleAttributes
from pipeline.synth.shading import tex_coords
from pipeline.synth.textures import Texture, fractal_noise

PAINTING_VARIANTS = 6
RUG_VARIANTS = 3
PRINT_VARIANTS = 4


def _grey(g: np.ndarray) -> np.ndarray:
    return np.repeat(np.clip(g, 0, 1)[:, :, None], 3, axis=2).astype(np.float32)


def _dots(rng: np.random.Generator, shape: tuple[int, int], density: float) -> np.ndarray:
    """Sparse single-texel dots (H, W) in {0, 1}."""
    return (rng.random(shape) < density).astype(np.float32)


# ----------------------------------------------------------------------------------------- walls, ceilings
def plaster_tile(rng: np.random.Generator, n: int = 512) -> np.ndarray:
    """Painted plaster (1 cm a texel): nearly flat, faint mottling and roller marks."""
    g = 0.9 + 0.03 * fractal_noise(rng, (n, n), 1.8, 3, n) + 0.015 * fractal_noise(rng, (n, n), 0.5, 1.5, 6)
    return _grey(g - 0.05 * _dots(rng, (n, n), 0.002))


def wallpaper_tile(rng: np.random.Generator, n: int = 256) -> np.ndarray:
    """Wallpaper (4 mm a texel, 1.02 m): stripes of two tones, thin lines and a lattice of small diamonds."""
    yy, xx = np.mgrid[0:n, 0:n]
    stripe = (xx // 32) % 2
    g = np.where(stripe == 0, 0.86, 0.74) + 0.02 * fractal_noise(rng, (n, n), 1.0, 2, 40)
    g = np.where(xx % 32 < 1, 0.6, g)
    cx, cy = (xx % 32) - 16, (yy % 48) - 24
    diamond = (np.abs(cx) + np.abs(cy) < 7) & (stripe == 1)
    return _grey(np.where(diamond, 0.95, g))


def ceiling_tile(rng: np.random.Generator, n: int = 512) -> np.ndarray:
    """Ceiling plaster (1 cm a texel): white, very faint mottling."""
    return _grey(0.93 + 0.015 * fractal_noise(rng, (n, n), 2.0, 3, n) - 0.04 * _dots(rng, (n, n), 0.001))


def ceiling_panels_tile(rng: np.random.Generator, n: int = 600) -> np.ndarray:
    """Suspended ceiling (5 mm a texel, 60 cm panels): perforated panels in a light metal grid."""
    yy, xx = np.mgrid[0:n, 0:n]
    g = 0.88 + 0.02 * fractal_noise(rng, (n, n), 1.5, 2, 120) - 0.35 * _dots(rng, (n, n), 0.03)
    grid = (yy % 120 < 3) | (xx % 120 < 3)
    return _grey(np.where(grid, 0.72, g))


# ----------------------------------------------------------------------------------------- floors
def wood_tile(rng: np.random.Generator, n: int = 512) -> np.ndarray:
    """Wood (2 mm a texel, 1.02 m): grain along u, growth bands and a few knots; brown, linear albedo."""
    grain = fractal_noise(rng, (n, n), 1.6, 2, n, stretch=(0.08, 1.0))  # long along the columns (u)
    fine = fractal_noise(rng, (n, n), 0.6, 1.5, 8, stretch=(0.2, 1.0))
    yy, xx = np.mgrid[0:n, 0:n]
    bands = np.sin(2 * np.pi * (yy / 23.0 + 0.8 * grain / 6))
    g = 1 + 0.2 * np.tanh(grain) + 0.08 * bands + 0.06 * fine
    for _ in range(3):  # knots: dark ellipses, 1-2 cm
        ky, kx = rng.integers(0, n, 2)
        dy, dx = (yy - ky + n // 2) % n - n // 2, (xx - kx + n // 2) % n - n // 2
        g = np.where((dy / 5.0) ** 2 + (dx / 10.0) ** 2 < 1, g * 0.55, g)
    base = np.array([0.50, 0.33, 0.19], np.float32)
    return np.clip(g[:, :, None] * base, 0, 1).astype(np.float32)


def planks_tile(rng: np.random.Generator, plank_px: int = 28, rows: int = 20, joint_px: int = 280) -> np.ndarray:
    """Floor planks (5 mm a texel: 14 cm wide, 1.4 m long, along u) in staggered rows, each its own tone."""
    n_v, n_u = plank_px * rows, 2 * joint_px
    wood = wood_tile(rng, 512)
    yy, xx = np.mgrid[0:n_v, 0:n_u]
    row = yy // plank_px
    offset = rng.integers(0, joint_px, rows)
    along = (xx - offset[row]) % n_u
    plank = along // joint_px
    tone = 0.75 + 0.5 * rng.random((rows, 2))
    shift = rng.integers(0, 512, (rows, 2, 2))
    img = wood[(yy + shift[row, plank, 0]) % 512, (along + shift[row, plank, 1]) % 512] * tone[row, plank][:, :, None]
    seam = ((yy % plank_px) < 1) | ((along % joint_px) < 1)
    img[seam] *= 0.45
    return np.clip(img, 0, 1).astype(np.float32)


def floor_tiles_tile(rng: np.random.Generator, tile_px: int = 80, count: int = 6) -> np.ndarray:
    """Ceramic floor tiles (5 mm a texel: 40 cm), grout lines, per-tile tone and faint veins."""
    n = tile_px * count
    yy, xx = np.mgrid[0:n, 0:n]
    tone = 0.88 + 0.1 * rng.random((count, count))
    veins = np.abs(fractal_noise(rng, (n, n), 1.8, 3, n // 2))
    g = tone[yy // tile_px, xx // tile_px] - 0.08 * np.exp(-veins * 6) + 0.015 * fractal_noise(rng, (n, n), 0.5, 1.5, 5)
    grout = ((yy % tile_px) < 2) | ((xx % tile_px) < 2)
    return _grey(np.where(grout, 0.5, g))


def carpet_tile(rng: np.random.Generator, n: int = 256) -> np.ndarray:
    """Carpet (3 mm a texel): fine pile, a little mottling."""
    g = 0.7 + 0.12 * fractal_noise(rng, (n, n), 0.3, 1.5, 4) + 0.05 * fractal_noise(rng, (n, n), 2.0, 8, n)
    return _grey(g)


def rug_tile(rng: np.random.Generator, variant: int, n: int = 256) -> np.ndarray:
    """A rug (4 mm a texel, 1.02 m): 0 stripes, 1 diamonds, 2 a check, in three tones; pile noise."""
    yy, xx = np.mgrid[0:n, 0:n]
    tones = np.sort(rng.uniform(0.25, 1.0, 3))
    if variant == 0:
        k = ((yy // 21) % 3)
    elif variant == 1:
        k = ((np.abs((xx % 64) - 32) + np.abs((yy % 64) - 32)) // 11) % 3
    else:
        k = ((xx // 32) + (yy // 32)) % 2 + ((xx % 32 < 4) | (yy % 32 < 4))
    g = tones[np.minimum(k, 2)] * (1 + 0.1 * fractal_noise(rng, (n, n), 0.3, 1.5, 4))
    return _grey(g)


# ----------------------------------------------------------------------------------------- furniture
def fabric_tile(rng: np.random.Generator, n: int = 256) -> np.ndarray:
    """Woven fabric (2 mm a texel): a two-texel weave, slubs and soft mottling."""
    yy, xx = np.mgrid[0:n, 0:n]
    weave = np.where((xx + yy) % 2 == 0, 0.06, -0.06)
    g = 0.82 + weave + 0.06 * fractal_noise(rng, (n, n), 1.0, 2, 30, stretch=(0.3, 1.0))
    return _grey(g + 0.04 * fractal_noise(rng, (n, n), 2.0, 10, n))


def pattern_tile(variant: int, n: int = 256) -> np.ndarray:
    """A print on fabric (4 mm a texel, 1.02 m), a multiplier in [0.55, 1]: 0 none, 1 stripes 8 cm apart, 2 a
    check of 8 cm, 3 dots 4 cm apart."""
    yy, xx = np.mgrid[0:n, 0:n]
    if variant == 1:
        g = np.where((xx % 21) < 7, 0.6, 1.0)
    elif variant == 2:
        g = np.where(((xx // 21) + (yy // 21)) % 2 == 0, 0.62, 1.0) * np.where((xx % 21 < 2) | (yy % 21 < 2), 0.9, 1.0)
    elif variant == 3:
        g = np.where(((xx % 10) - 5) ** 2 + ((yy % 10) - 5) ** 2 < 6, 0.55, 1.0)
    else:
        g = np.ones((n, n))
    return _grey(g)


def stone_tile(rng: np.random.Generator, n: int = 256) -> np.ndarray:
    """Granite (4 mm a texel): grains of dark and light mineral."""
    g = 0.55 + 0.18 * fractal_noise(rng, (n, n), 0.2, 1.5, 5)
    g = g - 0.35 * _dots(rng, (n, n), 0.05) + 0.3 * _dots(rng, (n, n), 0.03)
    return _grey(g)


def metal_tile(rng: np.random.Generator, n: int = 256) -> np.ndarray:
    """Brushed metal (4 mm a texel): fine streaks along u."""
    return _grey(0.62 + 0.05 * fractal_noise(rng, (n, n), 0.8, 1.5, n, stretch=(0.05, 1.0)))


def leaves_tile(rng: np.random.Generator, n: int = 256) -> np.ndarray:
    """Leaves of a house plant (5 mm a texel): clusters of green with dark gaps."""
    leaf = 1.0 / (1.0 + np.exp(-3.0 * fractal_noise(rng, (n, n), 1.0, 2, 24)))
    hue = 0.5 + 0.5 * np.tanh(fractal_noise(rng, (n, n), 2.0, 20, n))
    rgb = np.stack([0.06 + 0.08 * hue, 0.20 + 0.08 * hue, 0.05 + 0.03 * hue], axis=2) * (0.2 + 0.9 * leaf)[:, :, None]
    return rgb.astype(np.float32)


def spines_tile(rng: np.random.Generator, rows: int = 256, cols: int = 64) -> np.ndarray:
    """Book spines (1.25 mm a texel, v up from the book's foot): bands near foot and head, a title of dashes."""
    g = np.full((rows, cols), 0.78, np.float32) + 0.03 * fractal_noise(rng, (rows, cols), 1.0, 2, 16)
    g[12:16] = 0.35
    g[150:154] = 0.35
    xx = np.arange(cols)
    for r0 in (80, 96, 112):  # letters: dashes of varying length across the spine
        mask = ((xx + rng.integers(0, cols)) % 11) < rng.integers(4, 9)
        g[r0:r0 + 10, mask] = 1.0
    return _grey(g)


def painting_tile(rng: np.random.Generator, variant: int, n: int = 256) -> np.ndarray:
    """A painting (4 mm a texel, 1.02 m): 0-2 colour fields with brush texture, 3-5 blocks of flat colour."""
    yy, xx = np.mgrid[0:n, 0:n]
    palette = rng.uniform(0.05, 0.9, (4, 3))
    if variant < 3:
        a = np.tanh(fractal_noise(rng, (n, n), 3.0 - 0.4 * variant, 4, n))
        b = np.tanh(fractal_noise(rng, (n, n), 2.5, 4, n))
        w = np.stack([(a > 0) * (b > 0), (a > 0) * (b <= 0), (a <= 0) * (b > 0), (a <= 0) * (b <= 0)], -1)
        img = (w[..., None].astype(np.float32) * palette[None, None]).sum(2)
    else:
        img = np.empty((n, n, 3), np.float32)
        img[:] = palette[0]
        for _ in range(8 + 4 * variant):
            y0, x0 = rng.integers(0, n, 2)
            h, w2 = rng.integers(10, 90, 2)
            img[y0:y0 + h, x0:x0 + w2] = palette[rng.integers(1, 4)]
            img[y0:y0 + h, x0:x0 + 2] = 0.05
    strokes = fractal_noise(rng, (n, n), 0.8, 1.5, 12, stretch=(0.2, 1.0))
    return np.clip(img * (1 + 0.08 * strokes[:, :, None]), 0, 1).astype(np.float32)


# ----------------------------------------------------------------------------------------- bank, albedo
@dataclass(frozen=True)
class IndoorTextures:
    """The textures of the indoor world by name; ``paintings``, ``rugs`` and fabric ``prints`` by variant."""

    tex: dict
    paintings: tuple[Texture, ...]
    rugs: tuple[Texture, ...]
    prints: tuple[Texture, ...]

    def __getitem__(self, name: str) -> Texture:
        return self.tex[name]


@lru_cache(maxsize=2)
def indoor_textures(seed: int) -> IndoorTextures:
    """The indoor textures for ``seed`` (built once per process, about a second)."""
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence([seed, 7101]).spawn(16)]
    tex = {
        "plaster": Texture.from_tile(plaster_tile(rngs[0]), 0.01),
        "wallpaper": Texture.from_tile(wallpaper_tile(rngs[1]), 0.004),
        "ceiling": Texture.from_tile(ceiling_tile(rngs[2]), 0.01),
        "ceiling_panels": Texture.from_tile(ceiling_panels_tile(rngs[3]), 0.005),
        "wood": Texture.from_tile(wood_tile(rngs[4]), 0.002),
        "planks": Texture.from_tile(planks_tile(rngs[5]), 0.005),
        "floor_tiles": Texture.from_tile(floor_tiles_tile(rngs[6]), 0.005),
        "carpet": Texture.from_tile(carpet_tile(rngs[7]), 0.003),
        "fabric": Texture.from_tile(fabric_tile(rngs[8]), 0.002),
        "stone": Texture.from_tile(stone_tile(rngs[9]), 0.004),
        "metal": Texture.from_tile(metal_tile(rngs[10]), 0.004),
        "leaves": Texture.from_tile(leaves_tile(rngs[11]), 0.005),
        "spines": Texture.from_tile(spines_tile(rngs[12]), 0.00125),
    }
    paintings = tuple(Texture.from_tile(painting_tile(rngs[13], v), 0.004) for v in range(PAINTING_VARIANTS))
    rugs = tuple(Texture.from_tile(rug_tile(rngs[14], v), 0.004) for v in range(RUG_VARIANTS))
    prints = tuple(Texture.from_tile(pattern_tile(v), 0.004) for v in range(PRINT_VARIANTS))
    return IndoorTextures(tex, paintings, rugs, prints)


_TEXTURE_OF = {
    IndoorMaterial.PAINT: "plaster", IndoorMaterial.WALLPAPER: "wallpaper", IndoorMaterial.CEILING: "ceiling",
    IndoorMaterial.CEILING_PANELS: "ceiling_panels", IndoorMaterial.PLANKS: "planks",
    IndoorMaterial.FLOOR_TILES: "floor_tiles", IndoorMaterial.CARPET: "carpet", IndoorMaterial.WOOD: "wood",
    IndoorMaterial.FABRIC: "fabric", IndoorMaterial.STONE: "stone", IndoorMaterial.METAL: "metal",
    IndoorMaterial.LEAVES: "leaves", IndoorMaterial.BOOK: "spines",
}
"""The tile each textured material reads (multiplied by the triangle's colour)."""


def indoor_albedo(mesh: Mesh | TriangleAttributes, bank: IndoorTextures, tri: np.ndarray, p: np.ndarray,
                  footprint_m: np.ndarray) -> np.ndarray:
    """Linear albedo (N, 3) in [0, 1] of hits on triangles ``tri`` (N,) at world points ``p`` (N, 3) [m].

    ``footprint_m`` (N,) is the pixel's size on the surface [m] (the mip level). Emissive materials (lamps,
    windows) return their colour, which the renderer reads as emitted radiance; plain ones (plastic, screen)
    their colour.
    """
    n = len(tri)
    out = np.zeros((n, 3), np.float32)
    if n == 0:
        return out
    mat = mesh.material[tri]
    col = mesh.color[tri]
    u, v = tex_coords(mesh, tri, p)
    order = np.argsort(mat, kind="stable")
    for i in np.split(order, np.flatnonzero(np.diff(mat[order])) + 1):
        m = IndoorMaterial(int(mat[i[0]]))
        if m in _TEXTURE_OF:
            out[i] = bank[_TEXTURE_OF[m]].sample(u[i], v[i], footprint_m[i]) * col[i]
            if m == IndoorMaterial.FABRIC:  # the print (param), if any
                param = mesh.param[tri[i]].astype(np.int64) % len(bank.prints)
                for k in np.unique(param[param > 0]):
                    j = param == k
                    out[i[j]] *= bank.prints[int(k)].sample(u[i[j]], v[i[j]], footprint_m[i[j]])
        elif m in (IndoorMaterial.PAINTING, IndoorMaterial.RUG):
            variants = bank.paintings if m == IndoorMaterial.PAINTING else bank.rugs
            param = mesh.param[tri[i]].astype(np.int64) % len(variants)
            for k in np.unique(param):
                j = i[param == k]
                out[j] = variants[int(k)].sample(u[j], v[j], footprint_m[j]) * col[j]
        else:  # PLASTIC, SCREEN and the emissive materials: their colour
            out[i] = col[i]
    emissive = np.isin(mat, [int(e) for e in EMISSIVE])
    return np.where(emissive[:, None], out, np.clip(out, 0.0, 1.0))
