"""Fewer LiDAR lines from a 64-line input (the paper's sparsity study, Table 4).

The sparse depth map is back-projected through the calibration into the Velodyne frame; each point's
elevation angle (seen from the Velodyne origin) places it on a row of the range-view image, i.e. a laser
beam: the nearest of the HDL-64E's nominal beam elevations (upper block +2 to -8.33 degrees in 1/3 degree
steps, lower block -8.83 to -24.33 degrees in 1/2 degree steps). Keeping every 2nd / 4th row gives 32 / 16
lines, projected again into the image.
"""

from __future__ import annotations

import numpy as np

from pipeline.kitti.calib import Calib
from pipeline.kitti.geometry import depth_map_to_rect, rect_to_velo


def elevation_deg(pts_velo: np.ndarray) -> np.ndarray:
    """Elevation angle [deg] of Velodyne-frame points (N, 3) above the sensor's horizontal plane."""
    p = np.asarray(pts_velo, np.float64)
    return np.degrees(np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1])))


HDL64E_ELEVATIONS_DEG = np.concatenate([2.0 - np.arange(32) / 3.0, -8.0 - 5.0 / 6.0 - 0.5 * np.arange(32)])
"""Nominal elevations [deg] of the 64 beams, highest first."""


def beam_ids(elev_deg: np.ndarray, beams_deg: np.ndarray = HDL64E_ELEVATIONS_DEG) -> np.ndarray:
    """Range-view row (N,) per point: the index of the nearest beam elevation in ``beams_deg`` (highest first)."""
    e = np.asarray(elev_deg, np.float64)
    b = np.asarray(beams_deg, np.float64)
    order = np.argsort(-b)
    edges = (b[order][1:] + b[order][:-1]) / 2  # descending
    return order[np.searchsorted(-edges, -e)]


def subsample_lines(sparse_m: np.ndarray, calib: Calib, keep_every: int, cam: int = 2,
                    beams_deg: np.ndarray = HDL64E_ELEVATIONS_DEG) -> np.ndarray:
    """Sparse depth (H, W) [m] keeping only every ``keep_every``-th LiDAR beam (1: unchanged)."""
    if keep_every < 1:
        raise ValueError(f"keep_every must be >= 1, got {keep_every}")
    d = np.asarray(sparse_m, np.float32)
    if keep_every == 1:
        return d.copy()
    pts, vu = depth_map_to_rect(d, calib.P[cam])
    ids = beam_ids(elevation_deg(rect_to_velo(pts, calib)), beams_deg)
    keep = ids % keep_every == 0
    out = np.zeros_like(d)
    out[vu[keep, 0], vu[keep, 1]] = d[vu[keep, 0], vu[keep, 1]]
    return out
