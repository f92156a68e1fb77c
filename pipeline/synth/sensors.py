"""The sensor rig: KITTI's colour cameras P2 / P3 and a Velodyne HDL-64E, placed by a real calibration.

Frames: world (x east, y north, z up); the ego pose is ``T_world_rect``, the rectified camera-0 frame (x right,
y down, z forward) in the world; the Velodyne sits at ``T_world_rect @ calib.T_rect_velo`` (x forward, y left,
z up), camera i at ``-calib.camera_offset(i)`` in the rectified frame with axes parallel to it. Pixel (u, v)
of camera i looks along ``K_i^-1 [u, v, 1]`` (integer coordinates are pixel centres, as in
:mod:`pipeline.kitti.geometry`), so the ray parameter of a hit is its depth (z in camera i's frame), the
quantity KITTI's depth maps hold.

The LiDAR model: beams at the configured elevations, ``azimuth_steps`` firings a turn, returns within
[min_range, max_range], Gaussian range noise, random dropout plus losses on glass and on dark far surfaces,
leaves scattering returns a little into the crown, and reflectance from the surface's near-infrared albedo
and incidence angle, quantised to 0.01 like KITTI's.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Optional

import cv2
import numpy as np

from pipeline.kitti.geometry import transform_points
from pipeline.synth import shading
from pipeline.synth.meshes import Material
from pipeline.synth.presets import SensorConfig
from pipeline.synth.raycast import Caster
from pipeline.synth.scene import VIEW_RANGE_M, World
from pipeline.synth.textures import TextureBank


def rotate(v: np.ndarray, R: np.ndarray, out: Optional[np.ndarray] = None) -> np.ndarray:
    """Rows of ``v`` (N, 3) float32 rotated by ``R`` (3, 3): v @ R.T, column by column (no BLAS threads), into
    ``out`` (N, 3) if given."""
    R = np.asarray(R, np.float32)
    out = np.empty_like(v) if out is None else out
    for i in range(3):
        out[:, i] = v[:, 0] * R[i, 0] + v[:, 1] * R[i, 1] + v[:, 2] * R[i, 2]
    return out


def packed_rays(origin: np.ndarray, dirs: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(N, 6) float32 rays: ``origin`` (3,) and the directions ``dirs`` (N, 3) rotated by ``R``."""
    rays = np.empty((dirs.shape[0], 6), np.float32)
    rays[:, :3] = origin
    rotate(dirs, R, out=rays[:, 3:])
    return rays


class Rig:
    """Cameras and LiDAR of one :class:`SensorConfig`."""

    def __init__(self, cfg: SensorConfig):
        self.cfg = cfg
        self.calib = cfg.calib.to_calib()
        self.H, self.W = cfg.image_shape
        self._dirs: dict[int, np.ndarray] = {}

    @property
    def image_shape(self) -> tuple[int, int]:
        return self.H, self.W

    def pixel_dirs(self, cam: int) -> np.ndarray:
        """(H*W, 3) ray directions of camera ``cam``'s pixels in the rectified frame, z = 1, row-major."""
        if cam not in self._dirs:
            K = self.calib.P[cam][:, :3]
            v, u = np.mgrid[0:self.H, 0:self.W]
            pix = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], axis=0).astype(np.float64)
            d = np.linalg.solve(K, pix).T
            self._dirs[cam] = np.ascontiguousarray(d / d[:, 2:3], dtype=np.float32)
        return self._dirs[cam]

    def camera_center_rect(self, cam: int) -> np.ndarray:
        return -self.calib.camera_offset(cam)

    def focal(self, cam: int) -> float:
        return float(self.calib.P[cam][0, 0])

    def camera_rays(self, cam: int, T_world_rect: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World origin (3,) and directions (H*W, 3) float32 of camera ``cam`` at ego pose ``T_world_rect``."""
        o, rays = self.camera_ray_pack(cam, T_world_rect)
        return o, rays[:, 3:]

    def camera_ray_pack(self, cam: int, T_world_rect: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World origin (3,) and the (H*W, 6) rays (origin, direction) of :meth:`camera_rays`, as
        :meth:`Caster.cast_rays` reads them."""
        o = T_world_rect[:3, :3] @ self.camera_center_rect(cam) + T_world_rect[:3, 3]
        return o, packed_rays(o, self.pixel_dirs(cam), T_world_rect[:3, :3])

    def T_world_velo(self, T_world_rect: np.ndarray) -> np.ndarray:
        return T_world_rect @ self.calib.T_rect_velo

    @cached_property
    def lidar_dirs(self) -> np.ndarray:
        """(B*A, 3) unit beam directions in the Velodyne frame, beam by beam (top first), azimuth descending."""
        lid = self.cfg.lidar
        el = np.radians(lid.elevations_deg())
        az = np.pi - (np.arange(lid.azimuth_steps) + 0.5) * 2 * np.pi / lid.azimuth_steps
        E, A = np.meshgrid(el, az, indexing="ij")
        d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1).reshape(-1, 3)
        return np.ascontiguousarray(d, dtype=np.float32)


