"""Geometry between KITTI's frames: Velodyne -> rectified camera 0 -> image pixels, and 3D boxes.

Frames: Velodyne (x forward, y left, z up), rectified camera 0 ("rect": x right, y down, z forward),
image pixels (u right, v down; integer coordinates are pixel centres, 0-based). All lengths in metres.
The projected depth of a point for camera i is the third homogeneous coordinate of ``P[i] @ X_rect``,
i.e. its z in camera i's own frame, as in KITTI's depth-completion maps.
"""

from __future__ import annotations

import numpy as np

from pipeline.kitti.calib import Calib


def _check_points(pts: np.ndarray, name: str) -> np.ndarray:
    pts = np.asarray(pts)
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise ValueError(f"{name} must be (N, >=3), got {pts.shape}")
    return pts


def transform_points(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply a 4x4 (or 3x4) rigid transform to (N, 3) points; returns (N, 3) float64."""
    pts = _check_points(pts, "points")[:, :3].astype(np.float64, copy=False)
    return pts @ T[:3, :3].T + T[:3, 3]


def velo_to_rect(pts_velo: np.ndarray, calib: Calib) -> np.ndarray:
    """Velodyne points (N, >=3) -> rectified camera-0 frame (N, 3)."""
    return transform_points(calib.T_rect_velo, pts_velo)


def rect_to_velo(pts_rect: np.ndarray, calib: Calib) -> np.ndarray:
    """Rectified camera-0 points (N, 3) -> Velodyne frame (N, 3)."""
    return transform_points(np.linalg.inv(calib.T_rect_velo), pts_rect)


def rect_to_image(pts_rect: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project rectified points (N, 3) with a 3x4 ``P``: returns pixels (N, 2) and depth (N,) [m].

    Points with depth <= 0 get non-finite or meaningless pixels: filter on depth first.
    """
    pts = _check_points(pts_rect, "pts_rect")[:, :3].astype(np.float64, copy=False)
    h = pts @ P[:, :3].T + P[:, 3]
    depth = h[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = h[:, :2] / depth[:, None]
    return uv, depth


def image_to_rect(u: np.ndarray, v: np.ndarray, depth: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Back-project pixels (u, v) with depth [m] (camera-i z) through ``P`` into the rectified frame (N, 3)."""
    u, v, depth = (np.asarray(a, dtype=np.float64).ravel() for a in (u, v, depth))
    h = np.stack([u * depth, v * depth, depth], axis=1)
    return np.linalg.solve(P[:, :3], (h - P[:, 3]).T).T


def depth_map_to_rect(depth_m: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Back-project every valid pixel (depth > 0) of an (H, W) map: rectified points (N, 3) and (N, 2) (v, u)."""
    v, u = np.nonzero(depth_m > 0)
    return image_to_rect(u, v, depth_m[v, u], P), np.stack([v, u], axis=1)


def project_velo(pts_velo: np.ndarray, calib: Calib, image_shape: tuple[int, int], cam: int = 2,
                 min_depth: float = 0.1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project a scan into camera ``cam``.

    Returns integer pixel indices (M, 2) as (row v, column u) after rounding, depths (M,) [m], and the
    indices (M,) into ``pts_velo`` of the points kept: depth > ``min_depth`` and inside ``image_shape`` (H, W).
    """
    H, W = image_shape
    uv, depth = rect_to_image(velo_to_rect(pts_velo, calib), calib.P[cam])
    front = depth > min_depth
    uv_r = np.full(uv.shape, -1, dtype=np.int64)
    uv_r[front] = np.rint(uv[front]).astype(np.int64)
    keep = front & (uv_r[:, 0] >= 0) & (uv_r[:, 0] < W) & (uv_r[:, 1] >= 0) & (uv_r[:, 1] < H)
    idx = np.nonzero(keep)[0]
    return uv_r[idx][:, ::-1], depth[idx], idx


def sparse_depth_from_scan(pts_velo: np.ndarray, calib: Calib, image_shape: tuple[int, int], cam: int = 2,
                           min_depth: float = 0.1) -> np.ndarray:
    """Sparse depth image (H, W) float32 [m] of a scan: the nearest return per pixel, 0 elsewhere."""
    vu, depth, _ = project_velo(pts_velo, calib, image_shape, cam, min_depth)
    H, W = image_shape
    flat = vu[:, 0] * W + vu[:, 1]
    order = np.lexsort((depth, flat))  # by pixel, then nearest first
    first = np.ones(order.shape, bool)
    first[1:] = flat[order][1:] != flat[order][:-1]
    out = np.zeros(H * W, np.float32)
    out[flat[order][first]] = depth[order][first]
    return out.reshape(H, W)


def project_scan(scan: np.ndarray, calib: Calib, shape: tuple[int, int], cam: int = 2) -> np.ndarray:
    """Sparse depth (H, W) float32 [m] of a Velodyne scan seen by camera ``cam`` (default 2, KITTI's left colour).

    The public name of :func:`sparse_depth_from_scan` (the project's one projection, P[cam] @ R0_rect @
    Tr_velo_to_cam): points more than 0.1 m in front of the camera that land inside the image, rounded to the
    nearest pixel, the nearest return winning per pixel; 0 elsewhere. Depth is the point's z in camera ``cam``.

    Args:
        scan: (N, >=3) points [m] in the Velodyne frame (e.g. :func:`pipeline.kitti.files.read_velodyne`'s (N, 4)).
        calib: the frame's :class:`~pipeline.kitti.calib.Calib` (object, odometry or raw calibration).
        shape: (H, W) of the camera's image [px].
        cam: camera index, 0..3.

    Raises:
        ValueError: a scan that is not (N, >=3) or not finite, a shape that is not two positive integers.
    """
    scan = _check_points(scan, "scan")
    if not np.isfinite(scan[:, :3]).all():
        raise ValueError("scan holds non-finite coordinates")
    if len(shape) != 2 or not all(isinstance(n, (int, np.integer)) and n > 0 for n in shape):
        raise ValueError(f"shape must be (H, W), two positive integers, got {tuple(shape)}")
    if not isinstance(calib, Calib):
        raise TypeError(f"calib must be a pipeline.kitti.calib.Calib, got {type(calib).__name__}")
    if cam not in range(len(calib.P)):
        raise ValueError(f"cam must be 0..{len(calib.P) - 1}, got {cam}")
    return sparse_depth_from_scan(scan, calib, (int(shape[0]), int(shape[1])), cam)


# ----------------------------------------------------------------------------------------- boxes
def rotation_y(angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) about the camera y axis (KITTI's rotation_y)."""
    a = np.asarray(angle, dtype=np.float64).reshape(-1)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((a.shape[0], 3, 3))
    R[:, 0, 0], R[:, 0, 2], R[:, 1, 1], R[:, 2, 0], R[:, 2, 2] = c, s, 1.0, -s, c
    return R


def box_corners(dimensions_hwl: np.ndarray, location: np.ndarray, rot_y: np.ndarray) -> np.ndarray:
    """Corners (N, 8, 3) of KITTI boxes in the rectified camera frame.

    Args:
        dimensions_hwl: (N, 3) h, w, l [m].
        location: (N, 3) bottom centre x, y, z [m].
        rot_y: (N,) yaw about camera y [rad].

    Corners 0-3 are the bottom face (y = location y), 4-7 the top face, in the same order;
    corner 0 is at (+l/2, +w/2) in the box frame (x along the length).
    """
    d = np.asarray(dimensions_hwl, dtype=np.float64).reshape(-1, 3)
    loc = np.asarray(location, dtype=np.float64).reshape(-1, 3)
    h, w, l = d[:, 0:1], d[:, 1:2], d[:, 2:3]
    sx = np.array([1, 1, -1, -1, 1, 1, -1, -1]) / 2.0
    sz = np.array([1, -1, -1, 1, 1, -1, -1, 1]) / 2.0
    sy = np.array([0, 0, 0, 0, -1, -1, -1, -1], dtype=np.float64)
    local = np.stack([l * sx, h * sy, w * sz], axis=2)  # (N, 8, 3)
    return np.einsum("nij,nkj->nki", rotation_y(rot_y), local) + loc[:, None, :]


def points_in_boxes(pts_rect: np.ndarray, dimensions_hwl: np.ndarray, location: np.ndarray,
                    rot_y: np.ndarray) -> np.ndarray:
    """(N_boxes, N_points) bool: which rectified points (N, 3) lie inside which KITTI box (faces included)."""
    pts = _check_points(pts_rect, "pts_rect")[:, :3].astype(np.float64, copy=False)
    d = np.asarray(dimensions_hwl, dtype=np.float64).reshape(-1, 3)
    loc = np.asarray(location, dtype=np.float64).reshape(-1, 3)
    R = rotation_y(rot_y)
    local = np.einsum("nji,npj->npi", R, pts[None, :, :] - loc[:, None, :])  # R^T (p - loc)
    h, w, l = d[:, 0:1], d[:, 1:2], d[:, 2:3]
    return ((np.abs(local[..., 0]) <= l / 2) & (local[..., 1] <= 0) & (local[..., 1] >= -h)
            & (np.abs(local[..., 2]) <= w / 2))


def box_to_image_bbox(corners_rect: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Axis-aligned 2D boxes (N, 4) x1, y1, x2, y2 [px] around projected corners (N, 8, 3), unclipped."""
    n = corners_rect.shape[0]
    uv, _ = rect_to_image(corners_rect.reshape(-1, 3), P)
    uv = uv.reshape(n, 8, 2)
    return np.concatenate([uv.min(axis=1), uv.max(axis=1)], axis=1)


def observation_angle(location: np.ndarray, rot_y: np.ndarray) -> np.ndarray:
    """KITTI alpha [rad] from rotation_y and the ray to the box centre: alpha = ry - atan2(x, z), wrapped to (-pi, pi]."""
    loc = np.asarray(location, dtype=np.float64).reshape(-1, 3)
    a = np.asarray(rot_y, dtype=np.float64) - np.arctan2(loc[:, 0], loc[:, 2])
    return (a + np.pi) % (2 * np.pi) - np.pi
