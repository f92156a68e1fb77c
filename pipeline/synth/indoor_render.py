"""Rendering indoor views: the NYUv2 colour camera ray-cast into a room, colour and dense depth (no file I/O).

Pixel (u, v) of the 640x480 camera (column, row; integer coordinates are pixel centres) looks along
``K^-1 [u, v, 1]`` in the camera frame (x right, y down, z forward), K from
:func:`pipeline.nyu.protocol.nyu_intrinsics`; the ray parameter of a hit is therefore its depth (z in the
camera frame), the quantity NYUv2's depth maps hold. The room is closed, so every pixel has a depth.

Light is indoor light only: an ambient term (light bounced about the room) plus the room's ceiling point
lights with inverse-square fall-off, Lambert's cosine and hard shadows (one occlusion ray per pixel and
light); lamps and windows emit. An auto-exposure puts the median lit pixel at mid-grey, as the Kinect's camera
does; then the street camera's 2.2 gamma (:func:`pipeline.synth.shading.to_display`), a slight vignette, a
0.5 px blur and sensor noise (1.5 grey levels).
"""

from __future__ import annotations

from typing import Iterator, Optional

import cv2
import numpy as np

from pipeline.nyu.files import RgbDepth
from pipeline.nyu.protocol import NYU_HW, nyu_intrinsics
from pipeline.synth import shading
from pipeline.synth.indoor_rooms import build_room
from pipeline.synth.indoor_scene import EMISSIVE, Room, camera_walk, room_rng
from pipeline.synth.indoor_textures import IndoorTextures, indoor_albedo, indoor_textures
from pipeline.synth.raycast import Caster
from pipeline.synth.sensors import LOD_SCALE, LOD_SLANT_EXPONENT, packed_rays

MID_GREY = 0.18
"""Linear radiance the median lit pixel is exposed to (about 118 of 255 after the gamma)."""
NOISE_SD = 1.5
"""Standard deviation of the sensor noise [grey levels]."""


def pixel_dirs(K: np.ndarray, image_hw: tuple[int, int] = NYU_HW) -> np.ndarray:
    """(H*W, 3) float32 ray directions ``K^-1 [u, v, 1]`` (z = 1) of the pixels, row-major, camera frame."""
    K = np.asarray(K, np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"K must be (3, 3), got shape {K.shape}")
    H, W = image_hw
    v, u = np.mgrid[0:H, 0:W]
    pix = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], axis=0).astype(np.float64)
    d = np.linalg.solve(K, pix).T
    return np.ascontiguousarray(d / d[:, 2:3], dtype=np.float32)