# ----------------------------------------------------------------------------------------- camera
LOD_SCALE = 0.6
"""Texture footprint of a pixel relative to its size on the surface: a mip-level bias of log2(0.6) = -0.74,
as real-time renderers sharpen their isotropic filtering."""
LOD_SLANT_EXPONENT = 0.25
"""On a surface seen at incidence cosine c the footprint grows as c^-0.25 (the two axes of the pixel's
footprint are 1 and 1/c; their geometric mean, c^-0.5, blurred the short axis of the road and the grass). With
(1, 0.5) the default world's frames gave 1254-5000 ORB keypoints (median 2910; real KITTI frames 4300-5000) and
1.1 % of them fewer than 1500, all looking over the near road at a van or open grass."""


@dataclass(frozen=True)
class CameraImage:
    """One rendered camera frame.

    Attributes:
        rgb: (H, W, 3) uint8.
        depth_m: (H, W) float32 depth (z in this camera's frame) of the surface each pixel sees, 0 = sky.
        instance: (H, W) int32 instance id per pixel (-1: ground stuff or sky).
        origin: (3,) camera centre in the world; dirs: (H*W, 3) world ray directions (z-depth units).
    """

    rgb: np.ndarray
    depth_m: np.ndarray
    instance: np.ndarray
    origin: np.ndarray
    dirs: np.ndarray


def hull_pixels(points_world: np.ndarray, T_world_rect: np.ndarray, P: np.ndarray, image_shape: tuple[int, int],
                near: float = 0.05) -> np.ndarray:
    """(H*W,) bool: pixels inside the image rectangles around convex hulls of point sets (A, K, 3) seen by ``P``.

    Each rectangle bounds the hull's projection after clipping it at depth ``near``: the points in front plus
    the points where segments between any two of them cross the near plane (segments of a convex set stay
    inside it), grown by 1 px. Every pixel whose ray meets a hull is in.
    """
    H, W = image_shape
    mask = np.zeros((H, W), bool)
    if len(points_world) == 0:
        return mask.ravel()
    K = points_world.shape[1]
    a, b = np.triu_indices(K, k=1)
    T_rect_world = np.linalg.inv(T_world_rect)
    pts = transform_points(T_rect_world, points_world.reshape(-1, 3)).reshape(-1, K, 3)
    for c in pts:
        h = c @ P[:, :3].T + P[:, 3]
        dep = h[:, 2]
        if (dep <= near).all():
            continue
        uv = [h[dep > near, :2] / dep[dep > near, None]]
        cross = (dep[a] - near) * (dep[b] - near) < 0
        if cross.any():
            f = (near - dep[a[cross]]) / (dep[b[cross]] - dep[a[cross]])
            q = h[a[cross]] + (h[b[cross]] - h[a[cross]]) * f[:, None]
            uv.append(q[:, :2] / q[:, 2:3])
        uv = np.concatenate(uv)
        x0, y0 = np.floor(uv.min(axis=0)).astype(int) - 1
        x1, y1 = np.ceil(uv.max(axis=0)).astype(int) + 1
        x0, x1 = max(x0, 0), min(x1, W - 1)
        y0, y1 = max(y0, 0), min(y1, H - 1)
        if x0 <= x1 and y0 <= y1:
            mask[y0:y1 + 1, x0:x1 + 1] = True
    return mask.ravel()


