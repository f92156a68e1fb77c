"""Post-processing of a predicted dense depth against the pseudo depth (DenseLiDAR, section VI).

A predicted pixel whose difference with the pseudo depth exceeds a threshold is an outlier and is removed
(set to 0). The threshold is global (the paper sweeps 10, 5, 3 and 1 m) or the paper's dynamic rule:
0.1 m for pixels closer than 10 m, 0.3 m from 10 m to 40 m, 0.5 m beyond 40 m.

Which depth decides the range for the dynamic rule: the **pseudo depth** by default (``range_from``).
The pseudo depth is the reference the prediction is tested against and is fixed before the network runs,
so the tolerance a pixel gets does not depend on the value under test: a prediction cannot move itself
into a looser band by predicting farther. The two choices differ only for pixels within 0.5 m of a band
edge (farther from the reference they are removed either way); ``range_from="pred"`` is kept for
comparison.
"""

from __future__ import annotations

from typing import Optional, Union

import numpy as np

from pipeline.completion.rectify import check_depth_pair, check_threshold

DYNAMIC = "dynamic"
#: The dynamic rule as (upper edge of the range band [m], threshold [m]); bands are [0, 10), [10, 40], (40, inf).
DYNAMIC_BANDS_M = ((10.0, 0.1), (40.0, 0.3), (float("inf"), 0.5))
RANGE_FROM = ("pseudo", "pred")

Threshold = Union[float, str, None]


PP_MODES = ("dynamic", "global", "none")


def pp_threshold(mode: str, threshold_m: float) -> Threshold:
    """The ``postprocess`` threshold of a config's ``pp_mode`` / ``pp_threshold_m``: ``"dynamic"``, the global
    threshold [m], or None (no post-processing)."""
    if mode not in PP_MODES:
        raise ValueError(f"pp_mode must be one of {PP_MODES}, got {mode!r}")
    return {"dynamic": DYNAMIC, "global": float(threshold_m), "none": None}[mode]


def dynamic_threshold(range_m: np.ndarray) -> np.ndarray:
    """Per-pixel dynamic threshold [m] for a depth map [m]: 0.1 below 10 m, 0.3 for 10-40 m, 0.5 beyond 40 m.

    10 m itself takes 0.3 m and 40 m itself 0.3 m ("closer than 10 m", "beyond 40 m").
    """
    r = np.asarray(range_m, dtype=np.float32)
    return np.where(r < DYNAMIC_BANDS_M[0][0], np.float32(DYNAMIC_BANDS_M[0][1]),
                    np.where(r <= DYNAMIC_BANDS_M[1][0], np.float32(DYNAMIC_BANDS_M[1][1]),
                             np.float32(DYNAMIC_BANDS_M[2][1]))).astype(np.float32, copy=False)


def keep_mask(pred_m: np.ndarray, pseudo_m: np.ndarray, threshold: Threshold = DYNAMIC,
              range_from: str = "pseudo") -> np.ndarray:
    """Pixels kept by post-processing, (H, W) bool.

    A pixel is kept where the prediction has a value (> 0), the pseudo depth has one (> 0: without a reference
    there is nothing to check against) and |pred - pseudo| <= threshold. ``threshold`` is a global value [m],
    ``"dynamic"`` for the paper's range rule (range taken from ``range_from``: ``"pseudo"`` or ``"pred"``),
    or None to keep every predicted pixel.
    """
    pred, pseudo = check_depth_pair(pred_m, pseudo_m, "predicted depth", "pseudo depth")
    has = pred > 0
    if threshold is None:
        return has
    if range_from not in RANGE_FROM:
        raise ValueError(f"range_from must be one of {RANGE_FROM}, got {range_from!r}")
    if isinstance(threshold, str):
        if threshold != DYNAMIC:
            raise ValueError(f"threshold must be a value in metres, {DYNAMIC!r} or None, got {threshold!r}")
        thr = dynamic_threshold(pseudo if range_from == "pseudo" else pred)
    else:
        thr = np.float32(check_threshold(threshold, "threshold"))
    return has & (pseudo > 0) & (np.abs(pred - pseudo) <= thr)


def postprocess(pred_m: np.ndarray, pseudo_m: np.ndarray, threshold: Threshold = DYNAMIC,
                range_from: str = "pseudo", out: Optional[np.ndarray] = None) -> np.ndarray:
    """Post-processed prediction (H, W) float32 [m]: pixels outside :func:`keep_mask` set to 0.

    Inputs are not modified; ``out`` (float32 (H, W)) receives the result when given.
    """
    keep = keep_mask(pred_m, pseudo_m, threshold, range_from)
    if out is None:
        out = np.zeros(keep.shape, np.float32)
    elif out.dtype != np.float32:
        raise TypeError(f"out must be a float32 array, got dtype {out.dtype}")
    elif out.shape != keep.shape:
        raise ValueError(f"out must have shape {keep.shape}, got {out.shape}")
    else:
        out.fill(0.0)
    np.copyto(out, pred_m, where=keep, casting="same_kind")
    return out
