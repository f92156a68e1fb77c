"""A textured-plane world for SLAM tests and benchmarks: exact images, depth and poses, no renderer needed.

A plane ``n . X = d`` (world frame, metres) is painted with a photograph as seen by a *texture camera*
(intrinsics ``K``, pose ``T_world_tex``): the colour of a plane point is the texture pixel it projects to
(mirrored beyond the photograph's border). A view from camera pose ``T_world_cam`` (camera x right, y down,
z forward) casts each pixel's ray onto the plane; the hit gives the colour and the depth (z in the viewing
camera). Several planes may be given: the nearest hit wins.

:func:`write_planar_sequence` writes such a world as a KITTI odometry sequence (``image_2``, ``image_3``,
``calib.txt``, ``times.txt``, ``poses/XX.txt`` with camera-0 poses) plus the camera-2 depth maps, so the
SLAM code runs on it end to end.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from pipeline.kitti.calib import Calib, write_odometry_calib
from pipeline.kitti.files import write_depth_png, write_image, write_poses, write_times

PathLike = os.PathLike | str


@dataclass(frozen=True)
class Plane:
    """A textured plane ``normal . X = offset`` in the world frame (metres)."""

    normal: np.ndarray
    offset: float
    texture: np.ndarray
    K_tex: np.ndarray
    T_world_tex: np.ndarray


def render_view(planes: Sequence[Plane], K: np.ndarray, T_world_cam: np.ndarray, width: int,
                height: int) -> tuple[np.ndarray, np.ndarray]:
    """Render one pinhole view of textured planes.

    Args:
        planes: the scene.
        K: (3, 3) intrinsics of the viewing camera [px].
        T_world_cam: (4, 4) pose of the viewing camera in the world (x_world = R x_cam + t).
        width, height: image size [px].

    Returns:
        rgb (H, W, 3) uint8 and depth_m (H, W) float32 (0 where no plane is hit in front of the camera).
    """
    K = np.asarray(K, dtype=np.float64)
    T = np.asarray(T_world_cam, dtype=np.float64)
    if K.shape != (3, 3) or T.shape != (4, 4):
        raise ValueError(f"render_view needs K (3, 3) and T_world_cam (4, 4), got {K.shape} and {T.shape}")
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    rays_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)
    rays_w = rays_cam @ T[:3, :3].T
    origin = T[:3, 3]
    best_depth = np.full((height, width), np.inf)
    rgb = np.zeros((height, width, 3), dtype=np.uint8)
    for plane in planes:
        n = np.asarray(plane.normal, dtype=np.float64)
        denom = rays_w @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (plane.offset - n @ origin) / denom  # ray parameter = depth, since rays_cam has z = 1
        hit = np.isfinite(s) & (s > 1e-6) & (s < best_depth)
        if not hit.any():
            continue
        pts_w = origin + s[..., None] * rays_w
        T_tex_world = np.linalg.inv(np.asarray(plane.T_world_tex, dtype=np.float64))
        pts_tex = pts_w @ T_tex_world[:3, :3].T + T_tex_world[:3, 3]
        z = pts_tex[..., 2]
        hit &= z > 1e-6
        Kt = np.asarray(plane.K_tex, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            map_x = (Kt[0, 0] * pts_tex[..., 0] / z + Kt[0, 2]).astype(np.float32)
            map_y = (Kt[1, 1] * pts_tex[..., 1] / z + Kt[1, 2]).astype(np.float32)
        map_x[~hit] = 0
        map_y[~hit] = 0
        colour = cv2.remap(plane.texture, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
        rgb[hit] = colour[hit]
        best_depth[hit] = s[hit]
    depth = np.where(np.isfinite(best_depth), best_depth, 0.0).astype(np.float32)
    return rgb, depth


def lateral_trajectory(n_frames: int, step_m: float = 0.1, forward_m: float = 0.02,
                       yaw_deg: float = 0.1) -> np.ndarray:
    """(N, 4, 4) camera-0 poses: a gentle sideways drive (x), a little forward (z) and a slow yaw about y."""
    poses = np.tile(np.eye(4), (n_frames, 1, 1))
    for i in range(n_frames):
        a = np.deg2rad(yaw_deg * i)
        c, s = np.cos(a), np.sin(a)
        poses[i, :3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
        poses[i, :3, 3] = [step_m * i, 0.0, forward_m * i]
    return poses


def procedural_texture(width: int, height: int, seed: int = 0) -> np.ndarray:
    """A feature-rich (H, W, 3) uint8 texture: band-passed noise at several scales plus random boxes."""
    rng = np.random.default_rng(seed)
    img = np.zeros((height, width), dtype=np.float32)
    for sigma, gain in ((1.5, 0.5), (4.0, 1.0), (12.0, 1.5)):
        noise = rng.standard_normal((height, width)).astype(np.float32)
        img += gain * cv2.GaussianBlur(noise, (0, 0), sigma) * sigma
    img = (img - img.mean()) / (img.std() + 1e-6)
    for _ in range(150):
        x, y = int(rng.integers(0, width)), int(rng.integers(0, height))
        w, h = int(rng.integers(6, 60)), int(rng.integers(6, 40))
        img[y:y + h, x:x + w] = rng.uniform(-2.5, 2.5)
    grey = np.clip(128 + 40 * img, 0, 255).astype(np.uint8)
    tint = rng.uniform(0.8, 1.2, size=3)
    return np.clip(grey[..., None] * tint, 0, 255).astype(np.uint8)


def ideal_kitti_calib(fx: float = 718.856, cx: float = 607.1928, cy: float = 185.2157,
                      baseline_m: float = 386.1448 / 718.856, cam2_offset_m: float = 0.06) -> Calib:
    """A rectified KITTI-like rig: P_i = K [I | t_i], camera 2 ``cam2_offset_m`` left of camera 0, camera 3
    ``baseline_m`` right of camera 2, cameras 0 / 1 likewise (defaults: ORB-SLAM2's KITTI 00-02 settings,
    fx 718.856 px, bf 386.1448 px m)."""
    K = np.array([[fx, 0.0, cx], [0.0, fx, cy], [0.0, 0.0, 1.0]])
    offsets = {0: 0.0, 1: -baseline_m, 2: cam2_offset_m, 3: cam2_offset_m - baseline_m}
    P = tuple(K @ np.hstack([np.eye(3), [[offsets[i]], [0.0], [0.0]]]) for i in range(4))
    tr = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, -0.08], [1.0, 0.0, 0.0, -0.27]])
    return Calib(P=P, R0_rect=np.eye(3), Tr_velo_to_cam=tr)  # type: ignore[arg-type]


def wall_scene(texture: np.ndarray, calib: Calib, distance_m: float = 8.0) -> list[Plane]:
    """A fronto-parallel wall ``z = distance_m`` painted with ``texture`` as camera 2 sees it at frame 0."""
    K = calib.P[2][:, :3]
    T_world_tex = np.linalg.inv(calib.T_cam_rect(2))
    return [Plane(normal=np.array([0.0, 0.0, 1.0]), offset=float(distance_m), texture=np.ascontiguousarray(texture),
                  K_tex=K, T_world_tex=T_world_tex)]


def write_planar_sequence(root: PathLike, seq: str, planes: Sequence[Plane], calib: Calib,
                          poses_cam0: np.ndarray, width: int, height: int, fps: float = 10.0) -> Path:
    """Write a KITTI odometry sequence of a planar world; returns the sequence folder.

    Writes ``<root>/sequences/<seq>/{image_2,image_3}/NNNNNN.png``, ``calib.txt``, ``times.txt``,
    ``<root>/poses/<seq>.txt`` (the camera-0 poses given) and the exact camera-2 depth maps in
    ``<root>/sequences/<seq>/depth_2/NNNNNN.png`` (KITTI uint16, metres x 256). Camera ``c`` at frame ``i``
    has the pose ``poses_cam0[i] @ inv(calib.T_cam_rect(c))``.
    """
    poses_cam0 = np.asarray(poses_cam0, dtype=np.float64)
    if poses_cam0.ndim != 3 or poses_cam0.shape[1:] != (4, 4):
        raise ValueError(f"poses_cam0 must be (N, 4, 4), got {poses_cam0.shape}")
    seq_dir = Path(root) / "sequences" / seq
    write_odometry_calib(seq_dir / "calib.txt", calib)
    write_times(seq_dir / "times.txt", np.arange(poses_cam0.shape[0]) / fps)
    write_poses(Path(root) / "poses" / f"{seq}.txt", poses_cam0)
    for i, P0 in enumerate(poses_cam0):
        for cam in (2, 3):
            T_world_cam = P0 @ np.linalg.inv(calib.T_cam_rect(cam))
            rgb, depth = render_view(planes, calib.P[cam][:, :3], T_world_cam, width, height)
            write_image(seq_dir / f"image_{cam}" / f"{i:06d}.png", rgb)
            if cam == 2:
                write_depth_png(seq_dir / "depth_2" / f"{i:06d}.png", depth)
    return seq_dir


def street_scene(calib: Calib, wall_m: float = 12.0, camera_height_m: float = 1.65, seed: int = 0) -> list[Plane]:
    """A procedural wall ``wall_m`` ahead over a procedural ground ``camera_height_m`` below camera 0 (y down)."""
    wall = wall_scene(procedural_texture(1242, 375, seed), calib, wall_m)[0]
    ground = Plane(normal=np.array([0.0, 1.0, 0.0]), offset=float(camera_height_m),
                   texture=procedural_texture(1242, 375, seed + 1), K_tex=wall.K_tex, T_world_tex=wall.T_world_tex)
    return [wall, ground]
