"""The DenseLiDAR unit's inputs indoors (the paper's NYUv2 study, Table 7), on arrays (no I/O).

Indoors the sparse depth is not a LiDAR scan: N pixels are sampled uniformly from the dense depth
(:func:`pipeline.nyu.protocol.sample_points`). The unit and its three designs are KITTI's (pseudo depth,
rectification, a DCU predicting a residual, the structural loss); what is adapted to these inputs, and why:

- **No top crop.** KITTI's top rows have no LiDAR returns; a NYUv2 frame has depth everywhere, so training
  crops come from the whole frame (``completion.top_crop`` 0 in ``configs/indoor_default.yaml``).
- **Depth range 10 m.** Points are sampled, ground truth scored and predictions clipped within
  0 < d <= ``max_depth_m`` (the NYUv2 protocols' 10 m), instead of KITTI's 2-80 m (floor ``min_depth_m``
  0.1 m indoors: the Kinect sees from about 0.5 m, and the LiDAR's 2 m floor would clip half a room).
- **Pseudo depth** (:func:`indoor_pseudo_depth`). IP-Basic's kernels are sized for a 64-line scan whose points
  lie a few pixels apart; 100 uniform points in 480x640 lie about 55 px apart, 10000 about 5.5 px. The fast
  fill's steps that only reorder or pick existing depths are kept (diamond dilation, 5x5 closing, 7x7 fill,
  median 5); its column extrapolation and 31x31 fill are off (they stand for the scan's empty top rows, which
  uniform sampling does not have); every pixel still empty then takes the depth of the nearest filled pixel,
  and the Gaussian 5x5 is applied last, to the dense map. IP-Basic blurs before the holes are filled, mixing
  the inverted map's zeros into the border of every filled patch (at 100 points, every patch is border).
- **Pseudo GT.** The structural loss (L_grad + L_SSIM) compares with the pseudo GT, KITTI's fill of its
  semi-dense GT. NYUv2's depth (and the synthetic world's) is dense, so the dense GT itself is the pseudo GT.
- **Rectification** is kept, with KITTI's threshold: a sample taken from the depth map itself has no
  penetration, so it should drop almost nothing; the evaluation counts the points that reach the unit.

The baseline ``dcu`` (all three designs off: raw sampled points and their mask into the DCU, depth predicted
directly, L_depth only) is the stand-in for DeepLiDAR, not DeepLiDAR itself (three DCUs, surface normals).

Depth maps are (H, W) float32 metres in the colour camera's image frame, 0 meaning no value.
"""

from __future__ import annotations

import math
from typing import Mapping, Protocol

import cv2
import numpy as np

from pipeline.completion.dataset import FrameInputs
from pipeline.completion.pseudo_depth import FillConfig, pseudo_depth
from pipeline.completion.rectify import rectify
from pipeline.errors import DataError
from pipeline.nyu.protocol import MAX_DEPTH_M, NYU_HW, ma_protocol, nyu_intrinsics, sample_points

PROTOCOLS = ("paper", "ma")
METHODS = ("denselidar", "dcu")
"""The two trained methods: the DenseLiDAR unit and the single-DCU baseline (the stand-in for DeepLiDAR)."""
EVAL_SEED_WORD = 7_2021
"""Entropy word of the evaluation draws (:func:`eval_seed`): apart from the training draws' seeds."""


def indoor_fill(max_depth_m: float = MAX_DEPTH_M) -> FillConfig:
    """IP-Basic's fast fill as indoors uses it: no extrapolation, no blur (module docstring); depths up to
    ``max_depth_m`` [m] are kept (the inversion offset lies 1 m above it)."""
    return FillConfig(multiscale=False, extrapolate=False, median=True, blur="none", max_depth_m=max_depth_m + 1.0)


def fill_nearest(depth_m: np.ndarray) -> np.ndarray:
    """(H, W) float32 [m]: every empty pixel (<= 0) takes the depth of the nearest (Euclidean) filled pixel.

    A map without any filled pixel is returned as zeros. The input is not modified.
    """
    from scipy.ndimage import distance_transform_edt

    d = np.asarray(depth_m, dtype=np.float32)
    if d.ndim != 2:
        raise ValueError(f"depth_m must be an (H, W) map, got shape {d.shape}")
    empty = ~(d > 0)
    if not empty.any():
        return d.copy()
    if empty.all():
        return np.zeros_like(d)
    rows, cols = distance_transform_edt(empty, return_distances=False, return_indices=True)
    return d[rows, cols]


def indoor_pseudo_depth(sparse_m: np.ndarray, max_depth_m: float = MAX_DEPTH_M) -> np.ndarray:
    """Pseudo dense depth (H, W) float32 [m] of sampled indoor points (module docstring): IP-Basic's fast fill
    without extrapolation and blur, the nearest filled depth in every remaining hole, then the Gaussian 5x5.

    Dense (no zeros) whenever ``sparse_m`` holds at least one point in (0.1, ``max_depth_m``] m.
    """
    filled = fill_nearest(pseudo_depth(sparse_m, indoor_fill(max_depth_m)))
    return cv2.GaussianBlur(filled, (5, 5), 0)


def eval_seed(index: int, n: int) -> int:
    """Seed of the evaluation draw of ``n`` points in frame ``index`` of a split: the same pixels at every
    evaluation, different draws for different frames and counts."""
    return int(np.random.SeedSequence([EVAL_SEED_WORD, int(index), int(n)]).generate_state(1)[0])