class IndoorRenderer:
    """Renders views of one room with the NYUv2 camera (``K`` (3, 3) [px], default NYUv2's)."""

    def __init__(self, room: Room, bank: IndoorTextures, K: Optional[np.ndarray] = None, nthreads: int = 1):
        self.room, self.bank = room, bank
        self.K = nyu_intrinsics() if K is None else np.asarray(K, np.float64)
        self.dirs = pixel_dirs(self.K)
        self.caster = Caster(room.mesh, nthreads=nthreads)
        H, W = NYU_HW
        r2 = ((np.arange(W) - self.K[0, 2]) / (W / 2)) ** 2 + ((np.arange(H)[:, None] - self.K[1, 2]) / (W / 2)) ** 2
        self.vignette = (1.0 - 0.18 * r2).astype(np.float32).reshape(-1, 1)

    def depth(self, T_world_cam: np.ndarray) -> np.ndarray:
        """(480, 640) float32 depth [m] (z in the camera frame) at pose ``T_world_cam``; every pixel hits."""
        return self._cast(T_world_cam)[0].reshape(NYU_HW)

    def _cast(self, T_world_cam: np.ndarray):
        T = np.asarray(T_world_cam, np.float64)
        if T.shape != (4, 4):
            raise ValueError(f"T_world_cam must be (4, 4), got shape {T.shape}")
        o = T[:3, 3]
        rays = packed_rays(o, self.dirs, T[:3, :3])
        hits = self.caster.cast_rays(rays)
        if not hits.hit.all():  # the shell is closed: a ray that leaves it is a bug, never written as data
            raise RuntimeError(f"{int((~hits.hit).sum())} rays left the room at camera position {o.tolist()}")
        return hits.t, hits.tri, o, rays[:, 3:]

    def render(self, T_world_cam: np.ndarray, rng: np.random.Generator) -> RgbDepth:
        """Colour (480, 640, 3) uint8 and depth (480, 640) float32 [m] at pose ``T_world_cam``; ``rng`` draws
        the sensor noise."""
        t, tri, o, d = self._cast(T_world_cam)
        mesh = self.caster.mesh
        p = o.astype(np.float32) + d * t[:, None]
        n = self.caster.normals_at(tri, d)
        dl = np.sqrt(np.einsum("ij,ij->i", d, d))
        cos = np.abs(np.einsum("ij,ij->i", n, d)) / dl
        foot = t * dl * np.float32(LOD_SCALE / self.K[0, 0]) / np.maximum(cos, 0.05) ** np.float32(LOD_SLANT_EXPONENT)
        alb = indoor_albedo(mesh, self.bank, tri, p, foot)
        emits = np.isin(mesh.material[tri], [int(m) for m in EMISSIVE])
        irr = self.irradiance(p, n)
        rad = np.where(emits[:, None], alb, alb * irr)
        lit = ~emits
        lum = rad[lit] @ np.array([0.3, 0.5, 0.2], np.float32) if lit.any() else np.ones(1, np.float32)
        gain = np.float32(MID_GREY / max(float(np.median(lum)), 1e-4) / shading.EXPOSURE)
        img = shading.to_display(rad * self.vignette * gain).reshape(*NYU_HW, 3)
        img = cv2.GaussianBlur(img, (0, 0), 0.5)
        img += (rng.random(img.shape, dtype=np.float32) - np.float32(0.5)) * np.float32(NOISE_SD * 12 ** 0.5)
        rgb = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        return RgbDepth(rgb, t.reshape(NYU_HW).astype(np.float32))

    def irradiance(self, p: np.ndarray, n: np.ndarray) -> np.ndarray:
        """(N, 3) linear irradiance at surface points ``p`` (N, 3) with normals ``n`` (N, 3) turned towards the
        camera: the room's ambient (a little more on surfaces facing up) plus every light it sees."""
        room = self.room
        irr = (room.ambient.astype(np.float32)[None, :] * (0.9 + 0.1 * n[:, 2:3])).astype(np.float32)
        for light in room.lights:
            L = light.position_m.astype(np.float32) - p
            d2 = np.einsum("ij,ij->i", L, L)
            ndl = np.einsum("ij,ij->i", n, L) / np.sqrt(d2)
            front = np.flatnonzero(ndl > 0)
            if len(front) == 0:
                continue
            # occlusion rays from just off the surface to the light (t = 1 at the light)
            occ = self.caster.occluded(p[front] + n[front] * np.float32(0.003), L[front], t_near=0.0, t_far=0.999)
            seen = front[~occ]
            irr[seen] += light.intensity.astype(np.float32)[None, :] * (ndl[seen] / d2[seen])[:, None]
        return irr


def frame_rng(seed: int, room: int, frame: int) -> np.random.Generator:
    """The sensor-noise stream of frame ``frame`` of room ``room``."""
    return room_rng(seed, room, 2 + frame)


def room_frames(seed: int, index: int, n_frames: int, nthreads: int = 1
                ) -> tuple[Room, np.ndarray, Iterator[RgbDepth]]:
    """Room ``index`` of world ``seed``, its walk ``T_world_cam`` (n_frames, 4, 4) and its frames, rendered
    one by one as the iterator is read."""
    room = build_room(seed, index)
    poses = camera_walk(room, room_rng(seed, index, 1), n_frames)
    renderer = IndoorRenderer(room, indoor_textures(seed), nthreads=nthreads)
    return room, poses, (renderer.render(T, frame_rng(seed, index, k)) for k, T in enumerate(poses))
