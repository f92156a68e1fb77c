"""F-PointNet box encoding: heading bins, size clusters, and the frustum frame <-> rectified camera frame.

Frames (all lengths in metres, angles in radians):

- ``rect``: KITTI's rectified camera-0 frame (x right, y down, z forward); labels live here, with
  ``location`` the *bottom* centre of the box and ``rotation_y`` the yaw about the camera y axis.
- ``frustum``: the frame of one 2D box. With ``(x_c, z_c)`` the ray through the box centre pixel (back-projected
  at 20 m, as F-PointNet does) and

      phi = pi/2 - atan2(z_c, x_c)                     (``rot_angle``)

  a point maps as ``p_frustum = rotation_y(-phi) @ p_rect`` and back as ``p_rect = rotation_y(phi) @ p_frustum``,
  ``rotation_y`` being KITTI's yaw matrix (:func:`pipeline.kitti.geometry.rotation_y`). In words: the points are
  rotated about the camera y axis by the angle ``-(pi/2 - atan2(z_c, x_c))``, which puts the box-centre ray on +z
  (x = 0, z > 0). A yaw ``ry`` in rect is ``ry - phi`` in the frustum frame. F-PointNet's pickles store
  ``frustum_angle = -atan2(z_c, x_c) = phi - pi/2`` and its loader rotates by ``pi/2 + frustum_angle``; its
  ``rotate_pc_along_y(pc, phi)`` is ``rotation_y(-phi)`` here.

The network regresses the *geometric* centre of the box (``location - (0, h/2, 0)``), a heading as one of
``NUM_HEADING_BIN`` bins plus a residual, and a size as one of ``NUM_SIZE_CLUSTER`` clusters (one per KITTI type,
F-PointNet's mean sizes) plus a residual. Sizes are ``(l, w, h)`` in this module, as in F-PointNet; KITTI labels
use ``(h, w, l)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch

from pipeline.errors import DataError
from pipeline.kitti.geometry import image_to_rect, rotation_y

NUM_HEADING_BIN = 12
"""Heading bins over [0, 2 pi): bin k is centred on k * 2 pi / 12, so it spans +-15 degrees around it."""

SIZE_CLASSES: tuple[str, ...] = ("Car", "Van", "Truck", "Pedestrian", "Person_sitting", "Cyclist", "Tram", "Misc")
"""F-PointNet's eight size clusters, one per KITTI type, in its order (``g_type2class``)."""

NUM_SIZE_CLUSTER = len(SIZE_CLASSES)

MEAN_SIZE_LWH = np.array([
    [3.88311640418, 1.62856739989, 1.52563191462],  # Car
    [5.06763659, 1.9007158, 2.20532825],  # Van
    [10.13586957, 2.58549199, 3.2520595],  # Truck
    [0.84422524, 0.66068622, 1.76255119],  # Pedestrian
    [0.80057803, 0.5983815, 1.27450867],  # Person_sitting
    [1.76282397, 0.59706367, 1.73698127],  # Cyclist
    [16.17150617, 2.53246914, 3.53079012],  # Tram
    [3.64300781, 1.54298177, 1.92320313],  # Misc
])
"""(8, 3) mean l, w, h [m] per size cluster: F-PointNet's published KITTI means (``g_type_mean_size``)."""

DETECT_CLASSES: tuple[str, ...] = ("Car", "Pedestrian", "Cyclist")
"""The classes the detector is trained for; the one-hot vector follows this order (F-PointNet's)."""

FRUSTUM_RAY_DEPTH_M = 20.0
"""Depth at which the box-centre pixel is back-projected to get the frustum ray (F-PointNet's choice)."""


