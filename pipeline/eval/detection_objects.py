"""How good the boxes are, object by object: each ground-truth box and its best prediction.

AP needs enough objects to mean anything (KITTI's R40 AP of a class with one or two valid boxes in the split
can only take a few values); the per-object view does not. For every ground-truth box of a class (any
difficulty, DontCare excluded) the prediction of the same class in its frame with the largest 3D IoU is its
match; when no prediction overlaps it, the prediction whose centre is nearest. Reported per class: the
number of boxes, the share that has a prediction of its class in the frame, and the medians of the match's
3D IoU and of its centre error (Euclidean distance of the box centres in the rectified camera frame [m]).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from pipeline.eval.detection import iou_2d, iou_3d, labels_to_boxes3d
from pipeline.kitti.files import Labels
from pipeline.kitti.geometry import points_in_boxes


@dataclass(frozen=True)
class ObjectMatches:
    """Per ground-truth box of a class: best 3D IoU (0 without a prediction) and centre error [m] (NaN without)."""

    best_iou: np.ndarray
    centre_error_m: np.ndarray

    def summary(self) -> dict[str, Optional[float]]:
        """``{"objects", "matched_share", "median_best_iou_3d", "median_centre_error_m"}`` (None without objects)."""
        n = int(self.best_iou.size)
        has = np.isfinite(self.centre_error_m)
        return {"objects": n,
                "matched_share": float(has.mean()) if n else None,
                "median_best_iou_3d": float(np.median(self.best_iou)) if n else None,
                "median_centre_error_m": float(np.median(self.centre_error_m[has])) if has.any() else None}


def _median_or_none(v: Sequence[float]) -> Optional[float]:
    return float(np.median(v)) if len(v) else None


def _mean_or_none(v: Sequence[float]) -> Optional[float]:
    return float(np.mean(v)) if len(v) else None


def box_centres(boxes3d: np.ndarray) -> np.ndarray:
    """(N, 3) geometric centres of (N, 7) ``x, y, z, h, w, l, ry`` boxes (KITTI's location is the bottom centre)."""
    c = np.asarray(boxes3d, np.float64)[:, :3].copy()
    c[:, 1] -= np.asarray(boxes3d, np.float64)[:, 3] / 2
    return c


def match_objects(gt_frames: Sequence[Labels], det_frames: Sequence[Labels], cls: str) -> ObjectMatches:
    """Best prediction of every ground-truth box of class ``cls`` (see the module docstring)."""
    if len(gt_frames) != len(det_frames):
        raise ValueError(f"{len(gt_frames)} ground-truth frames but {len(det_frames)} detection frames")
    ious, errs = [], []
    for gt, det in zip(gt_frames, det_frames):
        g = gt.select(gt.type == cls)
        if len(g) == 0:
            continue
        gb = labels_to_boxes3d(g)
        d = det.select(det.type == cls) if len(det) else det
        if len(d) == 0:
            ious.append(np.zeros(len(g)))
            errs.append(np.full(len(g), np.nan))
            continue
        db = labels_to_boxes3d(d)
        iou = iou_3d(gb, db)
        dist = np.linalg.norm(box_centres(gb)[:, None, :] - box_centres(db)[None, :, :], axis=2)
        best = np.where(iou.max(axis=1) > 0, iou.argmax(axis=1), dist.argmin(axis=1))
        rows = np.arange(len(g))
        ious.append(iou[rows, best])
        errs.append(dist[rows, best])
    if not ious:
        return ObjectMatches(np.zeros(0), np.zeros(0))
    return ObjectMatches(np.concatenate(ious), np.concatenate(errs))


def detections_profile(gt_frames: Sequence[Labels], det_frames: Sequence[Labels], cls: str,
                       match_iou: float = 0.5, background_iou: float = 0.3) -> dict[str, Optional[float]]:
    """What a set of 2D detections of class ``cls`` looks like against the ground truth, per frame and by score.

    A detection *matches* when its 2D IoU with a ground-truth box of the class is at least ``match_iou``; it is
    *background* when its IoU with every ground-truth box (any class, DontCare excluded) is below
    ``background_iou``. Returns the frames, ground-truth boxes of the class per frame and their median height
    [px], detections per frame, the shares of matching and background detections and their median scores
    (None where there are none): the numbers that tell why one world's AP_2D differs from another's.
    """
    if len(gt_frames) != len(det_frames):
        raise ValueError(f"{len(gt_frames)} ground-truth frames but {len(det_frames)} detection frames")
    heights, match_s, bg_s, n_det, n_gt = [], [], [], 0, 0
    for gt, det in zip(gt_frames, det_frames):
        g = gt.select(gt.type == cls)
        n_gt += len(g)
        heights.extend((g.bbox[:, 3] - g.bbox[:, 1]).tolist())
        d = det.select(det.type == cls) if len(det) else det
        if len(d) == 0:
            continue
        n_det += len(d)
        scores = d.score if d.score is not None else np.zeros(len(d))
        own = iou_2d(d.bbox, g.bbox).max(axis=1) if len(g) else np.zeros(len(d))
        others = gt.select(gt.type != "DontCare")
        anyc = iou_2d(d.bbox, others.bbox).max(axis=1) if len(others) else np.zeros(len(d))
        match_s.extend(scores[own >= match_iou].tolist())
        bg_s.extend(scores[anyc < background_iou].tolist())
    n = max(len(gt_frames), 1)
    med = _median_or_none
    return {"frames": len(gt_frames), "gt_per_frame": n_gt / n, "median_gt_height_px": med(heights),
            "detections_per_frame": n_det / n, "matched_share": len(match_s) / n_det if n_det else None,
            "background_share": len(bg_s) / n_det if n_det else None, "median_score_matched": med(match_s),
            "median_score_background": med(bg_s)}


def frustum_box_purity(points_rect: np.ndarray, from_sparse: np.ndarray, types: Sequence[str], box2d: np.ndarray,
                       frame_ids: Sequence[int], gt: "dict[int, Labels]", *, iou_min: float = 0.5,
                       margin_m: float = 0.1) -> dict[str, dict[str, Optional[float]]]:
    """Where a frustum's points lie against the object it was cut for: per class, over the frustums whose 2D box
    overlaps a ground-truth box of their class by ``iou_min`` (2D IoU; the best such box is the object), the
    mean share of the scan's points and of the filled (depth-map) points inside that object's 3D box enlarged
    by ``margin_m`` on every side, and the median range offset [m] of either kind within 1 m (bird's eye) of the
    box centre: range (distance from the camera in x-z) of the point minus that of the centre (negative: in front).

    Args:
        points_rect: (F, N, >=3) the frustums' points, rectified camera frame [m].
        from_sparse: (F, N) bool, True for the scan's points.
        types, box2d, frame_ids: each frustum's class, 2D box [px] and frame.
        gt: frame id -> that frame's ground-truth labels.
    Returns: {class: {"frustums": matched count, "scan_in_box", "fill_in_box", "scan_range_offset_m",
    "fill_range_offset_m"}} (None where a kind has no point).
    """
    # per class: matched frustums, and per kind (scan, filled) the in-box shares and the range offsets
    acc: dict[str, dict] = {}
    for i, (cls, fid) in enumerate(zip(types, frame_ids)):
        labels = gt.get(int(fid))
        if labels is None:
            continue
        idx = np.flatnonzero(labels.type == cls)
        if not len(idx):
            continue
        ious = iou_2d(np.asarray(box2d[i], dtype=np.float64)[None], labels.bbox[idx])[0]
        if ious.max() < iou_min:
            continue
        j = idx[int(np.argmax(ious))]
        pts = np.asarray(points_rect[i])[:, :3]
        scan = np.asarray(from_sparse[i], dtype=bool)
        loc = labels.location[j]
        inside = points_in_boxes(pts, labels.dimensions[j] + 2 * margin_m, loc + np.array([0.0, margin_m, 0.0]),
                                 labels.rotation_y[j])[0]
        near = np.hypot(pts[:, 0] - loc[0], pts[:, 2] - loc[2]) < 1.0
        offset = np.hypot(pts[:, 0], pts[:, 2]) - np.hypot(loc[0], loc[2])
        row = acc.setdefault(str(cls), {"frustums": 0, "scan": ([], []), "fill": ([], [])})
        row["frustums"] += 1
        for kind, sel in (("scan", scan), ("fill", ~scan)):
            if sel.any():
                row[kind][0].append(float(inside[sel].mean()))
            if (sel & near).any():
                row[kind][1].append(float(np.median(offset[sel & near])))
    return {c: {"frustums": row["frustums"],
                **{f"{kind}_in_box": _mean_or_none(row[kind][0]) for kind in ("scan", "fill")},
                **{f"{kind}_range_offset_m": _median_or_none(row[kind][1]) for kind in ("scan", "fill")}}
            for c, row in sorted(acc.items())}
