"""Surface appearance: albedo of every material from the procedural textures, lighting, and the sky.

Albedo is linear reflectance in [0, 1]; the camera applies sun + sky lighting, a sun-shadow mask and an
environment reflection on glass and paint, then exposure and a 2.2 gamma. The LiDAR reads the same albedo
(as near-infrared reflectance, with per-material gains), so one description of each surface serves both.
"""

from __future__ import annotations

import numpy as np

from pipeline.synth.meshes import Material, Mesh, TriangleAttributes
from pipeline.synth.textures import FACADE_STYLES, GROUND_VARIANTS, UPPER_VARIANTS, TextureBank

SUN_STRENGTH = 1.0
AMBIENT = 0.55
EXPOSURE = 0.62
GAMMA = 2.2

_FLAT = {  # plain albedo per material
    Material.TYRE: (0.035, 0.035, 0.04), Material.RIM: (0.55, 0.55, 0.57), Material.PLASTIC: (0.05, 0.05, 0.055),
    Material.LIGHT_FRONT: (0.85, 0.85, 0.8), Material.LIGHT_REAR: (0.6, 0.04, 0.03),
    Material.LAMP: (0.85, 0.85, 0.78), Material.CAR_GLASS: (0.045, 0.05, 0.06),
}

NIR_GAIN = {Material.FOLIAGE: 2.6, Material.GRASS: 2.2, Material.PLATE: 1.5, Material.SIGN: 1.6,
            Material.PAINT: 1.05, Material.LIGHT_FRONT: 1.2, Material.LIGHT_REAR: 1.2}
"""Near-infrared reflectance relative to visible albedo (vegetation is bright in the NIR; plates and signs
are retro-reflective)."""


def _hash01(*ints: np.ndarray) -> np.ndarray:
    """A deterministic pseudo-random value in [0, 1) per element of integer arrays."""
    h = np.zeros(np.broadcast(*ints).shape, dtype=np.uint64)
    for x in ints:
        h = (h ^ (np.asarray(x).astype(np.int64).astype(np.uint64) + np.uint64(0x9E3779B97F4A7C15)
                  + (h << np.uint64(6)) + (h >> np.uint64(2))))
        h = h * np.uint64(0xBF58476D1CE4E5B9)
        h ^= h >> np.uint64(31)
    return (h >> np.uint64(11)).astype(np.float64) / float(2 ** 53)