def log_uniform_count(rng: np.random.Generator, lo: int, hi: int) -> int:
    """A number of points drawn log-uniformly from [``lo``, ``hi``] (rounded; ``lo`` = ``hi`` gives it)."""
    if not 1 <= lo <= hi:
        raise ValueError(f"need 1 <= lo <= hi, got lo={lo}, hi={hi}")
    n = int(round(math.exp(rng.uniform(math.log(lo), math.log(hi)))))
    return min(max(n, lo), hi)


def protocol_frame(rgb: np.ndarray, depth_m: np.ndarray, protocol: str) -> tuple[np.ndarray, np.ndarray]:
    """A NYUv2 frame (RGB (480, 640, 3) uint8, depth (480, 640) [m]) under ``protocol``: ``paper`` keeps the full
    frame, ``ma`` resizes to 240x320 and centre-crops 228x304 (:func:`pipeline.nyu.protocol.ma_protocol`)."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {PROTOCOLS}, got {protocol!r}")
    if rgb.shape != (*NYU_HW, 3) or depth_m.shape != NYU_HW:
        raise ValueError(f"a NYUv2 frame is RGB (480, 640, 3) and depth (480, 640), got {rgb.shape} and {depth_m.shape}")
    if protocol == "paper":
        return rgb, depth_m
    f = ma_protocol(rgb, depth_m, nyu_intrinsics())
    return f.rgb, f.depth_m


def capped_depth(depth_m: np.ndarray, max_depth_m: float = MAX_DEPTH_M) -> np.ndarray:
    """(H, W) float32 [m]: ``depth_m`` where 0 < d <= ``max_depth_m``, 0 elsewhere (NaN included)."""
    d = np.asarray(depth_m, dtype=np.float32)
    return np.where((d > 0) & (d <= max_depth_m), d, np.float32(0.0)).astype(np.float32, copy=False)


def prepare_indoor_inputs(rgb: np.ndarray, sparse_m: np.ndarray, gt_m: np.ndarray | None = None, *,
                          rectification: bool = True, rectify_threshold_m: float = 1.0,
                          max_depth_m: float = MAX_DEPTH_M) -> FrameInputs:
    """The unit's inputs from sampled points: :func:`indoor_pseudo_depth`, (optionally) rectified points, and
    the ground truth capped at ``max_depth_m``, which is also the pseudo GT (module docstring).

    ValueError unless the arrays share one (H, W) (a caller's contract).
    """
    if rgb.shape[:2] != sparse_m.shape or (gt_m is not None and gt_m.shape != sparse_m.shape):
        raise ValueError(f"RGB {rgb.shape[:2]}, sparse {sparse_m.shape} and GT "
                         f"{None if gt_m is None else gt_m.shape} must have the same (H, W)")
    sparse = np.asarray(sparse_m, dtype=np.float32)
    pseudo = indoor_pseudo_depth(sparse, max_depth_m)
    sparse_in = rectify(sparse, pseudo, rectify_threshold_m) if rectification else sparse
    gt = None if gt_m is None else capped_depth(gt_m, max_depth_m)
    return FrameInputs(rgb, sparse, sparse_in, pseudo, gt, gt)


def sample_frame_points(depth_m: np.ndarray, n: int, seed: int, max_depth_m: float, path=None) -> np.ndarray:
    """:func:`pipeline.nyu.protocol.sample_points`, its DataError (too few valid pixels) naming ``path``."""
    try:
        return sample_points(depth_m, n, seed, max_depth_m)
    except DataError as e:
        raise DataError(e.message, path) from None


class Predictor(Protocol):
    """What :func:`score_indoor_frame` needs of a trained unit (:class:`pipeline.completion.infer.Completer`)."""

    rectification: bool
    rectify_threshold_m: float

    def predict(self, inputs: FrameInputs) -> tuple[np.ndarray, float]: ...


def score_indoor_frame(rgb: np.ndarray, depth_m: np.ndarray, index: int, samples, predictors: Mapping[str, Predictor],
                       max_depth_m: float = MAX_DEPTH_M, path=None) -> dict[str, dict[str, dict]]:
    """RMSE [m], REL and delta1 of the pseudo depth and of every predictor on one frame, per number of points.

    For each ``n`` in ``samples`` the same ``n`` pixels (:func:`eval_seed` of ``index`` and ``n``) feed every
    method; each predictor gets them rectified or not as its checkpoint was trained, and its prediction is
    clipped to ``max_depth_m``. Returns ``{"pseudo": {"<n>": metrics}, <name>: {"<n>": metrics}}``, the metrics
    of :func:`pipeline.eval.indoor_depth.indoor_depth_metrics` plus, for predictors, ``points_in`` (the points
    the unit received). ``path`` names the frame's file in a DataError (fewer valid pixels than ``n``).
    """
    from pipeline.eval.indoor_depth import indoor_depth_metrics

    gt = capped_depth(depth_m, max_depth_m)
    out: dict[str, dict[str, dict]] = {"pseudo": {}, **{name: {} for name in predictors}}
    for n in samples:
        sparse = sample_frame_points(depth_m, int(n), eval_seed(index, int(n)), max_depth_m, path)
        pseudo = indoor_pseudo_depth(sparse, max_depth_m)
        out["pseudo"][str(n)] = indoor_depth_metrics(pseudo, gt, max_depth_m)
        for name, p in predictors.items():
            sparse_in = rectify(sparse, pseudo, p.rectify_threshold_m) if p.rectification else sparse
            pred, _ = p.predict(FrameInputs(rgb, sparse, sparse_in, pseudo))
            rep = indoor_depth_metrics(np.minimum(pred, max_depth_m), gt, max_depth_m)
            rep["points_in"] = int(np.count_nonzero(sparse_in))
            out[name][str(n)] = rep
    return out
