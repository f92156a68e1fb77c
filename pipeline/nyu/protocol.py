"""NYUv2 evaluation protocols on arrays (pure numpy and cv2.resize; no I/O).

- The common protocol (Ma et al. and most later work), :func:`ma_protocol`: resize the 480x640 frame to
  240x320, centre-crop 228x304, intrinsics halved and the principal point shifted by the crop; then
  ``MA_SAMPLES`` (500) points sampled (:func:`sample_points`), depths capped at ``MAX_DEPTH_M`` (10 m).
- The DenseLiDAR paper's protocol: the labelled set split 2:1 (:func:`pipeline.nyu.layouts.labelled_split`),
  N uniformly sampled points, N in ``PAPER_SAMPLE_COUNTS``, the same 10 m cap, full 480x640 frames.

Images are (H, W, 3) in the colour camera's image frame (row down, column right); depths (H, W) in metres,
0 (or any value <= 0, or NaN) meaning "no value"; intrinsics K are 3x3 in pixels, with the principal point
scaled as the common protocol scales it (``c * s``, not ``(c + 0.5) * s - 0.5``).
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from pipeline.errors import DataError

NYU_HW = (480, 640)
"""Size [px] (rows, columns) of a NYUv2 frame."""
NYU_FX, NYU_FY, NYU_CX, NYU_CY = 518.857901, 519.469611, 325.582449, 253.736166
"""Kinect colour-camera intrinsics [px] of the 640x480 NYUv2 frames (NYU toolbox)."""

MA_RESIZE_HW = (240, 320)
MA_CROP_HW = (228, 304)
MA_SAMPLES = 500
MAX_DEPTH_M = 10.0
PAPER_SAMPLE_COUNTS = (100, 300, 500, 1000, 3000, 5000, 10000)
"""Numbers of sampled points of the DenseLiDAR paper's NYUv2 study (its Table 7)."""


class ProtocolFrame(NamedTuple):
    """A frame after :func:`ma_protocol`: ``rgb`` (228, 304, 3), ``depth_m`` (228, 304) metres, ``K`` (3, 3)
    float64 pixels of the cropped image."""

    rgb: np.ndarray
    depth_m: np.ndarray
    K: np.ndarray


def nyu_intrinsics() -> np.ndarray:
    """K (3, 3) float64 [px] of NYUv2's 640x480 colour frames (a new array each call)."""
    return np.array([[NYU_FX, 0.0, NYU_CX], [0.0, NYU_FY, NYU_CY], [0.0, 0.0, 1.0]])


def ma_protocol(rgb: np.ndarray, depth_m: np.ndarray, K: np.ndarray) -> ProtocolFrame:
    """The common protocol's geometry: resize to 240x320, centre-crop 228x304, K to match.

    Args:
        rgb: (480, 640, 3) colour image (bilinear resize, ``cv2.INTER_LINEAR``).
        depth_m: (480, 640) depth [m] (nearest-neighbour resize, ``cv2.INTER_NEAREST``: no mixed depths).
        K: (3, 3) intrinsics [px] of the 480x640 frame.

    Returns:
        :class:`ProtocolFrame` with fx, fy, cx, cy halved, then cx - 8 and cy - 6 (the crop's left / top).
        The inputs are not modified.
    """
    rgb = np.asarray(rgb)
    depth_m = np.asarray(depth_m)
    K = np.asarray(K, dtype=np.float64)
    if rgb.shape != (*NYU_HW, 3):
        raise ValueError(f"rgb must be (480, 640, 3), got shape {rgb.shape}")
    if depth_m.shape != NYU_HW:
        raise ValueError(f"depth_m must be (480, 640), got shape {depth_m.shape}")
    if K.shape != (3, 3):
        raise ValueError(f"K must be (3, 3), got shape {K.shape}")
    (rh, rw), (ch, cw) = MA_RESIZE_HW, MA_CROP_HW
    top, left = (rh - ch) // 2, (rw - cw) // 2
    rgb_s = cv2.resize(rgb, (rw, rh), interpolation=cv2.INTER_LINEAR)
    depth_s = cv2.resize(depth_m, (rw, rh), interpolation=cv2.INTER_NEAREST)
    scale = np.diag([rw / NYU_HW[1], rh / NYU_HW[0], 1.0])
    K_out = scale @ K
    K_out[0, 2] -= left
    K_out[1, 2] -= top
    return ProtocolFrame(np.ascontiguousarray(rgb_s[top:top + ch, left:left + cw]),
                         np.ascontiguousarray(depth_s[top:top + ch, left:left + cw]), K_out)


def valid_depth_mask(depth_m: np.ndarray, max_depth_m: float = MAX_DEPTH_M) -> np.ndarray:
    """(H, W) bool: pixels the protocols use, 0 < depth <= ``max_depth_m`` [m] (NaN excluded)."""
    d = np.asarray(depth_m)
    if d.ndim != 2:
        raise ValueError(f"depth_m must be an (H, W) map, got shape {d.shape}")
    return (d > 0) & (d <= max_depth_m)


def sample_points(depth_m: np.ndarray, n: int, seed: int, max_depth_m: float = MAX_DEPTH_M) -> np.ndarray:
    """Sparse depth: ``n`` pixels drawn uniformly, without replacement, among those with 0 < depth <= max.

    Args:
        depth_m: (H, W) dense depth [m].
        n: number of points (>= 1).
        seed: seed of the draw; the same map and seed give the same pixels at every call.
        max_depth_m: deepest usable depth [m].

    Returns:
        (H, W) array of ``depth_m``'s dtype: the depth at the ``n`` drawn pixels, 0 elsewhere. DataError when
        fewer than ``n`` pixels are valid.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    d = np.asarray(depth_m)
    valid = np.flatnonzero(valid_depth_mask(d, max_depth_m))
    if valid.size < n:
        raise DataError(f"only {valid.size} valid pixels (0 < depth <= {max_depth_m:g} m), cannot sample {n}")
    picked = np.random.default_rng(seed).choice(valid, size=int(n), replace=False)
    out = np.zeros_like(d)
    out.flat[picked] = d.flat[picked]
    return out
