"""Indoor (NYUv2) depth metrics: RMSE, REL and delta < 1.25, as the NYUv2 depth-completion work reports them.

Unlike the KITTI devkit (:mod:`pipeline.eval.depth`) nothing is filled and nothing is averaged per image: the
errors are over the pixels of one map whose ground truth lies in 0 < gt <= ``max_depth_m`` (10 m). A
prediction <= 0 there is scored as it stands (REL 1, never within delta). Depths are (H, W) metres.
"""

from __future__ import annotations

import numpy as np

from pipeline.errors import DataError

DELTA1_THRESHOLD = 1.25


def indoor_depth_metrics(pred_m: np.ndarray, gt_m: np.ndarray, max_depth_m: float = 10.0) -> dict:
    """RMSE, REL and delta1 of one predicted depth map against its ground truth.

    Args:
        pred_m: (H, W) predicted depth [m].
        gt_m: (H, W) ground-truth depth [m]; pixels outside 0 < gt <= ``max_depth_m`` (and NaN) are not scored.
        max_depth_m: deepest scored ground truth [m].

    Returns:
        ``rmse_m`` [m]; ``rel``, the mean of |pred - gt| / gt; ``delta1``, the share (0..1) of pixels with
        max(pred / gt, gt / pred) < 1.25; ``pixels``, the number of scored pixels. DataError when none.
    """
    pred = np.asarray(pred_m)
    gt = np.asarray(gt_m)
    if pred.ndim != 2 or gt.ndim != 2:
        raise ValueError(f"prediction and ground truth must be (H, W) maps, got {pred.shape} and {gt.shape}")
    if pred.shape != gt.shape:
        raise ValueError(f"prediction is {pred.shape} but ground truth is {gt.shape}: they must have the same (H, W)")
    m = (gt > 0) & (gt <= max_depth_m)
    n = int(m.sum())
    if n == 0:
        raise DataError(f"ground truth has no valid pixel (0 < depth <= {max_depth_m:g} m; nothing to score)")
    p = pred[m].astype(np.float64)
    g = gt[m].astype(np.float64)
    err = p - g
    ok = p > 0
    ratio = np.full_like(g, np.inf)
    ratio[ok] = np.maximum(p[ok] / g[ok], g[ok] / p[ok])
    return {"rmse_m": float(np.sqrt(np.mean(err * err))), "rel": float(np.mean(np.abs(err) / g)),
            "delta1": float(np.mean(ratio < DELTA1_THRESHOLD)), "pixels": n}