def box_pixels(corners_world: np.ndarray, T_world_rect: np.ndarray, P: np.ndarray, image_shape: tuple[int, int],
               near: float = 0.05) -> np.ndarray:
    """Indices (row-major) of the pixels whose rays may meet the boxes (A, 8, 3): see :func:`hull_pixels`."""
    return np.flatnonzero(hull_pixels(corners_world, T_world_rect, P, image_shape, near))


def shadow_volumes(corners_world: np.ndarray, sun: np.ndarray) -> np.ndarray:
    """(A, 16, 3): box corners and their shadows on the road (z = 0) along the sun: points in a box's shadow
    lie in the convex hull of the 16 (nothing is below the road)."""
    c = np.asarray(corners_world, dtype=np.float64)
    ground = c - (c[..., 2:3] / sun[2]) * sun
    return np.concatenate([c, ground], axis=1)


@dataclass(frozen=True)
class Reference:
    """What another camera of the same instant saw, for reusing its view-independent shading.

    Attributes:
        T_rect_world: 4x4 world -> rectified camera-0 frame at that instant; P: that camera's 3x4 projection.
        depth_m, material, instance: (H*W,) per pixel (0 / 0 / -1 where it saw the sky).
        diffuse_glass: (H, W, 4) float32 view-independent radiance (RGB) and glass fraction per pixel.
    """

    T_rect_world: np.ndarray
    P: np.ndarray
    depth_m: np.ndarray
    material: np.ndarray
    instance: np.ndarray
    diffuse_glass: np.ndarray


