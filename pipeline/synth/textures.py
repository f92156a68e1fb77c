"""Procedural textures: tileable albedo tiles laid out in metres, sampled with mip-mapping.

Each :class:`Texture` is a periodic tile (H, W, C) of linear albedo in [0, 1] with a texel size in metres and
a mip pyramid; :meth:`Texture.sample` reads it at texture coordinates (u, v) [m] with the level chosen from
the pixel's footprint on the surface [m], so distant surfaces are filtered rather than aliased (stable
features for ORB from frame to frame). Tiles are made from FFT-filtered noise (periodic by construction) and
simple drawn patterns (paving joints, bricks, windows). Everything is a function of the seed.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

_REMAP_COLS = 1024


# ----------------------------------------------------------------------------------------- noise
def fractal_noise(rng: np.random.Generator, shape: tuple[int, int], beta: float = 2.0,
                  min_period_px: float = 2.0, max_period_px: float | None = None,
                  stretch: tuple[float, float] = (1.0, 1.0)) -> np.ndarray:
    """Periodic noise (H, W) float32 with power spectrum ~ f^-beta, zero mean, unit std.

    ``min_period_px`` / ``max_period_px`` band-limit it; ``stretch`` (sy, sx) > 1 elongates features along
    that axis.
    """
    H, W = shape
    fy = np.fft.fftfreq(H)[:, None] * stretch[0]
    fx = np.fft.rfftfreq(W)[None, :] * stretch[1]
    f = np.sqrt(fx ** 2 + fy ** 2)
    amp = np.where(f > 0, np.maximum(f, 1e-6) ** (-beta / 2), 0.0)
    amp[f > 1.0 / min_period_px] = 0.0
    if max_period_px is not None:
        amp[f < 1.0 / max_period_px] = 0.0
    spec = np.fft.rfft2(rng.standard_normal((H, W))) * amp
    out = np.fft.irfft2(spec, s=(H, W))
    out -= out.mean()
    return (out / max(out.std(), 1e-12)).astype(np.float32)


def _blur_wrap(img: np.ndarray, sigma_px: float) -> np.ndarray:
    """Gaussian blur of a periodic (H, W) image."""
    p = int(np.ceil(3 * sigma_px)) + 1
    big = np.pad(img, p, mode="wrap")
    return cv2.GaussianBlur(big, (0, 0), sigma_px)[p:-p, p:-p]


def _speckle(rng: np.random.Generator, shape: tuple[int, int], density: float, blur_px: float) -> np.ndarray:
    """Sparse random dots (H, W) in [0, 1], slightly blurred (periodic)."""
    dots = (rng.random(shape) < density).astype(np.float32)
    if blur_px > 0:
        dots = _blur_wrap(dots, blur_px)
        dots /= max(dots.max(), 1e-6)
    return dots


def _grey(x: np.ndarray) -> np.ndarray:
    return np.repeat(np.clip(x, 0, 1)[:, :, None], 3, axis=2).astype(np.float32)


def _tint(grey: np.ndarray, rgb) -> np.ndarray:
    return np.clip(grey[:, :, None] * np.asarray(rgb, np.float32)[None, None, :], 0, 1).astype(np.float32)


# ----------------------------------------------------------------------------------------- textures
@dataclass(frozen=True)
class Texture:
    """A periodic tile with its mip pyramid; ``texel_m`` is the size of one texel of level 0 [m].

    The levels are also packed side by side into one atlas, each with a one-texel border copied from the
    opposite edge, so that a bilinear read never leaves its level and wraps like the tile: a lookup at any
    mix of levels is one ``cv2.remap`` call.
    """

    levels: tuple[np.ndarray, ...]
    texel_m: float
    atlas: np.ndarray
    offsets: np.ndarray  # (L,) x offset of each level's first (wrapped) texel in the atlas
    sizes: np.ndarray  # (L, 2) width, height of each level

    @staticmethod
    def from_tile(tile: np.ndarray, texel_m: float) -> "Texture":
        tile = np.ascontiguousarray(tile, dtype=np.float32)
        if tile.ndim == 2:
            tile = tile[:, :, None]
        levels = [tile]
        while min(levels[-1].shape[:2]) >= 8:
            prev = levels[-1]
            h, w = prev.shape[0] // 2, prev.shape[1] // 2
            levels.append(cv2.resize(prev, (w, h), interpolation=cv2.INTER_AREA).reshape(h, w, -1))
        H0, C = tile.shape[0], tile.shape[2]
        widths = [lv.shape[1] + 2 for lv in levels]
        atlas = np.zeros((H0 + 2, sum(widths), C), np.float32)
        offsets, x = [], 0
        for lv, w in zip(levels, widths):
            padded = np.pad(lv, ((1, 1), (1, 1), (0, 0)), mode="wrap")
            atlas[: padded.shape[0], x: x + w] = padded
            offsets.append(x + 1)
            x += w
        sizes = np.array([[lv.shape[1], lv.shape[0]] for lv in levels], np.float32)
        return Texture(tuple(levels), float(texel_m), atlas, np.array(offsets, np.float32), sizes)

    @property
    def channels(self) -> int:
        return self.levels[0].shape[2]

    @property
    def size_m(self) -> tuple[float, float]:
        """(width, height) of the tile [m]."""
        h, w = self.levels[0].shape[:2]
        return w * self.texel_m, h * self.texel_m

    def mean(self) -> np.ndarray:
        return self.levels[-1].reshape(-1, self.channels).mean(axis=0)

    def sample(self, u_m: np.ndarray, v_m: np.ndarray, footprint_m: np.ndarray, blend: bool = True) -> np.ndarray:
        """Filtered texture values (N, C) at texture coordinates (N,) [m] for sample footprints (N,) [m].

        The mip level is lod = log2(footprint / texel). With ``blend`` the two nearest levels are mixed where
        lod is within 0.25 of a half level (a cheap trilinear filter: most samples read one level), else the
        nearer level is read.
        """
        n = u_m.shape[0]
        if n == 0:
            return np.empty((0, self.channels), np.float32)
        top = len(self.levels) - 1
        lod = np.log2(np.maximum(np.asarray(footprint_m, np.float32) * np.float32(1.0 / self.texel_m), 1.0))
        np.minimum(lod, top, out=lod)
        x = np.asarray(u_m, np.float32) * np.float32(1.0 / self.texel_m)
        y = np.asarray(v_m, np.float32) * np.float32(1.0 / self.texel_m)
        if not blend:
            return self._read(np.rint(lod).astype(np.int64), x, y)
        lo = np.floor(lod)
        w = np.clip((lod - lo - 0.25) * 2.0, 0.0, 1.0)
        level = lo.astype(np.int64) + (w == 1.0)
        out = self._read(level, x, y)
        mix = np.flatnonzero((w > 0.0) & (w < 1.0))
        if len(mix):
            b = self._read(level[mix] + 1, x[mix], y[mix])
            out[mix] += (b - out[mix]) * w[mix, None]
        return out

    def _read(self, level: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear reads (N, C) at level-0 texel coordinates (x, y) from per-sample ``level`` (N,)."""
        n = x.shape[0]
        w0, h0 = self.sizes[0]
        wl, hl = self.sizes[level, 0], self.sizes[level, 1]
        sx, sy = wl / w0, hl / h0
        rows = -(-n // _REMAP_COLS)
        mx = np.zeros(rows * _REMAP_COLS, np.float32)
        my = np.zeros(rows * _REMAP_COLS, np.float32)
        # texel centres of a level of w texels sit at (i + 0.5) * w0 / w - 0.5 in level-0 texels (one period)
        mx[:n] = np.mod(x * sx + (0.5 * sx - 0.5), wl) + self.offsets[level]
        my[:n] = np.mod(y * sy + (0.5 * sy - 0.5), hl) + 1.0
        res = cv2.remap(self.atlas, mx.reshape(rows, _REMAP_COLS), my.reshape(rows, _REMAP_COLS),
                        interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return res.reshape(rows * _REMAP_COLS, -1)[:n]


# ----------------------------------------------------------------------------------------- tiles
def _cracks(rng: np.random.Generator, n: int, count: int, length: int) -> np.ndarray:
    """(n, n) mask of thin random-walk cracks (periodic)."""
    m = np.zeros((n, n), np.float32)
    for _ in range(count):
        y, x = rng.uniform(0, n, 2)
        a = rng.uniform(0, 2 * np.pi)
        for _ in range(length):
            a += rng.normal(0, 0.25)
            y, x = y + np.sin(a), x + np.cos(a)
            m[int(y) % n, int(x) % n] = 1.0
    return m


def asphalt_tile(rng: np.random.Generator, n: int = 1024) -> np.ndarray:
    """Asphalt at 1 cm a texel: grey base, fine grain, light stones, dark pits, repaired patches, cracks."""
    base = 0.20 + 0.030 * fractal_noise(rng, (n, n), 1.8, 3, 400) + 0.022 * fractal_noise(rng, (n, n), 0.5, 1.5, 8)
    stones = _speckle(rng, (n, n), 0.02, 0.8)
    pits = _speckle(rng, (n, n), 0.012, 0.7)
    coarse = _speckle(rng, (n, n), 0.008, 1.4)  # the coarser aggregate, 3-4 cm
    dark = _speckle(rng, (n, n), 0.006, 1.2)
    chips = _speckle(rng, (n, n), 0.0005, 3.0)  # worn, light patches of binder and chippings, 6-10 cm
    g = base + 0.16 * stones - 0.09 * pits + 0.28 * coarse - 0.12 * dark + 0.1 * chips
    patch = fractal_noise(rng, (n, n), 3.0, 30, n)
    g = np.where(patch > 1.1, g * 0.78, np.where(patch < -1.3, g * 1.15, g))  # crisp-edged repairs
    crack = _blur_wrap(_cracks(rng, n, 20, 800), 0.8)
    g = g * (1 - 0.55 * np.clip(crack * 2.5, 0, 1))
    tar = _blur_wrap(_cracks(rng, n, 6, 600), 2.0)  # sealed cracks: dark bands 3-5 cm wide
    g = g * (1 - 0.5 * np.clip(tar * 6, 0, 1))
    yy, xx = np.mgrid[0:n, 0:n]
    for _ in range(8):  # rectangular repairs, 0.3-1.5 m, lighter or darker, crisp edges
        ry, rx = rng.integers(0, n, 2)
        hy, hx = rng.integers(30, 150, 2)
        inside = ((yy - ry) % n < hy) & ((xx - rx) % n < hx)
        g = np.where(inside, g * rng.choice([0.75, 1.2]), g)
    for _ in range(3):  # manhole covers (60 cm, ribbed) and drain grates (40 x 60 cm, slotted)
        cy, cx = rng.integers(0, n, 2)
        dy, dx = (yy - cy + n // 2) % n - n // 2, (xx - cx + n // 2) % n - n // 2
        r = np.hypot(dy, dx)
        g = np.where(r < 30, 0.16 + 0.1 * ((dy // 4) % 2), np.where(r < 33, 0.35, g))
        gy, gx = rng.integers(0, n, 2)
        ey, ex = (yy - gy) % n, (xx - gx) % n
        grate = (ey < 60) & (ex < 40)
        g = np.where(grate, np.where((ey % 8 < 4) & (ex > 4) & (ex < 36), 0.04, 0.3), g)
    return _grey(g)


def stain_tile(rng: np.random.Generator, n: int = 512) -> np.ndarray:
    """Large-scale multiplicative variation (0.7..1.2) at 25 cm a texel: patches, wear, tar lines."""
    g = 1.0 + 0.10 * fractal_noise(rng, (n, n), 2.5, 2, n)
    patches = fractal_noise(rng, (n, n), 3.0, 8, n) > 1.3
    g = np.where(patches, g * 0.82, g)
    return _grey(np.clip(g, 0.6, 1.3) / 1.3)


def paving_tile(rng: np.random.Generator, slab_m: float = 0.5, n: int = 1000, texel_m: float = 0.01,
                color=(0.62, 0.58, 0.54)) -> np.ndarray:
    """Paving slabs with 1 cm joints and per-slab tone (1 cm a texel)."""
    k = int(round(slab_m / texel_m))
    cells = n // k
    tone = 0.72 + 0.56 * rng.random((cells, cells))
    yy, xx = np.mgrid[0:n, 0:n]
    t = tone[(yy // k) % cells, (xx // k) % cells]
    joint = ((yy % k) < 2) | ((xx % k) < 2)
    g = t * (1 + 0.06 * fractal_noise(rng, (n, n), 1.0, 1.5, 60)) + 0.10 * _speckle(rng, (n, n), 0.01, 0.6)
    g = np.where(fractal_noise(rng, (n, n), 2.5, 20, n) > 1.4, g * 0.75, g)  # stains
    g = np.where(joint, 0.3, g)
    return _tint(g, color)


def cobble_tile(rng: np.random.Generator, n: int = 1000, color=(0.55, 0.52, 0.50)) -> np.ndarray:
    """Small rectangular pavers 20 x 10 cm in running bond (1 cm a texel)."""
    yy, xx = np.mgrid[0:n, 0:n]
    row = yy // 10
    xs = (xx + (row % 2) * 10) % n
    col = xs // 20
    tone = 0.7 + 0.6 * rng.random((n // 10 + 1, n // 20 + 2))
    t = tone[row, col]
    joint = ((yy % 10) < 2) | ((xs % 20) < 2)
    g = t * (1 + 0.05 * fractal_noise(rng, (n, n), 1.0, 1.5, 40))
    return _tint(np.where(joint, 0.35, g), color)


def concrete_tile(rng: np.random.Generator, n: int = 512) -> np.ndarray:
    """Concrete (kerbs, poles, panels): light grey, mottled (1 cm a texel)."""
    g = 0.55 + 0.05 * fractal_noise(rng, (n, n), 1.5, 2, 200) + 0.03 * fractal_noise(rng, (n, n), 0.3, 1.5, 6)
    g = g - 0.12 * _speckle(rng, (n, n), 0.006, 0.7)
    return _grey(g)


def grass_tile(rng: np.random.Generator, n: int = 1024) -> np.ndarray:
    """Grass with blades, tufts and hollows, dry patches, bare soil and small flowers (1 cm a texel)."""
    blades = fractal_noise(rng, (n, n), 0.8, 1.5, 12, stretch=(0.3, 1.0))
    patches = fractal_noise(rng, (n, n), 2.5, 8, n)
    tufts = fractal_noise(rng, (n, n), 1.2, 6, 50)  # tufts in light, hollows in shade: 5-50 cm
    g = np.clip(0.5 + 0.2 * blades + 0.3 * tufts, 0.08, 1)
    green = np.stack([0.16 * g, 0.30 * g, 0.07 * g], axis=2)
    dry = np.stack([0.30 * g, 0.27 * g, 0.14 * g], axis=2)
    w = np.clip((patches - 0.6) * 1.5, 0, 1)[:, :, None]
    out = green * (1 - w) + dry * w
    soil = _speckle(rng, (n, n), 0.0008, 4.0)[:, :, None]  # bare spots, 10-20 cm
    out = out * (1 - soil) + soil * np.array([0.30, 0.24, 0.16]) * (0.75 + 0.25 * g[:, :, None])
    flowers = _speckle(rng, (n, n), 0.0015, 0.8)[:, :, None]  # clover and daisies, 2-3 cm
    out = out * (1 - flowers) + flowers * np.array([0.75, 0.75, 0.62])
    return np.clip(out, 0, 1).astype(np.float32)


def bark_tile(rng: np.random.Generator) -> np.ndarray:
    """Bark: vertical furrows (1 cm a texel, 256 x 512)."""
    g = 0.5 + 0.25 * fractal_noise(rng, (512, 256), 1.2, 1.5, 100, stretch=(0.15, 1.0))
    return _tint(g, (0.32, 0.24, 0.17))


def foliage_tile(rng: np.random.Generator, n: int = 1024) -> np.ndarray:
    """Leaves: clusters of light and dark green with shadowed gaps (1 cm a texel)."""
    leaves = fractal_noise(rng, (n, n), 1.0, 2, 40)
    big = fractal_noise(rng, (n, n), 2.5, 20, n)
    g = 1.0 / (1.0 + np.exp(-2.5 * leaves))
    g = 0.25 + 0.9 * g * (0.8 + 0.2 * np.tanh(big))
    hue = 0.5 + 0.5 * np.tanh(fractal_noise(rng, (n, n), 2.0, 30, n))
    rgb = np.stack([0.10 + 0.08 * hue, 0.22 + 0.06 * hue, 0.06 + 0.02 * hue], axis=2) * g[:, :, None]
    return rgb.astype(np.float32)


# ----------------------------------------------------------------------------------------- facades
@dataclass(frozen=True)
class FacadeStyle:
    """One building style: a bay (one window) tile of ``bay_m`` x ``floor_m`` and a ground-floor tile."""

    bay_m: float
    floor_m: float
    ground_m: float


FACADE_STYLES = (
    FacadeStyle(3.0, 3.2, 4.0),
    FacadeStyle(2.6, 3.0, 3.6),
    FacadeStyle(3.6, 3.4, 4.2),
    FacadeStyle(2.4, 2.9, 3.4),
    FacadeStyle(4.0, 3.6, 4.4),
    FacadeStyle(3.2, 3.1, 3.8),
)
FACADE_TEXEL_M = 0.01


def _wall(rng: np.random.Generator, h: int, w: int, kind: int) -> np.ndarray:
    """Wall (h, w) grey in [0, 1]: 0 brick, 1 plaster, 2 concrete panels."""
    if kind == 0:
        yy, xx = np.mgrid[0:h, 0:w]
        row = yy // 7
        xs = (xx + (row % 2) * 11) % w
        tone = 0.75 + 0.45 * rng.random((h // 7 + 1, w // 22 + 2))
        g = tone[row, xs // 22] * (1 + 0.08 * fractal_noise(rng, (h, w), 1.0, 1.5, 20))
        return np.where(((yy % 7) < 1) | ((xs % 22) < 1), 1.25, g)
    if kind == 1:  # plaster, weathered: mottling and crisp-edged repairs and stains
        g = 1.0 + 0.07 * fractal_noise(rng, (h, w), 1.5, 2, 150) + 0.04 * fractal_noise(rng, (h, w), 0.5, 1.5, 6)
        blot = fractal_noise(rng, (h, w), 2.5, 6, max(h, w))
        return _weather(rng, np.where(blot > 1.2, g * 0.8, np.where(blot < -1.4, g * 1.12, g)))
    yy, xx = np.mgrid[0:h, 0:w]
    panel = 0.9 + 0.2 * rng.random((2, 2))[(yy * 2) // h, (xx * 2) // w]  # panels, each its own tone
    g = panel * (1.0 + 0.05 * fractal_noise(rng, (h, w), 1.5, 2, 150))
    g = np.where((yy % (h // 2) < 3) | (xx % (w // 2) < 3), 0.45, g)
    fy, fx = (yy % (h // 2)), (xx % (w // 2))  # four fixings near each panel's corners
    bolt = (((np.abs(fy - 16) < 5) | (np.abs(fy - (h // 2 - 14)) < 5))
            & ((np.abs(fx - 16) < 5) | (np.abs(fx - (w // 2 - 14)) < 5)))
    return _weather(rng, np.where(bolt, 0.35, g))


def _weather(rng: np.random.Generator, g: np.ndarray) -> np.ndarray:
    """Dirt spots (2-6 cm, dark and light) and crisp stains on a wall (h, w), as on real facades."""
    h, w = g.shape
    dark = _speckle(rng, (h, w), 0.0005, 2.5) + _speckle(rng, (h, w), 0.00012, 5.0)
    light = _speckle(rng, (h, w), 0.0003, 2.5)
    stain = fractal_noise(rng, (h, w), 2.0, 4, max(h, w) // 2)
    g = g * (1 - 0.7 * dark) + 0.45 * light
    return np.where(stain > 1.5, g * 0.82, g)


def _window(rng: np.random.Generator, img: np.ndarray, mask: np.ndarray, y0: int, y1: int, x0: int, x1: int,
            frame_rgb, mullions: int) -> None:
    """Draw a framed window into img (h, w, 3) and mark its glass in mask (h, w)."""
    f = 6
    img[y0:y1, x0:x1] = frame_rgb
    gy0, gy1, gx0, gx1 = y0 + f, y1 - f, x0 + f, x1 - f
    hh, ww = gy1 - gy0, gx1 - gx0
    grad = np.linspace(0.55, 0.15, hh)[:, None] * np.ones((1, ww))
    refl = grad + 0.05 * fractal_noise(rng, (hh, ww), 2.0, 3, max(hh, ww))
    img[gy0:gy1, gx0:gx1] = np.stack([0.55 * refl, 0.65 * refl, 0.75 * refl], axis=2)
    mask[gy0:gy1, gx0:gx1] = 1.0
    for k in range(1, mullions + 1):
        mx = gx0 + k * ww // (mullions + 1)
        img[gy0:gy1, mx - 2:mx + 2] = frame_rgb
        mask[gy0:gy1, mx - 2:mx + 2] = 0.0
    sill = min(y1 + 5, img.shape[0])
    img[y1:sill, x0 - 4:x1 + 4] = (0.75, 0.75, 0.72)


UPPER_VARIANTS = 4
GROUND_VARIANTS = 2


def _letters(rng: np.random.Generator, img: np.ndarray, y0: int, y1: int, x0: int, x1: int, ink) -> None:
    """Block letters (a shop sign) in the box rows y0..y1, columns x0..x1."""
    x = x0 + 6
    hgt = y1 - y0
    while x < x1 - hgt // 2:
        cw = int(hgt * rng.uniform(0.45, 0.7))
        glyph = rng.random((3, 2)) < 0.55
        cell = np.kron(glyph, np.ones((hgt // 3 + 1, cw // 2 + 1)))[:hgt, :cw]
        region = img[y0:y0 + hgt, x:x + cw]
        region[cell[: region.shape[0], : region.shape[1]] > 0] = ink
        x += cw + max(hgt // 5, 3)


def facade_tiles(rng: np.random.Generator, style: FacadeStyle, kind: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Upper-floor bay tiles (UPPER_VARIANTS) and ground-floor tiles of two bays (GROUND_VARIANTS).

    RGBA at 1 cm a texel, A = glass mask; row 0 is the bottom (v grows upwards). The variants share the wall
    and the window's place (the facade's grid) and differ in what is behind and around the windows: plain
    glass, blinds, an air-conditioning unit and a flower box, curtains and a plate; a shop with a sign, or
    one with posters and a vent.
    """
    k = FACADE_TEXEL_M
    h, w = int(round(style.floor_m / k)), int(round(style.bay_m / k))
    wall = np.repeat(_wall(rng, h, w, kind)[:, :, None], 3, axis=2).astype(np.float32) * 0.8
    ww, wh = int(w * rng.uniform(0.38, 0.55)), int(h * rng.uniform(0.42, 0.55))
    x0, y0 = (w - ww) // 2, int(h * 0.18)
    y1, x1 = y0 + wh, x0 + ww
    frame = (0.85, 0.85, 0.82) if rng.random() < 0.6 else (0.25, 0.22, 0.2)
    mullions = int(rng.integers(1, 3))
    band = rng.uniform(0.6, 1.2)
    uppers = []
    for variant in range(UPPER_VARIANTS):
        img, mask = wall.copy(), np.zeros((h, w), np.float32)
        _window(rng, img, mask, y0, y1, x0, x1, frame, mullions)
        glass = mask > 0
        if variant == 1:  # blinds: slats 4 cm apart
            slats = ((np.arange(h) // 2) % 2 == 0)[:, None] & glass
            img[slats] = img[slats] * 0.4 + 0.45
        elif variant == 2:  # an air-conditioning unit under the window, a flower box on the sill
            ay0, ax0 = min(y1 + 12, h - 60), x0 + ww // 2 - 35
            img[ay0:ay0 + 45, ax0:ax0 + 70] = 0.62
            img[ay0 + 4:ay0 + 41:4, ax0 + 5:ax0 + 65] = 0.3
            fb = img[y1 - 14:y1, x0 + 4:x1 - 4]
            fb[:] = (0.35, 0.2, 0.1)
            bloom = rng.random(fb.shape[:2]) < 0.35
            fb[bloom] = np.array([[0.8, 0.15, 0.2], [0.9, 0.8, 0.2], [0.15, 0.45, 0.1]])[rng.integers(0, 3, bloom.sum())]
        elif variant == 3:  # curtains at both sides, a plate beside the window
            cols = np.arange(w)
            fold = 0.75 + 0.2 * np.sin(cols / 3.0)
            cur = np.array(CURTAINS[rng.integers(len(CURTAINS))], np.float32)
            for c0, c1 in ((x0 + 6, x0 + 6 + ww // 3), (x1 - 6 - ww // 3, x1 - 6)):
                sel = glass[:, c0:c1]
                region = img[:, c0:c1]
                region[sel] = (cur[None, :] * fold[c0:c1, None])[np.nonzero(sel)[1]]
            px = x1 + 12 if x1 + 52 < w else max(x0 - 52, 0)
            img[y0 + 30:y0 + 60, px:px + 40] = rng.uniform(0.1, 0.9, 3)
            img[y0 + 38:y0 + 52:6, px + 5:px + 35] = 0.95
        img[h - 14:] = np.clip(img[h - 14:] * band + 0.1, 0, 1)  # a string course at the floor line
        img[h - 16:h - 14] *= 0.5
        uppers.append(np.dstack([np.flipud(img), np.flipud(mask)]).astype(np.float32))
    # ground floor: two bays, a door and a shop window over a dark plinth
    gh, gw = int(round(style.ground_m / k)), 2 * w
    gwall = np.repeat(_wall(rng, gh, gw, 1 if kind == 0 else kind)[:, :, None], 3, axis=2).astype(np.float32) * 0.75
    door_w, door_h = int(1.1 / k), int(2.2 / k)
    dx = w // 2 - door_w // 2
    door = rng.uniform(0.1, 0.5, 3)
    sw = int(w * 0.8)
    sx0, sx1, sy0, sy1 = w + (w - sw) // 2, w + (w + sw) // 2, int(gh * 0.25), gh - int(0.6 / k)
    grounds = []
    for variant in range(GROUND_VARIANTS):
        gimg, gmask = gwall.copy(), np.zeros((gh, gw), np.float32)
        gimg[gh - door_h:gh - 12, dx:dx + door_w] = door
        gimg[gh - door_h:gh - door_h + 6, dx - 6:dx + door_w + 6] = 0.3
        gimg[gh - door_h // 2 - 4:gh - door_h // 2 + 4, dx + door_w - 20:dx + door_w - 8] = 0.8  # handle
        _window(rng, gimg, gmask, sy0, sy1, sx0, sx1, (0.2, 0.2, 0.22), 1)
        if variant == 0:  # a sign band with letters over the shop window
            bg = rng.uniform(0.05, 0.6, 3)
            gimg[sy0 - 48:sy0 - 8, sx0 - 10:sx1 + 10] = bg
            _letters(rng, gimg, sy0 - 42, sy0 - 14, sx0, sx1, 1.0 - bg * 0.8)
        else:  # posters on the shop glass, a vent beside the door
            for _ in range(3):
                py = int(rng.integers(sy0 + 20, max(sy1 - 90, sy0 + 21)))
                px = int(rng.integers(sx0 + 10, max(sx1 - 70, sx0 + 11)))
                gimg[py:py + 80, px:px + 60] = rng.uniform(0.1, 0.95, 3)
                gimg[py + 10:py + 70:12, px + 8:px + 52] = rng.uniform(0.0, 1.0, 3)
                gmask[py:py + 80, px:px + 60] = 0.0
            vx = dx + door_w + 30
            gimg[gh - 120:gh - 80, vx:vx + 40] = 0.5
            gimg[gh - 116:gh - 84:4, vx + 4:vx + 36] = 0.15
        gimg[gh - 30:] *= 0.6  # plinth
        grounds.append(np.dstack([np.flipud(gimg), np.flipud(gmask)]).astype(np.float32))
    return uppers, grounds


CURTAINS = ((0.85, 0.82, 0.7), (0.6, 0.15, 0.15), (0.3, 0.4, 0.6), (0.9, 0.9, 0.9), (0.5, 0.6, 0.3))


def sky_tile(rng: np.random.Generator, n: int = 1024) -> np.ndarray:
    """Cloud cover in [0, 1] over (azimuth x elevation) cells (periodic in azimuth)."""
    c = fractal_noise(rng, (n // 4, n), 2.2, 3, n)
    return np.clip((c - 0.2) * 0.6, 0, 1)[:, :, None].astype(np.float32)


# ----------------------------------------------------------------------------------------- bank
@dataclass(frozen=True)
class TextureBank:
    """All textures of a world, by name; facade textures indexed by style."""

    tex: dict
    facade_upper: tuple[tuple[Texture, ...], ...]  # [style][variant]
    facade_ground: tuple[tuple[Texture, ...], ...]

    def __getitem__(self, name: str) -> Texture:
        return self.tex[name]


@lru_cache(maxsize=2)
def texture_bank(seed: int) -> TextureBank:
    """The textures for ``seed`` (built once per process)."""
    ss = np.random.SeedSequence([seed, 7001])
    rngs = [np.random.default_rng(s) for s in ss.spawn(16)]
    tex = {
        "asphalt": Texture.from_tile(asphalt_tile(rngs[0]), 0.01),
        "stain": Texture.from_tile(stain_tile(rngs[1]), 0.25),
        "paving": Texture.from_tile(paving_tile(rngs[2]), 0.01),
        "cobble": Texture.from_tile(cobble_tile(rngs[3]), 0.01),
        "concrete": Texture.from_tile(concrete_tile(rngs[4]), 0.01),
        "grass": Texture.from_tile(grass_tile(rngs[5]), 0.01),
        "bark": Texture.from_tile(bark_tile(rngs[6]), 0.01),
        "foliage": Texture.from_tile(foliage_tile(rngs[7]), 0.01),
        "sky": Texture.from_tile(sky_tile(rngs[8]), 1.0),
    }
    uppers, grounds = [], []
    frng = rngs[9]
    for i, style in enumerate(FACADE_STYLES):
        ups, grs = facade_tiles(frng, style, i % 3)
        uppers.append(tuple(Texture.from_tile(t, FACADE_TEXEL_M) for t in ups))
        grounds.append(tuple(Texture.from_tile(t, FACADE_TEXEL_M) for t in grs))
    return TextureBank(tex, tuple(uppers), tuple(grounds))
