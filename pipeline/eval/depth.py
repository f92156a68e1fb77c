"""Depth-completion metrics: the KITTI devkit's (evaluate_depth) and the DenseLiDAR paper's.

Devkit rules (REFERENCE section 5):

- a pixel is scored where the ground truth is > 0;
- holes (values <= 0) in the prediction are first filled: in each row an interior gap takes the smaller of its
  two neighbouring valid values, then each row is extended to its borders with its first / last valid value,
  then each column likewise (top / bottom only; a row left without any value stays a hole);
- a pixel still without a prediction is scored as the devkit scores it, with its "no value" marker -1 m;
- MAE, RMSE [m] and iMAE, iRMSE [1/m] are computed per image, then averaged over images (reported in mm
  and 1/km).

The paper's metrics (section IV) work on arrays: RMSE against GT+ (:func:`rmse_gt_plus`), RMSE on edge
pixels of the pseudo ground truth (:func:`rmse_edge`), :func:`density` and :func:`kitti_outlier_ratio`.
All depths are (H, W) arrays in metres with 0 (or any value <= 0) meaning "no value".
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator, Optional

import numpy as np

from pipeline.errors import DataError
from pipeline.fsutil import list_files
from pipeline.kitti.files import read_depth_png, read_png_info

DEVKIT_MISSING_M = -1.0
"""Depth the devkit gives a pixel that has no prediction after filling (its internal "invalid" marker)."""


# Shape checks of arrays a caller passes raise ValueError (a programming error, shown with its traceback);
# problems of a user's file (sizes, no valid GT pixel) raise DataError, naming the file where it is known.
def _check_map(x: np.ndarray, name: str) -> np.ndarray:
    x = np.asarray(x)
    if x.ndim != 2:
        raise ValueError(f"{name} must be an (H, W) depth map, got shape {x.shape}")
    return x


def _check_same_shape(a: np.ndarray, b: np.ndarray, name_a: str, name_b: str) -> None:
    if a.shape != b.shape:
        raise ValueError(f"{name_a} is {a.shape} but {name_b} is {b.shape}: they must have the same (H, W)")


# ----------------------------------------------------------------------------------------- devkit
def _row_rule(flat: np.ndarray, vi: np.ndarray, w: int, q: np.ndarray) -> np.ndarray:
    """Row step of the devkit fill at hole pixels (flat indices ``q``): an interior gap takes the smaller of
    the nearest valid values left and right in its row, a leading / trailing gap the row's first / last valid
    value; 0 where the row holds no valid value. ``vi``: sorted flat indices of the valid pixels."""
    r = q // w
    pos = np.searchsorted(vi, q)
    n = vi.size
    right = vi[np.minimum(pos, n - 1)]
    left = vi[np.maximum(pos - 1, 0)]
    has_r = (pos < n) & (right // w == r)
    has_l = (pos > 0) & (left // w == r)
    vr, vl = flat[right], flat[left]
    return np.where(has_l & has_r, np.minimum(vl, vr), np.where(has_r, vr, np.where(has_l, vl, 0.0)))


def _filled_at(d: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Values [m] of the devkit-filled map ``d`` at pixels (rows, cols), float64; 0 where still without value.

    Rows step first (:func:`_row_rule`); a pixel of a row without any valid value then takes, by the column
    step, the row-filled value of its column in the first non-empty row when it lies above it, or in the last
    non-empty row when it lies below it; rows between non-empty rows stay empty (the devkit only extends
    columns to the borders).
    """
    h, w = d.shape
    valid = d > 0
    vals = d[rows, cols].astype(np.float64)
    hole = ~valid[rows, cols]
    if not hole.any():
        return vals
    vals[hole] = 0.0
    flat = d.ravel()
    vi = np.flatnonzero(valid)
    if vi.size == 0:
        return vals
    hr, hc = rows[hole], cols[hole]
    filled = _row_rule(flat, vi, w, hr * w + hc)
    row_has = valid.any(axis=1)
    top, bottom = int(vi[0] // w), int(vi[-1] // w)
    empty = ~row_has[hr]
    for sel, src in ((empty & (hr < top), top), (empty & (hr > bottom), bottom)):
        if sel.any():
            c = hc[sel]
            v = d[src, c].astype(np.float64)
            miss = ~(v > 0)
            if miss.any():
                v[miss] = _row_rule(flat, vi, w, src * w + c[miss])
            filled[sel] = v
    vals[hole] = filled
    return vals


def fill_holes_devkit(pred_m: np.ndarray) -> np.ndarray:
    """The devkit's hole filling of a predicted depth map.

    Args:
        pred_m: (H, W) predicted depth [m]; values <= 0 are holes.

    Returns:
        (H, W) float64 depth [m]; pixels still without a value (only possible when whole rows are empty, or the
        whole map) are 0.
    """
    d = _check_map(pred_m, "prediction")
    out = np.where(d > 0, d, 0).astype(np.float64)
    rows, cols = np.nonzero(~(d > 0))
    if rows.size:
        out[rows, cols] = _filled_at(d, rows, cols)
    return out


@dataclass(frozen=True)
class DepthErrors:
    """Devkit errors of one image.

    Attributes:
        mae_m: mean absolute error [m].
        rmse_m: root mean square error [m].
        imae_per_m: mean absolute error of inverse depth [1/m].
        irmse_per_m: RMSE of inverse depth [1/m].
        pixels: number of scored pixels (ground truth > 0).
    """

    mae_m: float
    rmse_m: float
    imae_per_m: float
    irmse_per_m: float
    pixels: int

    def as_report(self) -> dict:
        """The four metrics in the devkit's reporting units (mm and 1/km)."""
        return {"rmse_mm": self.rmse_m * 1e3, "mae_mm": self.mae_m * 1e3,
                "irmse_per_km": self.irmse_per_m * 1e3, "imae_per_km": self.imae_per_m * 1e3}


def depth_errors(pred_m: np.ndarray, gt_m: np.ndarray, fill: bool = True) -> DepthErrors:
    """Devkit metrics of one predicted depth map against its ground truth.

    Args:
        pred_m: (H, W) predicted depth [m] (<= 0: no value).
        gt_m: (H, W) ground-truth depth [m] (<= 0: not scored).
        fill: apply the devkit's hole filling first (the devkit always does).

    Pixels without a prediction after filling are scored with the devkit's marker ``DEVKIT_MISSING_M`` (-1 m).
    """
    pred = _check_map(pred_m, "prediction")
    gt = _check_map(gt_m, "ground truth")
    _check_same_shape(pred, gt, "prediction", "ground truth")
    rows, cols = np.nonzero(gt > 0)
    n = int(rows.size)
    if n == 0:
        raise DataError("ground truth has no valid pixel (nothing to score)")
    d_est = _filled_at(pred, rows, cols) if fill else pred[rows, cols].astype(np.float64)
    d_est = np.where(d_est > 0, d_est, DEVKIT_MISSING_M)
    d_gt = gt[rows, cols].astype(np.float64)
    err = np.abs(d_gt - d_est)
    ierr = np.abs(1.0 / d_gt - 1.0 / d_est)
    return DepthErrors(
        mae_m=float(err.mean()), rmse_m=float(np.sqrt(np.mean(err * err))),
        imae_per_m=float(ierr.mean()), irmse_per_m=float(np.sqrt(np.mean(ierr * ierr))), pixels=n,
    )


@dataclass(frozen=True)
class DepthEvaluation:
    """Devkit metrics over a set of images: per-image errors and their mean over images.

    Attributes:
        frames: number of images.
        mae_m, rmse_m, imae_per_m, irmse_per_m: means over images of the per-image metrics.
        per_frame: image name -> :class:`DepthErrors`, in evaluation order.
    """

    frames: int
    mae_m: float
    rmse_m: float
    imae_per_m: float
    irmse_per_m: float
    per_frame: dict = field(default_factory=dict)

    def as_report(self) -> dict:
        """JSON layout of ``pipeline eval depth`` (mm and 1/km)."""
        return {"frames": self.frames, "rmse_mm": self.rmse_m * 1e3, "mae_mm": self.mae_m * 1e3,
                "irmse_per_km": self.irmse_per_m * 1e3, "imae_per_km": self.imae_per_m * 1e3,
                "per_frame": {k: v.as_report() for k, v in self.per_frame.items()}}


def evaluate_depth(pairs: Iterable[tuple[str, np.ndarray, np.ndarray]], fill: bool = True) -> DepthEvaluation:
    """Devkit metrics over images given as ``(name, pred_m, gt_m)`` triples (an iterator is consumed lazily)."""
    per_frame: dict[str, DepthErrors] = {}
    for name, pred_m, gt_m in pairs:
        try:
            per_frame[name] = depth_errors(pred_m, gt_m, fill)
        except DataError as e:
            raise DataError(e.message, e.path or name) from None
    if not per_frame:
        raise ValueError("no images to evaluate")
    vals = np.array([[e.mae_m, e.rmse_m, e.imae_per_m, e.irmse_per_m] for e in per_frame.values()])
    m = vals.mean(axis=0)
    return DepthEvaluation(len(per_frame), float(m[0]), float(m[1]), float(m[2]), float(m[3]), per_frame)


# ----------------------------------------------------------------------------------------- files
def depth_png_pairs(gt_dir: os.PathLike | str, pred_dir: os.PathLike | str) -> list[tuple[str, Path, Path]]:
    """Pair ground-truth and predicted PNGs by their path relative to the folders (``name.png`` at the top).

    Every ground-truth PNG needs a prediction of the same name and size; extra predictions are ignored.
    """
    gt_dir, pred_dir = Path(gt_dir), Path(pred_dir)
    for d, what in ((gt_dir, "ground-truth"), (pred_dir, "prediction")):
        if not d.is_dir():
            raise DataError(f"{what} folder not found", d)
    gts = list_files(gt_dir, "*.png", recursive=True)
    if not gts:
        raise DataError("no PNG files found", gt_dir)
    pairs = []
    for g in gts:
        rel = g.relative_to(gt_dir)
        p = pred_dir / rel
        if not p.is_file():
            raise DataError(f"no prediction for ground truth {g}", p)
        gi, pi = read_png_info(g), read_png_info(p)
        if (gi.width, gi.height) != (pi.width, pi.height):
            raise DataError(f"prediction is {pi.width}x{pi.height} but ground truth {g} is {gi.width}x{gi.height}", p)
        pairs.append((rel.as_posix(), g, p))
    return pairs


def iter_depth_pngs(pairs: list[tuple[str, Path, Path]]) -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
    """Read paired PNGs lazily as ``(name, pred_m, gt_m)``."""
    for name, g, p in pairs:
        gt = read_depth_png(g)
        pred = read_depth_png(p)
        if gt.shape != pred.shape:
            raise DataError(f"prediction is {pred.shape[1]}x{pred.shape[0]} but ground truth {g} is "
                            f"{gt.shape[1]}x{gt.shape[0]}", p)
        if not (gt > 0).any():
            raise DataError("ground truth has no valid pixel (nothing to score)", g)
        yield name, pred, gt


def evaluate_depth_dirs(gt_dir: os.PathLike | str, pred_dir: os.PathLike | str, fill: bool = True) -> DepthEvaluation:
    """Devkit metrics of the uint16 depth PNGs in ``pred_dir`` against those in ``gt_dir``, paired by name."""
    return evaluate_depth(iter_depth_pngs(depth_png_pairs(gt_dir, pred_dir)), fill)


# ----------------------------------------------------------------------------------------- paper metrics
def _valid_pairs(pred_m: np.ndarray, ref_m: np.ndarray, mask: Optional[np.ndarray]) -> np.ndarray:
    pred = _check_map(pred_m, "prediction")
    ref = _check_map(ref_m, "reference")
    _check_same_shape(pred, ref, "prediction", "reference")
    m = (pred > 0) & (ref > 0)
    if mask is not None:
        mask = _check_map(mask, "mask")
        _check_same_shape(mask, ref, "mask", "reference")
        m &= mask.astype(bool)
    return m


def valid_pixel_errors(depth_m: np.ndarray, ref_m: np.ndarray, mask: Optional[np.ndarray] = None) -> tuple[float, float, int]:
    """MAE [m], RMSE [m] and pixel count over pixels where both ``depth_m`` and ``ref_m`` are > 0 (and ``mask``).

    No hole filling: this is how a sparse map (raw or rectified LiDAR, GT, GT+) is scored against a reference
    (the paper's Table 2). Returns NaN errors when no pixel qualifies.
    """
    m = _valid_pairs(depth_m, ref_m, mask)
    n = int(m.sum())
    if n == 0:
        return float("nan"), float("nan"), 0
    e = np.asarray(depth_m, np.float64)[m] - np.asarray(ref_m, np.float64)[m]
    return float(np.abs(e).mean()), float(np.sqrt(np.mean(e * e))), n


def rmse_gt_plus(pred_m: np.ndarray, gt_plus_m: np.ndarray) -> float:
    """RMSE_GT+ [m]: RMSE of the prediction against GT+ over pixels where both are > 0 (NaN if none)."""
    return valid_pixel_errors(pred_m, gt_plus_m)[1]


def edge_mask(pseudo_gt_m: np.ndarray) -> np.ndarray:
    """Edge pixels of a pseudo ground truth: gradient magnitude above the mean gradient magnitude of the map.

    The gradient is the central difference (one-sided at the borders, ``np.gradient``) in x and y, in metres
    per pixel; the mean is over all pixels of the map. Returns an (H, W) bool mask.
    """
    d = _check_map(pseudo_gt_m, "pseudo ground truth").astype(np.float64)
    if min(d.shape) < 2:
        raise ValueError(f"pseudo ground truth must be at least 2x2, got {d.shape}")
    gy, gx = np.gradient(d)
    mag = np.hypot(gx, gy)
    return mag > mag.mean()


def rmse_edge(pred_m: np.ndarray, gt_plus_m: np.ndarray, pseudo_gt_m: np.ndarray) -> float:
    """RMSE_Edge [m]: RMSE against GT+ on the edge pixels (:func:`edge_mask`) of the pseudo ground truth."""
    pseudo = _check_map(pseudo_gt_m, "pseudo ground truth")
    _check_same_shape(pseudo, _check_map(gt_plus_m, "GT+"), "pseudo ground truth", "GT+")
    return valid_pixel_errors(pred_m, gt_plus_m, edge_mask(pseudo))[1]


def density(depth_m: np.ndarray, mask: Optional[np.ndarray] = None) -> float:
    """Fraction (0..1) of pixels with a value (> 0), over the whole map or over ``mask``."""
    d = _check_map(depth_m, "depth")
    if mask is None:
        return float((d > 0).mean())
    mask = _check_map(mask, "mask").astype(bool)
    _check_same_shape(mask, d, "mask", "depth")
    n = int(mask.sum())
    return float((d[mask] > 0).sum() / n) if n else float("nan")


def kitti_outlier_ratio(depth_m: np.ndarray, ref_m: np.ndarray, min_depth_m: float = 3.0,
                        max_rel_err: float = 0.05) -> float:
    """KITTI outlier ratio (0..1) as the paper defines it, after Uhrig et al. 2017.

    Over pixels where both maps are > 0: the fraction whose reference depth exceeds ``min_depth_m`` and whose
    relative error ``|d - ref| / ref`` exceeds ``max_rel_err``. NaN when no pixel qualifies.
    """
    m = _valid_pairs(depth_m, ref_m, None)
    n = int(m.sum())
    if n == 0:
        return float("nan")
    d = np.asarray(depth_m, np.float64)[m]
    r = np.asarray(ref_m, np.float64)[m]
    out = (r > min_depth_m) & (np.abs(d - r) > max_rel_err * r)
    return float(out.sum() / n)
