"""Rectification of the sparse LiDAR depth against the pseudo depth, and the GT+ map (DenseLiDAR, III-B, III-D).

LiDAR and camera sit at different places, so after projection some far returns show through near objects
(the penetration problem). The pseudo depth fills from the nearest depths, so a sparse pixel that differs
from it by more than a threshold is one of those and is dropped. The paper gives no threshold; the only
public re-implementation uses 1.0 m, the default here (a config value upstream).
"""

from __future__ import annotations

import numpy as np

#: Default rectification threshold [m].
DEFAULT_RECTIFY_THRESHOLD_M = 1.0


def check_depth_pair(a: np.ndarray, b: np.ndarray, name_a: str, name_b: str) -> tuple[np.ndarray, np.ndarray]:
    """Both maps as float32 (H, W) of one shape; otherwise TypeError (type, dtype) or ValueError (shape) naming
    the map (a caller's contract: depth files are checked by their readers)."""
    for x, name in ((a, name_a), (b, name_b)):
        if not isinstance(x, np.ndarray):
            raise TypeError(f"{name} must be an (H, W) numpy depth map in metres, got {type(x).__name__}")
        if x.ndim != 2:
            raise ValueError(f"{name} must be an (H, W) depth map in metres, got shape {x.shape}")
        if not np.issubdtype(x.dtype, np.floating):
            raise TypeError(f"{name} must be float depth in metres, got dtype {x.dtype}")
    if a.shape != b.shape:
        raise ValueError(f"{name_a} and {name_b} must have the same shape, got {a.shape} and {b.shape}")
    return a.astype(np.float32, copy=False), b.astype(np.float32, copy=False)


def check_threshold(threshold_m: float, name: str = "threshold_m") -> float:
    """Return ``threshold_m`` as a float, raising ValueError unless it is finite and > 0."""
    t = float(threshold_m)
    if not (np.isfinite(t) and t > 0):
        raise ValueError(f"{name} must be a finite value > 0 m, got {threshold_m}")
    return t


def penetration_mask(sparse_m: np.ndarray, pseudo_m: np.ndarray,
                     threshold_m: float = DEFAULT_RECTIFY_THRESHOLD_M) -> np.ndarray:
    """Sparse pixels to drop, (H, W) bool: a value (> 0) with |sparse - pseudo| > ``threshold_m`` [m].

    A sparse pixel where the pseudo depth is empty (0) differs from it by its whole depth and is dropped too.
    """
    s, p = check_depth_pair(sparse_m, pseudo_m, "sparse depth", "pseudo depth")
    t = check_threshold(threshold_m)
    return (s > 0) & (np.abs(s - p) > t)


def rectify(sparse_m: np.ndarray, pseudo_m: np.ndarray,
            threshold_m: float = DEFAULT_RECTIFY_THRESHOLD_M) -> np.ndarray:
    """Rectified sparse depth (H, W) float32 [m]: ``sparse_m`` with :func:`penetration_mask` pixels set to 0.

    Inputs are not modified.
    """
    drop = penetration_mask(sparse_m, pseudo_m, threshold_m)
    out = np.array(sparse_m, dtype=np.float32, copy=True)
    out[drop] = 0.0
    return out


def gt_plus(gt_m: np.ndarray, rectified_m: np.ndarray) -> np.ndarray:
    """GT+ (H, W) float32 [m]: the ground truth, supplemented with the rectified sparse depth where GT is empty."""
    g, r = check_depth_pair(gt_m, rectified_m, "ground-truth depth", "rectified sparse depth")
    return np.where(g > 0, g, np.maximum(r, 0.0)).astype(np.float32, copy=False)