# ----------------------------------------------------------------------------------------- angles
def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles [rad] wrapped to (-pi, pi] (KITTI's label range)."""
    a = np.mod(np.asarray(angle, dtype=np.float64), 2 * np.pi)
    return np.where(a > np.pi, a - 2 * np.pi, a)


def angle_to_class(angle: np.ndarray, num_bins: int = NUM_HEADING_BIN) -> tuple[np.ndarray, np.ndarray]:
    """Heading [rad] -> (bin (N,) int64, residual (N,) [rad] in [-pi/num_bins, pi/num_bins)).

    Bin k is centred on ``k * 2 pi / num_bins``; ``class_to_angle(*angle_to_class(a))`` equals ``a`` modulo 2 pi.
    """
    per_bin = 2 * np.pi / num_bins
    shifted = np.mod(np.mod(np.asarray(angle, dtype=np.float64), 2 * np.pi) + per_bin / 2, 2 * np.pi)
    cls = np.minimum(np.floor(shifted / per_bin).astype(np.int64), num_bins - 1)
    return cls, shifted - (cls * per_bin + per_bin / 2)


def class_to_angle(cls: np.ndarray, residual: np.ndarray, num_bins: int = NUM_HEADING_BIN,
                   wrap: bool = True) -> np.ndarray:
    """(bin, residual [rad]) -> heading [rad], wrapped to (-pi, pi] when ``wrap``."""
    a = np.asarray(cls, dtype=np.float64) * (2 * np.pi / num_bins) + np.asarray(residual, dtype=np.float64)
    return wrap_angle(a) if wrap else a


# ----------------------------------------------------------------------------------------- sizes and classes
def size_class_index(types: Sequence[str]) -> np.ndarray:
    """Size-cluster index (N,) of each KITTI type name; ``DataError`` for a type without a cluster."""
    lookup = {t: i for i, t in enumerate(SIZE_CLASSES)}
    try:
        return np.array([lookup[str(t)] for t in types], dtype=np.int64)
    except KeyError as e:
        raise DataError(f"type {e.args[0]!r} has no size cluster; known: {list(SIZE_CLASSES)}") from None


def size_to_class(types: Sequence[str], size_lwh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(types (N,), sizes (N, 3) l, w, h [m]) -> (cluster (N,) int64, residual (N, 3) [m] = size - cluster mean)."""
    size = np.asarray(size_lwh, dtype=np.float64).reshape(-1, 3)
    cls = size_class_index(types)
    if cls.shape[0] != size.shape[0]:
        raise ValueError(f"{cls.shape[0]} types but {size.shape[0]} sizes")
    return cls, size - MEAN_SIZE_LWH[cls]


def class_to_size(cls: np.ndarray, residual: np.ndarray) -> np.ndarray:
    """(cluster (N,), residual (N, 3) [m]) -> size (N, 3) l, w, h [m]."""
    return MEAN_SIZE_LWH[np.asarray(cls, dtype=np.int64)] + np.asarray(residual, dtype=np.float64).reshape(-1, 3)


def one_hot(types: Sequence[str], classes: Sequence[str] = DETECT_CLASSES) -> np.ndarray:
    """One-hot (N, len(classes)) float32 of type names; ``DataError`` for a type outside ``classes``."""
    lookup = {t: i for i, t in enumerate(classes)}
    out = np.zeros((len(types), len(classes)), np.float32)
    for i, t in enumerate(types):
        if str(t) not in lookup:
            raise DataError(f"type {t!r} is not one of the detector's classes {list(classes)}")
        out[i, lookup[str(t)]] = 1.0
    return out


# ----------------------------------------------------------------------------------------- frustum frame
def frustum_rotation_angle(box2d: np.ndarray, P: np.ndarray, ray_depth_m: float = FRUSTUM_RAY_DEPTH_M) -> np.ndarray:
    """``phi = pi/2 - atan2(z, x)`` (N,) [rad] of the ray through each 2D box centre (N, 4) x1, y1, x2, y2 [px].

    The centre pixel is back-projected through the 3x4 camera matrix ``P`` at ``ray_depth_m`` into rect.
    """
    b = np.asarray(box2d, dtype=np.float64).reshape(-1, 4)
    c = image_to_rect((b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2, np.full(b.shape[0], ray_depth_m), P)
    return np.pi / 2 - np.arctan2(c[:, 2], c[:, 0])


def _rotate_y(pts: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """``rotation_y(angle) @ p`` for (N, >=3) points with a scalar angle, or (F, N, >=3) with (F,) angles."""
    pts = np.asarray(pts)
    a = np.atleast_1d(np.asarray(angle, dtype=np.float64))
    R = rotation_y(a)
    if pts.ndim == 2 and pts.shape[1] >= 3 and a.shape[0] == 1:
        return pts[:, :3].astype(np.float64) @ R[0].T
    if pts.ndim == 3 and pts.shape[2] >= 3 and a.shape[0] == pts.shape[0]:
        return np.einsum("fij,fnj->fni", R, pts[..., :3].astype(np.float64))
    raise ValueError(f"points must be (N, >=3) with one angle or (F, N, >=3) with (F,) angles; "
                     f"got {pts.shape} and {a.shape}")


def rect_to_frustum(pts_rect: np.ndarray, rot_angle: np.ndarray) -> np.ndarray:
    """Rect points (N, >=3) [or (F, N, >=3)] -> frustum frame (same leading shape, 3): ``rotation_y(-phi) @ p``."""
    return _rotate_y(pts_rect, -np.asarray(rot_angle, dtype=np.float64))


def frustum_to_rect(pts_frustum: np.ndarray, rot_angle: np.ndarray) -> np.ndarray:
    """Frustum-frame points (N, >=3) [or (F, N, >=3)] -> rect: ``rotation_y(phi) @ p``."""
    return _rotate_y(pts_frustum, rot_angle)


# ----------------------------------------------------------------------------------------- box <-> targets
@dataclass(frozen=True)
class BoxTargets:
    """Regression targets of F boxes in their frustum frames.

    Attributes:
        center: (F, 3) geometric box centre in the frustum frame [m].
        heading_class: (F,) int64 heading bin of ``ry - phi``.
        heading_residual: (F,) [rad] within the bin.
        size_class: (F,) int64 size cluster (the box's type).
        size_residual: (F, 3) l, w, h minus the cluster mean [m].
    """

    center: np.ndarray
    heading_class: np.ndarray
    heading_residual: np.ndarray
    size_class: np.ndarray
    size_residual: np.ndarray

    def __len__(self) -> int:
        return int(self.center.shape[0])


def box_center_rect(dimensions_hwl: np.ndarray, location: np.ndarray) -> np.ndarray:
    """Geometric centre (N, 3) in rect of KITTI boxes (bottom-centre ``location``, y down): location - (0, h/2, 0)."""
    d = np.asarray(dimensions_hwl, dtype=np.float64).reshape(-1, 3)
    c = np.asarray(location, dtype=np.float64).reshape(-1, 3).copy()
    c[:, 1] -= d[:, 0] / 2
    return c


def encode_boxes(types: Sequence[str], dimensions_hwl: np.ndarray, location: np.ndarray, rot_y: np.ndarray,
                 rot_angle: np.ndarray) -> BoxTargets:
    """KITTI boxes (rect; h, w, l; bottom centre; yaw) seen from frustums with ``rot_angle`` (F,) -> targets."""
    d = np.asarray(dimensions_hwl, dtype=np.float64).reshape(-1, 3)
    phi = np.asarray(rot_angle, dtype=np.float64).reshape(-1)
    ry = np.asarray(rot_y, dtype=np.float64).reshape(-1)
    n = d.shape[0]
    if not (len(types) == n == phi.shape[0] == ry.shape[0] == np.asarray(location).reshape(-1, 3).shape[0]):
        raise ValueError(f"box arrays disagree in length: types {len(types)}, dimensions {n}, "
                         f"location {np.asarray(location).reshape(-1, 3).shape[0]}, rot_y {ry.shape[0]}, "
                         f"rot_angle {phi.shape[0]}")
    centre = rect_to_frustum(box_center_rect(d, location)[:, None, :], phi)[:, 0, :] if n else np.zeros((0, 3))
    hcls, hres = angle_to_class(ry - phi)
    scls, sres = size_to_class(types, d[:, [2, 1, 0]])
    return BoxTargets(centre, hcls, hres, scls, sres)


def decode_boxes(center_frustum: np.ndarray, heading_frustum: np.ndarray, size_lwh: np.ndarray,
                 rot_angle: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Boxes in frustum frames -> KITTI label fields in rect.

    Args:
        center_frustum: (F, 3) geometric centres [m].
        heading_frustum: (F,) yaw in the frustum frame [rad].
        size_lwh: (F, 3) l, w, h [m].
        rot_angle: (F,) each frustum's ``phi``.

    Returns:
        dimensions (F, 3) h, w, l; location (F, 3) bottom centre in rect; rotation_y (F,) in (-pi, pi].
    """
    c = np.asarray(center_frustum, dtype=np.float64).reshape(-1, 3)
    s = np.asarray(size_lwh, dtype=np.float64).reshape(-1, 3)
    phi = np.asarray(rot_angle, dtype=np.float64).reshape(-1)
    head = np.asarray(heading_frustum, dtype=np.float64).reshape(-1)
    if not (c.shape[0] == s.shape[0] == phi.shape[0] == head.shape[0]):
        raise ValueError(f"box arrays disagree in length: center {c.shape[0]}, heading {head.shape[0]}, "
                         f"size {s.shape[0]}, rot_angle {phi.shape[0]}")
    loc = frustum_to_rect(c[:, None, :], phi)[:, 0, :] if c.shape[0] else np.zeros((0, 3))
    loc[:, 1] += s[:, 2] / 2
    return s[:, [2, 1, 0]].copy(), loc, wrap_angle(head + phi)


# ----------------------------------------------------------------------------------------- torch corners
_SX = (1.0, 1.0, -1.0, -1.0, 1.0, 1.0, -1.0, -1.0)
_SY = (1.0, 1.0, 1.0, 1.0, -1.0, -1.0, -1.0, -1.0)
_SZ = (1.0, -1.0, -1.0, 1.0, 1.0, -1.0, -1.0, 1.0)


def box_corners_torch(center: torch.Tensor, heading: torch.Tensor, size_lwh: torch.Tensor) -> torch.Tensor:
    """Differentiable corners (B, 8, 3) of boxes given by geometric centre (B, 3), yaw (B,) and l, w, h (B, 3).

    Same corner order and yaw convention as :func:`pipeline.kitti.geometry.box_corners` (corners 0-3 on the
    bottom face, y = centre y + h/2), which stays the project's reference; this is its torch twin for losses.
    """
    if center.ndim != 2 or center.shape[1] != 3 or size_lwh.shape != center.shape or heading.shape != center.shape[:1]:
        raise ValueError(f"expected center (B, 3), heading (B,), size (B, 3); got {tuple(center.shape)}, "
                         f"{tuple(heading.shape)}, {tuple(size_lwh.shape)}")
    sx, sy, sz = (torch.tensor(v, dtype=center.dtype, device=center.device) / 2 for v in (_SX, _SY, _SZ))
    lx = size_lwh[:, 0:1] * sx  # (B, 8)
    ly = size_lwh[:, 2:3] * sy
    lz = size_lwh[:, 1:2] * sz
    c, s = torch.cos(heading)[:, None], torch.sin(heading)[:, None]
    x = c * lx + s * lz
    z = -s * lx + c * lz
    return torch.stack([x, ly, z], dim=2) + center[:, None, :]