def _reuse(ref: Reference, p: np.ndarray, mat: np.ndarray, inst: np.ndarray, image_shape: tuple[int, int]
           ) -> tuple[np.ndarray, np.ndarray]:
    """Which surface points p (N, 3) the reference camera saw as the same surface, and their (M, 4) values.

    A point qualifies when its projection into the reference image falls between four pixels that all show
    the same material and instance at a consistent depth (within 5 % + 5 cm): then bilinear interpolation of
    the reference's diffuse radiance stays on that surface.
    """
    H, W = image_shape
    R = ref.T_rect_world[:3, :3].astype(np.float32)
    X = rotate(p, R) + ref.T_rect_world[:3, 3].astype(np.float32)
    P = ref.P.astype(np.float32)
    h = rotate(X, P[:, :3]) + P[:, 3]
    d = h[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = h[:, 0] / d
        v = h[:, 1] / d
    x0 = np.floor(u)
    y0 = np.floor(v)
    ok = (d > 0.5) & (x0 >= 0) & (x0 <= W - 2) & (y0 >= 0) & (y0 <= H - 2)
    cand = np.flatnonzero(ok)
    base = y0[cand].astype(np.int64) * W + x0[cand].astype(np.int64)
    tol = d[cand] * np.float32(0.05) + np.float32(0.05)
    good = np.ones(len(cand), bool)
    for off in (0, 1, W, W + 1):
        q = base + off
        good &= (ref.material[q] == mat[cand]) & (ref.instance[q] == inst[cand])
        good &= np.abs(ref.depth_m[q] - d[cand]) <= tol
    use = cand[good]
    if len(use) == 0:
        return use, np.zeros((0, 4), np.float32)
    n = len(use)
    rows = -(-n // 1024)
    mx = np.zeros(rows * 1024, np.float32)
    my = np.zeros(rows * 1024, np.float32)
    mx[:n], my[:n] = u[use], v[use]
    vals = cv2.remap(ref.diffuse_glass, mx.reshape(rows, 1024), my.reshape(rows, 1024), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE).reshape(-1, 4)[:n]
    return use, vals


def render_camera(caster: Caster, rig: Rig, cam: int, T_world_rect: np.ndarray, world: World, bank: TextureBank,
                  rng: np.random.Generator, shadows: bool = True, agent_corners: Optional[np.ndarray] = None,
                  reference: Optional[Reference] = None, make_reference: bool = True
                  ) -> tuple[CameraImage, Optional[Reference]]:
    """Ray-cast camera ``cam`` at ego pose ``T_world_rect``: colour, depth and instance ids.

    ``agent_corners`` (A, 8, 3), the world boxes of the caster's dynamic mesh, limits the rays cast against
    it to the pixels around them and their shadow volumes (None: all rays; the result is the same).
    ``reference``, another camera's view of the same instant, lends its view-independent shading (albedo
    under sun, sky and shadow) to the surface points it saw as well (:func:`_reuse`); view-dependent
    reflections, haze and noise are always this camera's own. Returns the image and, if
    ``make_reference``, this view as a reference (else None).
    """
    H, W = rig.image_shape
    o, rays = rig.camera_ray_pack(cam, T_world_rect)
    d = rays[:, 3:]
    dyn = None if agent_corners is None else box_pixels(agent_corners, T_world_rect, rig.calib.P[cam], (H, W))
    hits = caster.cast_rays(rays, t_max=VIEW_RANGE_M, dynamic_rays=dyn)
    idx = np.flatnonzero(hits.hit)
    tri = hits.tri[idx]
    mesh = caster.mesh
    t = hits.t[idx]
    di = d[idx]
    p = o.astype(np.float32) + di * t[:, None]
    n = caster.normals_at(tri, di)
    mat = mesh.material[tri]
    inst = mesh.instance[tri]
    diffuse = np.empty((len(idx), 3), np.float32)
    glass = np.empty(len(idx), np.float32)
    if reference is None:
        f = np.arange(len(idx))
        pf, nf, dfi, tf = p, n, di, t
    else:
        fresh = np.ones(len(idx), bool)
        use, vals = _reuse(reference, p, mat, inst, (H, W))
        diffuse[use], glass[use] = vals[:, :3], vals[:, 3]
        fresh[use] = False
        f = np.flatnonzero(fresh)
        pf, nf, dfi, tf = p[f], n[f], di[f], t[f]
    if len(f):
        dl = np.sqrt(np.einsum("ij,ij->i", dfi, dfi))
        cos = np.abs(np.einsum("ij,ij->i", nf, dfi)) / dl
        foot = tf * dl * np.float32(LOD_SCALE / rig.focal(cam)) / np.maximum(cos, 0.05) ** np.float32(LOD_SLANT_EXPONENT)
        alb, gl = shading.albedo(mesh, bank, tri[f] if reference is not None else tri, pf, foot)
        glass[f] = gl
        lit = np.ones(len(f), np.float32)
        if shadows:
            sun = world.sun.astype(np.float32)
            facing = np.flatnonzero(nf @ sun > 0)
            dyn_sh = None
            if agent_corners is not None:  # only points inside an agent's shadow volume can be shaded by it
                vol = hull_pixels(shadow_volumes(agent_corners, world.sun), T_world_rect, rig.calib.P[cam], (H, W))
                dyn_sh = np.flatnonzero(vol[idx[f[facing]]])
            occ = caster.occluded(pf[facing] + nf[facing] * np.float32(0.01), np.broadcast_to(sun, (len(facing), 3)),
                                  t_near=0.0, t_far=400.0, dynamic_rays=dyn_sh)
            lit[facing[occ]] = 0.0
        diffuse[f] = shading.shade_diffuse(alb, nf, lit, world.sun)
    surf = diffuse + shading.specular(shading.specular_weight(glass, mat), n, di, world.sun, bank)
    haze = (1 - np.exp(t * np.float32(-1.0 / 900.0)))[:, None]
    rad = np.empty((H * W, 3), np.float32)
    rad[idx] = surf + (np.array([1.2, 1.25, 1.35], np.float32) - surf) * haze
    sky = np.flatnonzero(~hits.hit)
    if len(sky):  # the sky is smooth: evaluate it on every 4th pixel and interpolate
        coarse = d.reshape(H, W, 3)[::4, ::4]
        low = shading.sky_radiance(coarse.reshape(-1, 3), bank, world.sun).reshape(coarse.shape)
        full = cv2.resize(low, (W, H), interpolation=cv2.INTER_LINEAR).reshape(-1, 3)
        rad[sky] = full[sky]
    img = shading.to_display(rad).reshape(H, W, 3)
    img = cv2.GaussianBlur(img, (0, 0), 0.5)
    img += (rng.random(img.shape, dtype=np.float32) - np.float32(0.5)) * np.float32(1.2 * 12 ** 0.5)  # sd 1.2
    rgb = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    depth = np.zeros(H * W, np.float32)
    depth[idx] = t
    inst_map = np.full(H * W, -1, np.int32)
    inst_map[idx] = inst
    ref = None
    if make_reference:
        mat_map = np.zeros(H * W, np.uint8)
        mat_map[idx] = mat
        dg = np.zeros((H * W, 4), np.float32)
        dg[idx, :3], dg[idx, 3] = diffuse, glass
        ref = Reference(np.linalg.inv(T_world_rect), rig.calib.P[cam], depth, mat_map, inst_map, dg.reshape(H, W, 4))
    return CameraImage(rgb, depth.reshape(H, W), inst_map.reshape(H, W), o, d), ref


# ----------------------------------------------------------------------------------------- lidar
GLASS_LOSS = 0.6  # share of returns lost on glass (windows transmit or mirror the beam away)
FOLIAGE_DEPTH_M = 0.08  # mean extra range of returns from leaves (the beam enters the crown)


def scan_lidar(caster: Caster, rig: Rig, T_world_velo: np.ndarray, bank: TextureBank,
               rng: np.random.Generator) -> np.ndarray:
    """One LiDAR sweep at pose ``T_world_velo``: (N, 4) float32 x, y, z [m, Velodyne frame], reflectance."""
    lid = rig.cfg.lidar
    d_velo = rig.lidar_dirs
    o = T_world_velo[:3, 3]
    rays = packed_rays(o, d_velo, T_world_velo[:3, :3])
    d = rays[:, 3:]
    hits = caster.cast_rays(rays, t_max=lid.max_range_m)
    n_rays = len(d)
    # every random draw is made for every ray, so a scan's noise does not depend on what it hits
    u_drop = rng.random(n_rays, dtype=np.float32)
    noise = rng.standard_normal(n_rays, dtype=np.float32) * np.float32(lid.range_noise_m)
    leaf = rng.standard_exponential(n_rays, dtype=np.float32) * np.float32(FOLIAGE_DEPTH_M)
    rnoise = rng.standard_normal(n_rays, dtype=np.float32) * np.float32(lid.reflectance_noise)
    idx = np.flatnonzero(hits.hit & (hits.t >= lid.min_range_m))
    tri = hits.tri[idx]
    t = hits.t[idx]
    mesh = caster.mesh
    di = d[idx]
    p = o.astype(np.float32) + di * t[:, None]
    alb, glass = shading.albedo(mesh, bank, tri, p, t * np.float32(0.003), blend=False, detail=False)
    mat = mesh.material[tri]
    cos = np.abs(np.einsum("ij,ij->i", caster.normals_at(tri, di), di))
    refl = shading.nir_reflectance(alb, mat) * (0.3 + 0.7 * cos) + rnoise[idx]
    refl = np.clip(np.round(refl * 100) / 100, 0.0, 0.99)
    p_loss = lid.dropout + GLASS_LOSS * glass + 0.5 * ((refl < 0.03) & (t > 30))
    keep = u_drop[idx] >= p_loss
    r = t + noise[idx] + np.where(mat == Material.FOLIAGE, leaf[idx], 0.0)
    pts = d_velo[idx] * r[:, None]
    out = np.column_stack([pts, refl])[keep]
    return out.astype(np.float32)