def tex_coords(mesh: Mesh | TriangleAttributes, tri: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Texture coordinates (u, v) [m] of points p (N, 3) on triangles ``tri`` (N,)."""
    A = mesh.tex_affine[tri]  # (N, 2, 4)
    p = np.asarray(p, np.float32)
    uv = A[:, :, 3] + A[:, :, 0] * p[:, 0:1] + A[:, :, 1] * p[:, 1:2] + A[:, :, 2] * p[:, 2:3]
    return uv[:, 0], uv[:, 1]


def albedo(mesh: Mesh | TriangleAttributes, bank: TextureBank, tri: np.ndarray, p: np.ndarray, footprint_m: np.ndarray,
           blend: bool = True, detail: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Albedo (N, 3) and glass fraction (N,) of hits ``tri`` (N,) at world points ``p`` (N, 3).

    ``footprint_m`` (N,) is the size of the sample on the surface [m] (it picks the texture's mip level);
    ``blend`` filters between mip levels (the camera does, the LiDAR reads the nearest level). Without
    ``detail`` (the LiDAR) textured materials take their texture's mean, except facades, whose windows
    (glass) are looked up.
    """
    n = len(tri)
    out = np.zeros((n, 3), np.float32)
    glass = np.zeros(n, np.float32)
    if n == 0:
        return out, glass
    mat = mesh.material[tri]
    u, v = tex_coords(mesh, tri, p)
    col = mesh.color[tri]
    fp = footprint_m
    order = np.argsort(mat, kind="stable")
    for i in np.split(order, np.flatnonzero(np.diff(mat[order])) + 1):
        m = Material(int(mat[i[0]]))
        if not detail and m in _MEAN_TEXTURE:
            out[i] = _mean_albedo(bank, m) * col[i]
            continue
        ui, vi, fi = u[i], v[i], fp[i]
        if m == Material.ASPHALT or m == Material.ROOF:
            a = bank["asphalt"].sample(ui, vi, fi, blend) * (bank["stain"].sample(ui, vi, fi, False) * 1.3)
            out[i] = a * (0.6 if m == Material.ROOF else 1.0)
        elif m == Material.PAINT:
            s = bank["stain"].sample(ui, vi, fi, False)[:, :1] * 1.3
            g = bank["asphalt"].sample(ui * 0.7, vi * 0.7, fi, blend)[:, :1]
            out[i] = np.clip(0.78 * s ** 0.6 - 0.9 * np.maximum(0.19 - g, 0), 0.2, 0.9)
        elif m == Material.KERB:
            out[i] = bank["concrete"].sample(ui, vi, fi, blend)
        elif m == Material.SIDEWALK:
            cob = mesh.param[tri[i]] != 0
            res = np.empty((len(i), 3), np.float32)
            res[~cob] = bank["paving"].sample(ui[~cob], vi[~cob], fi[~cob], blend)
            res[cob] = bank["cobble"].sample(ui[cob], vi[cob], fi[cob], blend)
            out[i] = res * col[i]
        elif m == Material.GRASS:
            out[i] = bank["grass"].sample(ui, vi, fi, blend) * col[i]
        elif m == Material.FACADE:
            out[i], glass[i] = _facade(mesh, bank, tri[i], ui, vi, fi, col[i], blend)
        elif m == Material.BARK:
            out[i] = bank["bark"].sample(ui, vi, fi, blend)
        elif m == Material.FOLIAGE:
            out[i] = bank["foliage"].sample(ui, vi, fi, blend) * col[i]
        elif m == Material.METAL:
            out[i] = bank["concrete"].sample(ui, vi, fi, blend) * np.array([0.75, 0.78, 0.82], np.float32)
        elif m in (Material.CAR_PAINT, Material.CLOTH):
            c = bank["concrete"].sample(ui * 3, vi * 3, fi * 3, blend)[:, :1] / 0.55
            amp = 0.25 if m == Material.CAR_PAINT else 0.8
            out[i] = col[i] * (1 + amp * (c - 1))
        elif m == Material.PLATE:  # a row of dark characters on a light plate (local heights 0.30-0.41 m)
            chars = (np.abs(ui) < 0.22) & (np.mod(ui, 0.065) < 0.042) & (np.abs(vi - 0.355) < 0.032)
            out[i] = np.where(chars[:, None], 0.08, 0.85).astype(np.float32) * np.array([1.0, 1.0, 0.95], np.float32)
        elif m in (Material.SIGN, Material.SKIN, Material.HAIR, Material.BIKE):
            out[i] = col[i]
        elif m in _FLAT:
            out[i] = _FLAT[m]
            if m == Material.CAR_GLASS:
                glass[i] = 1.0
    return np.clip(out, 0.0, 1.0), glass


_MEAN_TEXTURE = {Material.ASPHALT: ("asphalt", 1.0), Material.ROOF: ("asphalt", 0.6), Material.PAINT: (None, 0.72),
                 Material.KERB: ("concrete", 1.0), Material.SIDEWALK: ("paving", 1.0), Material.GRASS: ("grass", 1.0),
                 Material.BARK: ("bark", 1.0), Material.FOLIAGE: ("foliage", 1.0),
                 Material.METAL: ("concrete", 0.78), Material.CAR_PAINT: (None, 1.0), Material.CLOTH: (None, 1.0)}


def _mean_albedo(bank: TextureBank, m: Material) -> np.ndarray:
    name, k = _MEAN_TEXTURE[m]
    return (np.ones(3, np.float32) if name is None else bank[name].mean().astype(np.float32)) * np.float32(k)


def _facade(mesh: Mesh | TriangleAttributes, bank: TextureBank, tri: np.ndarray, u: np.ndarray, v: np.ndarray, fp: np.ndarray,
            tint: np.ndarray, blend: bool) -> tuple[np.ndarray, np.ndarray]:
    """Facade albedo: the style's ground-floor tile below ``ground_m``, bay tiles above; which variant of a
    tile a bay shows, and how bright its glass is, is a hash of (building, floor, bay)."""
    style = mesh.param[tri].astype(np.int64)
    inst = mesh.instance[tri]
    rgb = np.zeros((len(tri), 3), np.float32)
    glass = np.zeros(len(tri), np.float32)
    res = np.zeros((len(tri), 4), np.float32)
    vv = np.zeros(len(tri), np.float32)
    lit = np.zeros(len(tri), np.float32)
    for s in np.unique(style):
        j = np.flatnonzero(style == s)
        st = FACADE_STYLES[int(s)]
        ground = v[j] < st.ground_m
        vv[j] = np.where(ground, v[j], v[j] - st.ground_m)
        floor = np.where(ground, -1, np.floor(vv[j] / st.floor_m).astype(np.int64))
        bay = np.floor(u[j] / np.where(ground, 2 * st.bay_m, st.bay_m)).astype(np.int64)
        h = _hash01(inst[j], floor, bay)
        lit[j] = 0.55 + 0.9 * _hash01(inst[j], floor, bay, 7)
        key = np.where(ground, (h * GROUND_VARIANTS).astype(np.int64),
                       GROUND_VARIANTS + (h * UPPER_VARIANTS).astype(np.int64))
        for kv in np.unique(key):
            q = j[key == kv]
            tex = bank.facade_ground[int(s)][kv] if kv < GROUND_VARIANTS else \
                bank.facade_upper[int(s)][kv - GROUND_VARIANTS]
            res[q] = tex.sample(u[q], vv[q], fp[q], blend)
    a = res[:, 3:4]
    rgb[:] = res[:, :3] * (tint * (1 - a) + a * lit[:, None])
    glass[:] = a[:, 0]
    return rgb, glass


# ----------------------------------------------------------------------------------------- sky, light
def sky_radiance(dirs_world: np.ndarray, bank: TextureBank, sun: np.ndarray, clouds: bool = True) -> np.ndarray:
    """Radiance (N, 3) of the sky in directions (N, 3): blue gradient, clouds, a glow around the sun."""
    d = np.asarray(dirs_world, np.float32)
    d = d / np.sqrt(np.einsum("ij,ij->i", d, d))[:, None]
    el = np.arcsin(np.clip(d[:, 2], -1, 1))
    az = np.arctan2(d[:, 1], d[:, 0])
    t = np.clip(el / (np.pi / 2), 0, 1)[:, None] ** 0.6
    horizon = np.array([1.25, 1.3, 1.4], np.float32)
    zenith = np.array([0.55, 0.75, 1.2], np.float32)
    base = horizon * (1 - t) + zenith * t
    glow = np.clip(d @ sun.astype(np.float32), 0, 1)[:, None] ** 32 * 0.8
    if not clouds:
        return (base + glow).astype(np.float32)
    sky = bank["sky"]
    w = sky.levels[0].shape[1]
    cu = (az / (2 * np.pi)) * w * sky.texel_m
    cv = np.clip(el, 0, None) / (np.pi / 2) * sky.levels[0].shape[0] * sky.texel_m * 0.999
    cloud = sky.sample(cu, cv, np.full(len(d), 0.5))[:, 0:1] * np.clip(el * 8, 0, 1)[:, None]
    return (base * (1 - cloud) + 1.45 * cloud + glow).astype(np.float32)


def shade_diffuse(albedo_rgb: np.ndarray, normal: np.ndarray, lit: np.ndarray, sun: np.ndarray) -> np.ndarray:
    """View-independent radiance (N, 3) of surfaces: ambient sky light plus the sun where ``lit``."""
    amb = AMBIENT * (0.7 + 0.3 * normal[:, 2])
    ndl = np.clip(normal @ sun.astype(np.float32), 0, None) * lit
    return albedo_rgb * (amb + SUN_STRENGTH * ndl)[:, None]


def specular_weight(glass: np.ndarray, mat: np.ndarray) -> np.ndarray:
    """(N,) strength of the mirror reflection: glass 0.3, car paint 0.05, else 0."""
    return glass * np.float32(0.3) + (mat == Material.CAR_PAINT) * np.float32(0.05)


def specular(k: np.ndarray, normal: np.ndarray, view_dirs: np.ndarray, sun: np.ndarray, bank: TextureBank
             ) -> np.ndarray:
    """View-dependent radiance (N, 3): the sky mirrored in glass and paint, weighted by ``k`` (N,)."""
    out = np.zeros((len(k), 3), np.float32)
    sel = np.flatnonzero(k > 0)
    if len(sel):
        d = view_dirs[sel] / np.linalg.norm(view_dirs[sel], axis=1, keepdims=True)
        n = normal[sel]
        r = d - 2 * np.einsum("ij,ij->i", d, n)[:, None] * n
        r[:, 2] = np.abs(r[:, 2])  # below the horizon the street reflects: keep it simple, mirror up
        out[sel] = k[sel, None] * sky_radiance(r, bank, sun, clouds=False) * 0.6
    return out


def shade(albedo_rgb: np.ndarray, glass: np.ndarray, mat: np.ndarray, normal: np.ndarray, view_dirs: np.ndarray,
          lit: np.ndarray, sun: np.ndarray, bank: TextureBank) -> np.ndarray:
    """Radiance (N, 3) of lit surfaces: :func:`shade_diffuse` plus :func:`specular`."""
    return shade_diffuse(albedo_rgb, normal, lit, sun) + specular(specular_weight(glass, mat), normal, view_dirs,
                                                                  sun, bank)


_LUT_SIZE = 4096
_LUT = (255.0 * (np.arange(_LUT_SIZE + 1, dtype=np.float64) / _LUT_SIZE) ** (1.0 / GAMMA)).astype(np.float32)


def to_display(radiance: np.ndarray) -> np.ndarray:
    """Linear radiance -> display values (float32, 0..255) with exposure and gamma (a 4096-entry table)."""
    q = np.clip(radiance * np.float32(EXPOSURE * _LUT_SIZE), 0, _LUT_SIZE).astype(np.int32)
    return _LUT[q]


def nir_reflectance(albedo_rgb: np.ndarray, mat: np.ndarray) -> np.ndarray:
    """Near-infrared reflectance (N,) of surfaces: albedo luminance times the material's NIR gain."""
    lum = albedo_rgb @ np.array([0.3, 0.5, 0.2], np.float32)
    gain = np.ones(len(mat), np.float32)
    for m, g in NIR_GAIN.items():
        gain[mat == m] = g
    return lum * gain
