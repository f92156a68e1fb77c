"""KITTI object-detection AP (2D, BEV, 3D, AOS), as the official devkit (and OpenPCDet's port) computes it.

The rules (REFERENCE section 5), per class (Car, Pedestrian, Cyclist) and difficulty (easy, moderate, hard):

- ground truth: a box of the class is *valid* when its 2D height > 40 / 25 / 25 px, occlusion <= 0 / 1 / 2 and
  truncation <= 0.15 / 0.3 / 0.5; otherwise it is *ignored* (neither a hit nor a miss, but it may absorb a
  detection), and so are the neighbouring classes (Van for Car, Person_sitting for Pedestrian); all other
  classes take no part;
- detections: of the class and at least 40 / 25 / 25 px high -> scored; lower than that (of any class) ->
  ignored (may match, never a false positive); other classes take no part;
- matching, per frame, ground truth in file order: a match needs overlap strictly above the threshold (Car 0.7,
  others 0.5; ``loose``: Car 0.7 / 0.5 / 0.5 and others 0.5 / 0.25 / 0.25 for 2D / BEV / 3D). To pick the score
  thresholds, each ground truth takes the highest-scoring free candidate; the scores of the true positives
  give (at most) 41 thresholds spread over recall. At each threshold, each ground truth takes the free scored
  candidate of largest overlap (else the first free ignored one);
- in the 2D metric, unmatched detections covering a DontCare region (intersection over the detection's area
  above the threshold) are not false positives;
- precision at each threshold, then interpolated as the maximum over later thresholds; AP R40 is the mean of
  entries 1..40 of the 41, AP R11 of entries 0, 4, .., 40; AOS replaces the true-positive count by the sum of
  (1 + cos(alpha_gt - alpha_det)) / 2 and uses the 2D matches.

Boxes: 2D boxes are (N, 4) ``x1, y1, x2, y2`` [px]; 3D boxes are (N, 7) ``x, y, z, h, w, l, ry`` in the
rectified camera frame [m, rad], location at the bottom centre (KITTI's label layout). BEV IoU is the exact
rotated-rectangle IoU in the x-z plane (convex polygon clipping, vectorised); 3D IoU multiplies the BEV
intersection by the overlap of the y ranges ``[y - h, y]``.

Per-frame statistics (:func:`frame_ap_statistics`): matching is per frame, so the AP of any multiset of the
frames (a bootstrap resample: frames drawn with replacement) follows exactly from each frame's true-positive
scores of the threshold-finding matching and each frame's TP / FP counts of the final matching as step functions
of the threshold; :class:`FrameAPStatistics` holds them and gives AP R40 of many multisets at once.

Everything here is vectorised over boxes, frames, classes, difficulties and metrics; the only Python loops run
over the 4 clip edges of the polygon clipper, over the position of a ground truth within its frame in the
greedy matching, over batches of threshold columns or resamples (bounded memory), and over the problems
(class, difficulty) of the per-frame statistics.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from pipeline.errors import DataError
from pipeline.fsutil import list_files
from pipeline.kitti.files import Labels, read_id_list, read_labels
from pipeline.kitti.geometry import box_corners

CLASSES = ("Car", "Pedestrian", "Cyclist")
DIFFICULTIES = ("easy", "moderate", "hard")
METRICS = ("2d", "bev", "3d")
"""Overlap metrics; AOS ("aos") is computed on the 2D matches."""

MIN_HEIGHT_PX = (40.0, 25.0, 25.0)
MAX_OCCLUSION = (0, 1, 2)
MAX_TRUNCATION = (0.15, 0.3, 0.5)
NEIGHBOUR_CLASS = {"car": "van", "pedestrian": "person_sitting"}
N_SAMPLE_PTS = 41

MIN_OVERLAP = {
    "Car": {"2d": 0.7, "bev": 0.7, "3d": 0.7},
    "Pedestrian": {"2d": 0.5, "bev": 0.5, "3d": 0.5},
    "Cyclist": {"2d": 0.5, "bev": 0.5, "3d": 0.5},
}
"""The official thresholds (the devkit's first set)."""

MIN_OVERLAP_LOOSE = {
    "Car": {"2d": 0.7, "bev": 0.5, "3d": 0.5},
    "Pedestrian": {"2d": 0.5, "bev": 0.25, "3d": 0.25},
    "Cyclist": {"2d": 0.5, "bev": 0.25, "3d": 0.25},
}
"""The devkit's second ("loose") set."""

_CHUNK = 1 << 16  # pairs per polygon-clipping batch (bounds memory)


# ----------------------------------------------------------------------------------------- overlaps
def _check_boxes(b: np.ndarray, cols: int, name: str) -> np.ndarray:
    b = np.asarray(b, dtype=np.float64)
    if b.ndim != 2 or b.shape[1] != cols:
        raise ValueError(f"{name} must be (N, {cols}), got {b.shape}")
    return b


def overlap_2d_pairs(a: np.ndarray, b: np.ndarray, criterion: str = "union") -> np.ndarray:
    """Overlap of paired 2D boxes (P, 4) and (P, 4): intersection over union (``criterion="union"``) or over the
    area of ``a`` (``"a"``, the devkit's DontCare test); 0 where the boxes do not overlap. Returns (P,)."""
    a = _check_boxes(a, 4, "boxes a")
    b = _check_boxes(b, 4, "boxes b")
    if a.shape != b.shape:
        raise ValueError(f"paired boxes must have the same shape, got {a.shape} and {b.shape}")
    iw = np.minimum(a[:, 2], b[:, 2]) - np.maximum(a[:, 0], b[:, 0])
    ih = np.minimum(a[:, 3], b[:, 3]) - np.maximum(a[:, 1], b[:, 1])
    hit = (iw > 0) & (ih > 0)
    inter = np.where(hit, iw * ih, 0.0)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    if criterion == "union":
        denom = area_a + (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]) - inter
    elif criterion == "a":
        denom = area_a
    else:
        raise ValueError(f"unknown criterion {criterion!r}")
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(hit, inter / np.where(hit, denom, 1.0), 0.0)


def iou_2d(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """2D IoU of every box in ``a`` (N, 4) with every box in ``b`` (M, 4) [px]; returns (N, M)."""
    a = _check_boxes(a, 4, "boxes a")
    b = _check_boxes(b, 4, "boxes b")
    ia, ib = np.meshgrid(np.arange(len(a)), np.arange(len(b)), indexing="ij")
    return overlap_2d_pairs(a[ia.ravel()], b[ib.ravel()]).reshape(len(a), len(b))


def bev_polygons(boxes3d: np.ndarray) -> np.ndarray:
    """Bird's-eye-view rectangles (N, 4, 2) in the camera x-z plane, counter-clockwise, from (N, 7) boxes
    ``x, y, z, h, w, l, ry`` (corners from :func:`pipeline.kitti.geometry.box_corners`)."""
    b = _check_boxes(boxes3d, 7, "3D boxes")
    corners = box_corners(b[:, 3:6], b[:, 0:3], b[:, 6])[:, :4][:, :, [0, 2]]
    return _ccw(corners)


def _signed_area(poly: np.ndarray) -> np.ndarray:
    x, y = poly[..., 0], poly[..., 1]
    return 0.5 * np.sum(x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y, axis=-1)


def _ccw(poly: np.ndarray) -> np.ndarray:
    flip = _signed_area(poly) < 0
    out = poly.copy()
    out[flip] = out[flip][:, ::-1]
    return out


def convex_intersection_area(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Exact area of the intersection of paired convex quadrilaterals (P, 4, 2) and (P, 4, 2).

    Sutherland-Hodgman clipping of ``a`` by the four edges of ``b``, vectorised over the pairs; any vertex
    order (both orientations are normalised to counter-clockwise). Returns (P,) areas >= 0.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.ndim != 3 or a.shape[1:] != (4, 2) or a.shape != b.shape:
        raise ValueError(f"paired quadrilaterals must both be (P, 4, 2), got {a.shape} and {b.shape}")
    p = a.shape[0]
    if p == 0:
        return np.zeros(0)
    origin = a.mean(axis=1, keepdims=True)  # work near the origin for precision
    a = _ccw(a - origin)
    b = _ccw(b - origin)
    m = 8  # a convex quadrilateral clipped by 4 half-planes has at most 8 vertices
    poly = np.zeros((p, m, 2))
    poly[:, :4] = a
    n = np.full(p, 4)
    k = np.arange(m)
    rows = np.arange(p)[:, None]
    for e in range(4):
        b0 = b[:, e][:, None, :]
        edge = (b[:, (e + 1) % 4] - b[:, e])[:, None, :]
        rel = poly - b0
        d = edge[..., 0] * rel[..., 1] - edge[..., 1] * rel[..., 0]  # > 0: left of the edge (inside)
        slot = k[None, :] < n[:, None]
        nxt = np.where(k[None, :] + 1 < n[:, None], k[None, :] + 1, 0)
        d_n = np.take_along_axis(d, nxt, axis=1)
        p_n = poly[rows, nxt]
        inside, inside_n = d >= 0, d_n >= 0
        keep = slot & inside
        cross = slot & (inside != inside_n)
        t = d / np.where(cross, d - d_n, 1.0)
        x_pt = poly + t[..., None] * (p_n - poly)
        cand = np.stack([poly, x_pt], axis=2).reshape(p, 2 * m, 2)
        mask = np.stack([keep, cross], axis=2).reshape(p, 2 * m)
        pos = np.cumsum(mask, axis=1) - 1
        mask &= pos < m  # only reachable through rounding on degenerate input
        r, c = np.nonzero(mask)
        new = np.zeros_like(poly)
        new[r, pos[r, c]] = cand[r, c]
        poly, n = new, mask.sum(axis=1)
    nxt = np.where(k[None, :] + 1 < n[:, None], k[None, :] + 1, 0)
    p_n = poly[rows, nxt]
    cr = poly[..., 0] * p_n[..., 1] - poly[..., 1] * p_n[..., 0]
    area = 0.5 * np.sum(np.where(k[None, :] < n[:, None], cr, 0.0), axis=1)
    return np.maximum(area, 0.0)


def _bev_3d_pairs(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """BEV IoU and 3D IoU of paired (P, 7) boxes; pairs whose circumscribed circles do not meet skip clipping."""
    p = a.shape[0]
    inter = np.zeros(p)
    r_a = 0.5 * np.hypot(a[:, 4], a[:, 5])
    r_b = 0.5 * np.hypot(b[:, 4], b[:, 5])
    near = np.hypot(a[:, 0] - b[:, 0], a[:, 2] - b[:, 2]) < r_a + r_b
    idx = np.nonzero(near)[0]
    for s in range(0, idx.size, _CHUNK):
        sel = idx[s:s + _CHUNK]
        inter[sel] = convex_intersection_area(bev_polygons(a[sel]), bev_polygons(b[sel]))
    area_a = a[:, 4] * a[:, 5]
    area_b = b[:, 4] * b[:, 5]
    hit = inter > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        iou_bev = np.where(hit, inter / np.where(hit, area_a + area_b - inter, 1.0), 0.0)
        ih = np.minimum(a[:, 1], b[:, 1]) - np.maximum(a[:, 1] - a[:, 3], b[:, 1] - b[:, 3])
        inter_v = inter * np.maximum(ih, 0.0)
        hit3 = inter_v > 0
        vol = area_a * a[:, 3] + area_b * b[:, 3] - inter_v
        iou_3d = np.where(hit3, inter_v / np.where(hit3, vol, 1.0), 0.0)
    return iou_bev, iou_3d


def iou_bev_pairs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotated BEV IoU of paired 3D boxes (P, 7) and (P, 7) (``x, y, z, h, w, l, ry``); returns (P,)."""
    a, b = _check_pair7(a, b)
    return _bev_3d_pairs(a, b)[0]


def iou_3d_pairs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3D IoU of paired 3D boxes (P, 7) and (P, 7) (``x, y, z, h, w, l, ry``); returns (P,)."""
    a, b = _check_pair7(a, b)
    return _bev_3d_pairs(a, b)[1]


def _check_pair7(a, b):
    a = _check_boxes(a, 7, "3D boxes a")
    b = _check_boxes(b, 7, "3D boxes b")
    if a.shape != b.shape:
        raise ValueError(f"paired boxes must have the same shape, got {a.shape} and {b.shape}")
    return a, b


def _all_pairs(n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    ia, ib = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    return ia.ravel(), ib.ravel()


def iou_bev(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotated BEV IoU of every box in ``a`` (N, 7) with every box in ``b`` (M, 7); returns (N, M)."""
    a = _check_boxes(a, 7, "3D boxes a")
    b = _check_boxes(b, 7, "3D boxes b")
    ia, ib = _all_pairs(len(a), len(b))
    return _bev_3d_pairs(a[ia], b[ib])[0].reshape(len(a), len(b))


def iou_3d(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3D IoU of every box in ``a`` (N, 7) with every box in ``b`` (M, 7); returns (N, M)."""
    a = _check_boxes(a, 7, "3D boxes a")
    b = _check_boxes(b, 7, "3D boxes b")
    ia, ib = _all_pairs(len(a), len(b))
    return _bev_3d_pairs(a[ia], b[ib])[1].reshape(len(a), len(b))


def labels_to_boxes3d(labels: Labels) -> np.ndarray:
    """(N, 7) ``x, y, z, h, w, l, ry`` boxes of a :class:`~pipeline.kitti.files.Labels`."""
    return np.concatenate([labels.location, labels.dimensions, labels.rotation_y[:, None]], axis=1)


# ----------------------------------------------------------------------------------------- result
@dataclass(frozen=True)
class DetectionResult:
    """KITTI AP of one evaluation.

    Attributes:
        classes: evaluated classes.
        min_overlap: class -> metric -> IoU threshold used.
        ap_r40, ap_r11: class -> metric ("2d", "bev", "3d", "aos") -> (3,) AP [%] for easy, moderate, hard;
            "aos" is None when some detection carries the devkit's "no orientation" alpha of -10.
        precision: class -> metric -> (3, 41) interpolated precision (or orientation similarity for "aos").
        num_gt: class -> (3,) number of valid ground-truth boxes per difficulty.
        frames: number of frames.
    """

    classes: tuple
    min_overlap: dict
    ap_r40: dict
    ap_r11: dict
    precision: dict
    num_gt: dict
    frames: int

    def ap(self, recall_points: int = 40) -> dict:
        """AP tables for 40 (R40) or 11 (R11) recall points."""
        if recall_points == 40:
            return self.ap_r40
        if recall_points == 11:
            return self.ap_r11
        raise ValueError(f"recall_points must be 40 or 11, got {recall_points}")

    def as_report(self, recall_points: int = 40) -> dict:
        """JSON layout of ``pipeline eval detection``: AP in percent per class and metric, [easy, mod, hard]."""
        out: dict = {"recall_points": recall_points}
        for c, table in self.ap(recall_points).items():
            out[c] = {k: (None if v is None else [float(x) for x in v]) for k, v in table.items()}
        return out


def format_table(result: DetectionResult, recall_points: int = 40) -> str:
    """A devkit-like text table (OpenPCDet's layout)."""
    lines = []
    names = {"2d": "bbox", "bev": "bev ", "3d": "3d  ", "aos": "aos "}
    for c in result.classes:
        ov = result.min_overlap[c]
        lines.append(f"{c} AP_R{recall_points}@{ov['2d']:.2f}, {ov['bev']:.2f}, {ov['3d']:.2f}:"
                     f"  (valid GT easy/moderate/hard: {', '.join(str(int(n)) for n in result.num_gt[c])})")
        for k in ("2d", "bev", "3d", "aos"):
            v = result.ap(recall_points)[c][k]
            txt = "n/a (no orientations)" if v is None else ", ".join(f"{x:.4f}" for x in v)
            lines.append(f"{names[k]} AP:{txt}")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------- evaluation
@dataclass(frozen=True)
class _Flat:
    frame: np.ndarray
    type: np.ndarray  # lower-case names
    bbox: np.ndarray
    box3d: np.ndarray
    alpha: np.ndarray
    truncated: np.ndarray
    occluded: np.ndarray
    score: np.ndarray


def _flatten(frames: Sequence[Labels], with_score: bool, what: str) -> _Flat:
    counts = np.array([len(f) for f in frames], dtype=np.int64)
    if counts.sum() == 0:
        z = np.zeros(0)
        return _Flat(np.zeros(0, np.int64), np.zeros(0, "<U16"), np.zeros((0, 4)), np.zeros((0, 7)), z, z,
                     np.zeros(0, np.int64), z)
    live = [f for f in frames if len(f)]
    if with_score and any(f.score is None for f in live):
        raise DataError(f"{what}: every detection needs a score (16th column)")
    cat = np.concatenate
    return _Flat(
        frame=np.repeat(np.arange(len(frames)), counts),
        type=np.char.lower(cat([f.type.astype("<U16") for f in live])),
        bbox=cat([f.bbox for f in live]).astype(np.float64),
        box3d=cat([labels_to_boxes3d(f) for f in live]).astype(np.float64),
        alpha=cat([f.alpha for f in live]).astype(np.float64),
        truncated=cat([f.truncated for f in live]).astype(np.float64),
        occluded=cat([f.occluded for f in live]).astype(np.int64),
        score=cat([f.score for f in live]).astype(np.float64) if with_score else np.zeros(int(counts.sum())),
    )


def _frame_pairs(frame_a: np.ndarray, idx_a: np.ndarray, frame_b: np.ndarray, idx_b: np.ndarray,
                 n_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """All (a, b) index pairs within the same frame; ``idx_a`` / ``idx_b`` sorted by frame. Ordered by (a, b)."""
    cnt_b = np.bincount(frame_b[idx_b], minlength=n_frames)
    start_b = np.cumsum(cnt_b) - cnt_b
    fa = frame_a[idx_a]
    nb = cnt_b[fa]
    total = int(nb.sum())
    pa = np.repeat(idx_a, nb)
    offs = np.arange(total) - np.repeat(np.cumsum(nb) - nb, nb)
    pb = idx_b[np.repeat(start_b[fa], nb) + offs]
    return pa, pb


def _recall_steps() -> np.ndarray:
    """The devkit's 41 recall targets 0, 1/40, .., 1, accumulated by repeated addition as its loop does."""
    out = np.zeros(N_SAMPLE_PTS)
    cur = 0.0
    for k in range(N_SAMPLE_PTS):
        out[k] = cur
        cur += 1.0 / (N_SAMPLE_PTS - 1.0)
    return out


_RECALL_STEPS = _recall_steps()


def _recall_positions(n_tp: np.ndarray, n_gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The devkit's score thresholds as positions in the descending true-positive scores, vectorised.

    The devkit walks the ``n_tp`` true-positive scores from the highest (recall ``(i + 1) / n_gt`` at the i-th)
    and keeps score i for the current recall target ``c`` unless ``(i + 2) / n_gt - c < c - (i + 1) / n_gt``
    (and i is not the last); then moves to the next target. That test is monotone in i, so the first i that
    passes for target k is found once per target (in a window around ``c n_gt - 1.5``, with the devkit's
    floating-point arithmetic) and the walk becomes ``j_k = max(j_{k-1} + 1, a_k)``, stopped at the last score.

    Args:
        n_tp: (...) number of true positives (<= ``n_gt``).
        n_gt: (...) number of valid ground truths.

    Returns:
        (..., 41) positions (0 where no threshold) and (..., 41) bool: the threshold exists (a prefix).
    """
    n = np.asarray(n_tp, np.int64)[..., None]
    n_gt, inv = np.unique(np.maximum(np.asarray(n_gt, np.int64), 1), return_inverse=True)  # few distinct
    n_gt = n_gt[:, None, None]
    c = _RECALL_STEPS[:, None]
    i0 = np.maximum(np.ceil(_RECALL_STEPS * n_gt[:, 0] - 1.5).astype(np.int64) - 2, 0)
    i = i0[..., None] + np.arange(5)
    keep = ((i + 2) / n_gt - c) >= (c - (i + 1) / n_gt)
    first = (i0 + np.argmax(keep, axis=-1))[inv.reshape(n.shape[:-1])]
    k = np.arange(N_SAMPLE_PTS)
    j = np.maximum.accumulate(first - k, axis=-1) + k
    live = np.ones(j.shape, bool)
    live[..., 1:] = j[..., :-1] < n - 1
    live &= n >= 1
    return np.where(live, np.minimum(j, n - 1), 0), live


@dataclass
class _Candidates:
    """Candidate (ground truth, detection) pairs of all problems, grouped by ground truth and ordered for the
    greedy matching: pairs of the r-th matchable ground truth of every (problem, frame) are contiguous."""

    prob: np.ndarray
    det: np.ndarray
    cdet: np.ndarray  # compact (problem, detection) id: the matching state
    ov: np.ndarray
    igd: np.ndarray
    score: np.ndarray
    group: np.ndarray  # ground-truth group of each pair
    rank_bounds: np.ndarray  # pair slice of each rank
    rank_starts: list  # per rank: local group start offsets
    rank_groups: list  # per rank: global group ids
    rank_glocal: list  # per rank: local group index of each pair
    group_prob: np.ndarray
    group_gt: np.ndarray
    group_igg: np.ndarray
    n_cdet: int
    cdet_prob: np.ndarray
    cdet_det: np.ndarray
    cdet_igd: np.ndarray


def _build_candidates(prob, gt, det, ov, igd, igg, score, gt_frame, n_frames, n_det) -> _Candidates:
    # pairs arrive sorted by (problem, gt, det); gt indices are in frame order
    gkey = prob * (gt.max() + 1 if gt.size else 1) + gt
    new_group = np.ones(gkey.size, bool)
    new_group[1:] = gkey[1:] != gkey[:-1]
    group = np.cumsum(new_group) - 1
    gstart = np.nonzero(new_group)[0]
    group_prob, group_gt, group_igg = prob[gstart], gt[gstart], igg[gstart]
    unit = group_prob * n_frames + gt_frame[group_gt]
    new_unit = np.ones(unit.size, bool)
    new_unit[1:] = unit[1:] != unit[:-1]
    unit_first = np.maximum.accumulate(np.where(new_unit, np.arange(unit.size), 0))
    rank = np.arange(unit.size) - unit_first
    order = np.argsort(rank[group], kind="stable")
    prob, det, ov, igd, score, group = (x[order] for x in (prob, det, ov, igd, score, group))
    prank = rank[group]
    n_ranks = int(rank.max()) + 1 if rank.size else 0
    rank_bounds = np.searchsorted(prank, np.arange(n_ranks + 1))
    starts, groups, glocal = [], [], []
    for r in range(n_ranks):
        a, b = rank_bounds[r], rank_bounds[r + 1]
        g = group[a:b]
        first = np.ones(b - a, bool)
        first[1:] = g[1:] != g[:-1]
        starts.append(np.nonzero(first)[0])
        groups.append(g[first])
        glocal.append(np.cumsum(first) - 1)
    ckey = prob * n_det + det
    uniq, first_idx, cdet = np.unique(ckey, return_index=True, return_inverse=True)
    return _Candidates(prob, det, cdet.reshape(-1), ov, igd, score, group, rank_bounds, starts, groups, glocal,
                       group_prob, group_gt, group_igg, int(uniq.size), prob[first_idx], det[first_idx],
                       igd[first_idx])


def _greedy(c: _Candidates, score_ok: Optional[np.ndarray]) -> np.ndarray:
    """Run the devkit's per-frame greedy assignment for every problem and threshold column at once.

    ``score_ok`` None: threshold-finding pass (one column; each ground truth takes its free candidate of
    highest score, first on ties). Otherwise (pairs, T) bool of "detection score >= threshold": each ground
    truth takes the free scored candidate of largest overlap (first on ties), else the first free ignored one.
    Returns (groups, T) index of the matched pair, -1 where none.
    """
    t_cols = 1 if score_ok is None else score_ok.shape[1]
    n_groups = c.group_prob.size
    match = np.full((n_groups, t_cols), -1, np.int64)
    assigned = np.zeros((c.n_cdet, t_cols), bool)
    for r in range(len(c.rank_starts)):
        a, b = int(c.rank_bounds[r]), int(c.rank_bounds[r + 1])
        n = b - a
        cd = c.cdet[a:b]
        starts, glocal = c.rank_starts[r], c.rank_glocal[r]
        elig = ~assigned[cd]
        if score_ok is None:
            key = np.where(elig, c.score[a:b, None], -np.inf)
            gmax = np.maximum.reduceat(key, starts, axis=0)
            best = (key == gmax[glocal]) & elig
        else:
            elig &= score_ok[a:b]
            igd = c.igd[a:b, None]
            scored = elig & (igd == 0)
            key = np.where(scored, c.ov[a:b, None], -np.inf)
            gmax = np.maximum.reduceat(key, starts, axis=0)
            best_scored = (key == gmax[glocal]) & scored
            has_scored = gmax > -np.inf
            best = np.where(has_scored[glocal], best_scored, elig & (igd == 1))
        pos = np.where(best, np.arange(n)[:, None], n)
        first = np.minimum.reduceat(pos, starts, axis=0)
        ok = first < n
        match[c.rank_groups[r]] = np.where(ok, first + a, -1)
        rr, tt = np.nonzero(ok)
        assigned[cd[first[rr, tt]], tt] = True
    return match


def _count(prob: np.ndarray, weights: np.ndarray, n_prob: int) -> np.ndarray:
    """Sum (rows, T) ``weights`` per problem id of each row -> (n_prob, T); ``prob`` is sorted (non-decreasing)."""
    out = np.zeros((n_prob, weights.shape[1]))
    if prob.size == 0:
        return out
    bounds = np.searchsorted(prob, np.arange(n_prob + 1))
    has = bounds[1:] > bounds[:-1]
    out[has] = np.add.reduceat(weights, bounds[:-1][has], axis=0, dtype=np.float64)
    return out


@dataclass(frozen=True)
class _Setup:
    """What both matching passes need, for problems p = (metric * n_classes + class) * 3 + difficulty."""

    classes: tuple
    metrics: tuple
    ov_table: dict
    n_frames: int
    G: _Flat
    D: _Flat
    ig_g: np.ndarray  # (classes, 3, gt): -1 takes no part, 0 valid, 1 ignored (may absorb a match)
    ig_d: np.ndarray  # (classes, 3, det): -1 takes no part, 0 scored, 1 ignored
    n_valid: np.ndarray  # (classes, 3) valid ground truths
    cand: Optional[_Candidates]  # None when no pair of any problem overlaps enough
    cdet_dc: np.ndarray  # per compact detection: its problem is 2D and it covers a DontCare region
    ent_prob: np.ndarray  # (problem, scored detection) entries, sorted by problem then detection
    ent_det: np.ndarray
    ent_dc: np.ndarray  # the entry's problem is 2D and the detection covers a DontCare region

    @property
    def n_prob(self) -> int:
        return len(self.metrics) * len(self.classes) * len(DIFFICULTIES)


def _setup(gt_frames: Sequence[Labels], det_frames: Sequence[Labels], classes: Sequence[str], loose: bool,
           metrics: Sequence[str]) -> _Setup:
    """Check the input, flag ignored boxes and collect the candidate pairs of every problem."""
    if len(gt_frames) != len(det_frames):
        raise ValueError(f"{len(gt_frames)} ground-truth frames but {len(det_frames)} detection frames")
    classes = tuple(classes)
    for c in classes:
        if c not in CLASSES:
            raise ValueError(f"unknown class {c!r}; known: {', '.join(CLASSES)}")
    metrics = tuple(metrics)
    n_frames = len(gt_frames)
    G = _flatten(gt_frames, False, "ground truth")
    D = _flatten(det_frames, True, "detections")
    ov_table = MIN_OVERLAP_LOOSE if loose else MIN_OVERLAP
    n_c, n_l = len(classes), len(DIFFICULTIES)

    # ignore flags per (class, difficulty)
    gt_h = G.bbox[:, 3] - G.bbox[:, 1]
    det_h = np.abs(D.bbox[:, 3] - D.bbox[:, 1])
    ig_g = np.empty((n_c, n_l, G.frame.size), np.int8)
    ig_d = np.empty((n_c, n_l, D.frame.size), np.int8)
    n_valid = np.zeros((n_c, n_l), np.int64)
    for ci, cname in enumerate(classes):
        cl = cname.lower()
        is_cls = G.type == cl
        is_nb = G.type == NEIGHBOUR_CLASS.get(cl, "\0")
        det_cls = D.type == cl
        for li in range(n_l):
            hard = (G.occluded > MAX_OCCLUSION[li]) | (G.truncated > MAX_TRUNCATION[li]) | (gt_h <= MIN_HEIGHT_PX[li])
            ig_g[ci, li] = np.where(is_cls & ~hard, 0, np.where(is_nb | (is_cls & hard), 1, -1))
            n_valid[ci, li] = int((ig_g[ci, li] == 0).sum())
            ig_d[ci, li] = np.where(det_h < MIN_HEIGHT_PX[li], 1, np.where(det_cls, 0, -1))

    # overlaps of every (ground truth, detection) pair of a frame that some problem can use
    g_rel = np.nonzero((ig_g >= 0).any(axis=(0, 1)))[0]
    d_rel = np.nonzero((ig_d >= 0).any(axis=(0, 1)))[0]
    pg, pd = _frame_pairs(G.frame, g_rel, D.frame, d_rel, n_frames)
    ov = {}
    if "2d" in metrics:
        ov["2d"] = overlap_2d_pairs(G.bbox[pg], D.bbox[pd])
    if "bev" in metrics or "3d" in metrics:
        ov["bev"], ov["3d"] = _bev_3d_pairs(G.box3d[pg], D.box3d[pd])

    # DontCare: largest (intersection / detection area) of each detection with a DontCare region of its frame
    dc_max = np.zeros(D.frame.size)
    dc_idx = np.nonzero(G.type == "dontcare")[0]
    d_cls = np.nonzero(np.isin(D.type, [c.lower() for c in classes]))[0]
    if "2d" in metrics and dc_idx.size and d_cls.size:
        qd, qg = _frame_pairs(D.frame, d_cls, G.frame, dc_idx, n_frames)
        np.maximum.at(dc_max, qd, overlap_2d_pairs(D.bbox[qd], G.bbox[qg], criterion="a"))
    on_dc = np.stack([dc_max > ov_table[c]["2d"] for c in classes]) if n_c else np.zeros((0, D.frame.size), bool)

    # candidate pairs and scored detections of all problems (metric, class, difficulty)
    parts = {k: [] for k in ("prob", "gt", "det", "ov", "igd", "igg")}
    ent = {k: [] for k in ("prob", "det", "dc")}
    for mi, m in enumerate(metrics):
        for ci, cname in enumerate(classes):
            thr = ov_table[cname][m]
            for li in range(n_l):
                p = (mi * n_c + ci) * n_l + li
                igg_p, igd_p = ig_g[ci, li][pg], ig_d[ci, li][pd]
                sel = np.nonzero((igg_p >= 0) & (igd_p >= 0) & (ov[m] > thr))[0]
                parts["prob"].append(np.full(sel.size, p, np.int64))
                parts["gt"].append(pg[sel])
                parts["det"].append(pd[sel])
                parts["ov"].append(ov[m][sel])
                parts["igd"].append(igd_p[sel])
                parts["igg"].append(igg_p[sel])
                scored = np.nonzero(ig_d[ci, li] == 0)[0]
                ent["prob"].append(np.full(scored.size, p, np.int64))
                ent["det"].append(scored)
                ent["dc"].append(on_dc[ci, scored] & (m == "2d"))
    cat = {k: np.concatenate(v) if v else np.zeros(0, np.int64) for k, v in parts.items()}
    ent = {k: np.concatenate(v) if v else np.zeros(0, np.int64) for k, v in ent.items()}
    cand, cdet_dc = None, np.zeros(0, bool)
    if cat["prob"].size:
        cand = _build_candidates(cat["prob"], cat["gt"], cat["det"], cat["ov"], cat["igd"], cat["igg"],
                                 D.score[cat["det"]], G.frame, n_frames, D.frame.size)
        cd_ci = (cand.cdet_prob // n_l) % n_c
        cd_2d = np.asarray(metrics)[cand.cdet_prob // (n_l * n_c)] == "2d"
        cdet_dc = on_dc[cd_ci, cand.cdet_det] & cd_2d
    return _Setup(classes, metrics, ov_table, n_frames, G, D, ig_g, ig_d, n_valid, cand, cdet_dc,
                  ent["prob"], ent["det"], ent["dc"].astype(bool))


def _pass1(s: _Setup) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Problem, frame and score of each true positive of the threshold-finding matching (each ground truth
    takes its free candidate of highest score)."""
    c = s.cand
    if c is None:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    m1 = _greedy(c, None)[:, 0]
    ok = m1 >= 0
    tp = ok & (c.group_igg == 0) & (c.igd[np.where(ok, m1, 0)] == 0)
    return c.group_prob[tp], s.G.frame[c.group_gt[tp]], c.score[m1[tp]]


def _thresholds(s: _Setup) -> tuple[np.ndarray, np.ndarray]:
    """(problems, 41) score thresholds of the whole evaluation (inf where none) and (problems, 41) "exists"."""
    tp_prob, _, tp_score = _pass1(s)
    n_tp = np.bincount(tp_prob, minlength=s.n_prob)
    pos, live = _recall_positions(n_tp, np.tile(s.n_valid.ravel(), len(s.metrics)))
    desc = np.append(tp_score[np.lexsort((-tp_score, tp_prob))], np.inf)
    start = np.cumsum(n_tp) - n_tp
    return np.where(live, desc[start[:, None] + pos], np.inf), live


_PASS2_CELLS = 1 << 23  # (pairs + entries) x threshold columns per pass-2 batch (bounds memory)


def _pass2(s: _Setup, thr: np.ndarray, per_frame: bool, with_sim: bool = False
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """True positives, false positives and summed orientation similarity of the final matching at thresholds.

    ``thr`` is (problems, T) score thresholds, or with ``per_frame`` (problems, frames, T) thresholds of each
    frame (the counts are then per frame). A detection takes part at a threshold when its score is >= it; at
    each threshold each ground truth takes the free scored candidate of largest overlap, else the first free
    ignored one. False positives: scored detections taking part, less those matched, and in the 2D metric less
    the unmatched ones covering a DontCare region. Returns three arrays of the shape of ``thr``.
    """
    n_keys = s.n_prob * s.n_frames if per_frame else s.n_prob
    t_cols = thr.shape[-1]
    thr = thr.reshape(n_keys, t_cols)
    c = s.cand
    ent_key = s.ent_prob * s.n_frames + s.D.frame[s.ent_det] if per_frame else s.ent_prob
    ent_score = s.D.score[s.ent_det]
    tp, fp, sim = (np.zeros((n_keys, t_cols)) for _ in range(3))
    if c is not None:
        pair_key = c.prob * s.n_frames + s.D.frame[c.det] if per_frame else c.prob
        group_key = c.group_prob * s.n_frames + s.G.frame[c.group_gt] if per_frame else c.group_prob
        cdet_key = c.cdet_prob * s.n_frames + s.D.frame[c.cdet_det] if per_frame else c.cdet_prob
    n_rows = ent_key.size + (c.prob.size if c is not None else 0)
    step = max(1, _PASS2_CELLS // max(n_rows, 1))
    for a in range(0, t_cols, step):
        cols = slice(a, min(a + step, t_cols))
        hit = ent_score[:, None] >= thr[ent_key, cols]
        above = _count(ent_key, hit, n_keys) - _count(ent_key[s.ent_dc], hit[s.ent_dc], n_keys)
        if c is None:
            fp[:, cols] = above
            continue
        m2 = _greedy(c, c.score[:, None] >= thr[pair_key, cols])
        ok = m2 >= 0
        safe = np.where(ok, m2, 0)
        is_tp = ok & (c.group_igg == 0)[:, None] & (c.igd[safe] == 0)
        tp[:, cols] = _count(group_key, is_tp, n_keys)
        if with_sim:
            delta = s.G.alpha[c.group_gt][:, None] - s.D.alpha[c.det[safe]]
            sim[:, cols] = _count(group_key, np.where(is_tp, (1.0 + np.cos(delta)) / 2.0, 0.0), n_keys)
        # the final assignment state per compact detection, from the matches
        assigned = np.zeros((c.n_cdet, m2.shape[1]), bool)
        gg, tt = np.nonzero(ok)
        assigned[c.cdet[m2[gg, tt]], tt] = True
        w0 = assigned & (c.cdet_igd == 0)[:, None]
        matched = _count(cdet_key, w0, n_keys) - _count(cdet_key[s.cdet_dc], w0[s.cdet_dc], n_keys)
        fp[:, cols] = above - matched
    shape = (s.n_prob, s.n_frames, t_cols) if per_frame else (s.n_prob, t_cols)
    return tp.reshape(shape), fp.reshape(shape), sim.reshape(shape)


def _interpolated(num: np.ndarray, denom: np.ndarray, live: np.ndarray) -> np.ndarray:
    """(..., 41) ``num / denom`` where the threshold exists and ``denom > 0`` (else 0), then the maximum over
    later thresholds (the devkit's interpolation)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(live & (denom > 0), num / np.where(denom > 0, denom, 1), 0.0)
    return np.maximum.accumulate(r[..., ::-1], axis=-1)[..., ::-1]


def _ap_r40(curve: np.ndarray) -> np.ndarray:
    """AP R40 [%] of (..., 41) interpolated curves: the mean of entries 1..40."""
    return curve[..., 1:].sum(axis=-1) / 40.0 * 100.0


def _ap_r11(curve: np.ndarray) -> np.ndarray:
    """AP R11 [%] of (..., 41) interpolated curves: the mean of entries 0, 4, .., 40."""
    return curve[..., ::4].sum(axis=-1) / 11.0 * 100.0


def evaluate_detection(gt_frames: Sequence[Labels], det_frames: Sequence[Labels],
                       classes: Sequence[str] = CLASSES, loose: bool = False) -> DetectionResult:
    """KITTI AP (2D, BEV, 3D, AOS; R40 and R11) of detections against ground truth, frame by frame.

    Args:
        gt_frames: per frame, the ground-truth :class:`~pipeline.kitti.files.Labels` (label_2).
        det_frames: per frame, the detections (with scores); same length as ``gt_frames``.
        classes: classes to evaluate, among ``CLASSES``.
        loose: use the devkit's second set of overlap thresholds.
    """
    s = _setup(gt_frames, det_frames, classes, loose, METRICS)
    classes = s.classes
    n_c, n_l, n_m = len(classes), len(DIFFICULTIES), len(METRICS)
    compute_aos = not bool(np.any(s.D.alpha == -10))

    # pass 1: score thresholds from the true positives of the highest-score matching
    thr, live = _thresholds(s)
    # pass 2: TP / FP (and orientation similarity) at every threshold
    tp, fp, sim = _pass2(s, thr, per_frame=False, with_sim=compute_aos)
    prec = _interpolated(tp, tp + fp, live)
    aos = _interpolated(sim, tp + fp, live)

    shape = (n_m, n_c, n_l)
    r40, r11, aos40, aos11 = (x.reshape(shape) for x in (_ap_r40(prec), _ap_r11(prec), _ap_r40(aos), _ap_r11(aos)))
    prec_c = prec.reshape(n_m, n_c, n_l, N_SAMPLE_PTS)
    aos_c = aos.reshape(n_m, n_c, n_l, N_SAMPLE_PTS)
    ap40, ap11, curves, ngt, ovs = {}, {}, {}, {}, {}
    for ci, cname in enumerate(classes):
        ap40[cname] = {m: r40[mi, ci].copy() for mi, m in enumerate(METRICS)}
        ap11[cname] = {m: r11[mi, ci].copy() for mi, m in enumerate(METRICS)}
        ap40[cname]["aos"] = aos40[0, ci].copy() if compute_aos else None
        ap11[cname]["aos"] = aos11[0, ci].copy() if compute_aos else None
        curves[cname] = {m: prec_c[mi, ci].copy() for mi, m in enumerate(METRICS)}
        curves[cname]["aos"] = aos_c[0, ci].copy() if compute_aos else None
        ngt[cname] = s.n_valid[ci].copy()
        ovs[cname] = dict(s.ov_table[cname])
    return DetectionResult(classes, ovs, ap40, ap11, curves, ngt, s.n_frames)


# ----------------------------------------------------------------------------------------- per-frame statistics
@dataclass(frozen=True, eq=False)
class _ProblemSteps:
    """One (class, difficulty) problem as functions of the frames (all arrays read-only).

    Attributes:
        thresholds: (Q,) the distinct scores of the threshold-finding pass's true positives over all frames,
            descending; the thresholds of any multiset of the frames are among them ("columns").
        tp_frame, tp_col: (E,) frame and column of each of those true positives.
        step_frame, step_col, step_tp, step_fp: (S,) a frame's final-matching TP and FP counts at column q are
            the sums of its ``step_tp`` / ``step_fp`` at columns <= q (0 above its highest score).
    """

    thresholds: np.ndarray
    tp_frame: np.ndarray
    tp_col: np.ndarray
    step_frame: np.ndarray
    step_col: np.ndarray
    step_tp: np.ndarray
    step_fp: np.ndarray


_RESAMPLE_CELLS = 1 << 22  # resamples x (columns + events) per batch of :meth:`FrameAPStatistics.ap_many`


@dataclass(frozen=True, eq=False)
class FrameAPStatistics:
    """Per-frame statistics of one metric from which the KITTI AP R40 of any multiset of the frames follows.

    Matching is per frame, so a multiset of frames (frame f taken ``w[f]`` times, e.g. a bootstrap resample)
    has the concatenated true-positive scores of its frames as threshold candidates and, at each threshold,
    the ``w``-weighted sums of the frames' TP and FP counts; :func:`evaluate_detection` on the frame list with
    frame f repeated ``w[f]`` times gives the same AP (to rounding).

    Attributes:
        classes: evaluated classes.
        metric: overlap metric, one of ``METRICS``.
        loose: whether the devkit's second set of overlap thresholds was used.
        n_frames: number of frames.
        frame_num_gt: (n_frames, n_classes, 3) valid ground truths of each frame (easy, moderate, hard).
        steps: per (class, difficulty), class-major, the step functions of the frames.
    """

    classes: tuple[str, ...]
    metric: str
    loose: bool
    n_frames: int
    frame_num_gt: np.ndarray
    steps: tuple[_ProblemSteps, ...]

    @property
    def num_gt(self) -> dict[str, np.ndarray]:
        """class -> (3,) valid ground truths over all frames (easy, moderate, hard)."""
        total = self.frame_num_gt.sum(axis=0)
        return {c: total[ci].copy() for ci, c in enumerate(self.classes)}

    def ap(self, weights: Optional[np.ndarray] = None) -> dict[str, np.ndarray]:
        """class -> (3,) AP R40 [%] (easy, moderate, hard) of the frames, frame f counted ``weights[f]`` times
        ((n_frames,) non-negative integers; None: every frame once)."""
        if weights is None:
            weights = np.ones(self.n_frames, np.int64)
        weights = np.asarray(weights)
        if weights.shape != (self.n_frames,):
            raise ValueError(f"weights must be ({self.n_frames},), got {weights.shape}")
        row = self.ap_many(weights[None])[0]
        return {c: row[ci].copy() for ci, c in enumerate(self.classes)}

    def ap_many(self, weights: np.ndarray) -> np.ndarray:
        """AP R40 [%] of R multisets of the frames: (R, n_frames) non-negative integer counts ->
        (R, n_classes, 3)."""
        w = _check_counts(weights, self.n_frames)
        n_res = w.shape[0]
        n_gt = w @ self.frame_num_gt.reshape(self.n_frames, len(self.steps)).astype(np.int64)
        w_f = w.astype(np.float64)
        out = np.zeros((n_res, len(self.steps)))
        for p, st in enumerate(self.steps):
            if st.thresholds.size == 0:
                continue  # no true positive in any frame: AP 0 whatever the multiset
            block = max(1, _RESAMPLE_CELLS // (st.thresholds.size + st.tp_frame.size + st.step_frame.size))
            for a in range(0, n_res, block):
                out[a:a + block, p] = _multiset_ap_r40(w_f[a:a + block], n_gt[a:a + block, p], st)
        return out.reshape(n_res, len(self.classes), len(DIFFICULTIES))


def _check_counts(weights: np.ndarray, n_frames: int) -> np.ndarray:
    w = np.asarray(weights)
    if w.ndim != 2 or w.shape[1] != n_frames:
        raise ValueError(f"weights must be (R, {n_frames}), got {w.shape}")
    if not (np.issubdtype(w.dtype, np.integer) or np.issubdtype(w.dtype, np.floating) or w.dtype == bool):
        raise ValueError(f"weights must be numbers, got dtype {w.dtype}")
    if not np.isfinite(w).all():
        raise ValueError("weights must be finite")
    wi = w.astype(np.int64)
    if np.any(wi != w) or np.any(wi < 0):
        raise ValueError("weights must be non-negative integers (how often each frame is taken)")
    return wi


def _column_sums(w: np.ndarray, frame: np.ndarray, col: np.ndarray, values: Sequence[Optional[np.ndarray]],
                 n_col: int) -> list[np.ndarray]:
    """Per value array (None: ones), the (R, n_col) cumulative sums over the columns of the values of events at
    (frame, col), each event counted ``w[r, frame]`` times (``w`` float (R, n_frames))."""
    n_res = w.shape[0]
    idx = (np.arange(n_res)[:, None] * n_col + col).ravel()
    taken = w[:, frame]
    out = []
    for v in values:
        per_col = np.bincount(idx, (taken if v is None else taken * v).ravel(), minlength=n_res * n_col)
        out.append(np.cumsum(per_col.reshape(n_res, n_col), axis=1))
    return out


def _multiset_ap_r40(w: np.ndarray, n_gt: np.ndarray, st: _ProblemSteps) -> np.ndarray:
    """(R,) AP R40 [%] of one problem for (R, n_frames) float frame counts ``w`` with (R,) valid ground truths."""
    n_res, n_col = w.shape[0], st.thresholds.size
    rows = np.arange(n_res)[:, None]
    n_above = _column_sums(w, st.tp_frame, st.tp_col, [None], n_col)[0]  # true positives scoring >= a column
    n_tp = n_above[:, -1].astype(np.int64)
    pos, live = _recall_positions(n_tp, n_gt)
    # the column of the pos-th highest true-positive score: the number of columns with n_above <= pos (per row)
    off = rows * (int(n_tp.max()) + 1)
    col = np.searchsorted((n_above + off).ravel(), (pos + off).ravel(), side="right").reshape(pos.shape)
    col = np.where(live, col - rows * n_col, 0)
    tp, fp = (np.take_along_axis(v, col, axis=1)
              for v in _column_sums(w, st.step_frame, st.step_col, [st.step_tp, st.step_fp], n_col))
    return _ap_r40(_interpolated(tp, tp + fp, live))


def _read_only(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


def frame_ap_statistics(gt_frames: Sequence[Labels], det_frames: Sequence[Labels],
                        classes: Sequence[str] = CLASSES, metric: str = "3d",
                        loose: bool = False) -> FrameAPStatistics:
    """Per-frame statistics of the KITTI AP R40 of one metric, for AP of any multiset of the frames.

    Runs the threshold-finding matching once (each frame's true-positive scores) and the final matching of
    each frame at each distinct score of its own participating detections (its TP and FP counts are step
    functions of the threshold that change only there), then maps those steps onto the true-positive scores.
    ``FrameAPStatistics.ap()`` equals ``evaluate_detection(...).ap_r40[c][metric]``.

    Args:
        gt_frames: per frame, the ground-truth :class:`~pipeline.kitti.files.Labels` (label_2).
        det_frames: per frame, the detections (with scores); same length as ``gt_frames``.
        classes: classes to evaluate, among ``CLASSES``.
        metric: "2d" (with the DontCare rule), "bev" or "3d".
        loose: use the devkit's second set of overlap thresholds.
    """
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}; known: {', '.join(METRICS)}")
    s = _setup(gt_frames, det_frames, classes, loose, (metric,))
    n_f, n_p = s.n_frames, s.n_prob
    tp_prob, tp_frame, tp_score = _pass1(s)

    # levels: the distinct scores of each (problem, frame)'s participating detections, descending
    lp, ld = np.nonzero(s.ig_d.reshape(n_p, s.D.frame.size) >= 0)
    key, score = lp * n_f + s.D.frame[ld], s.D.score[ld]
    order = np.lexsort((-score, key))
    key, score = key[order], score[order]
    new = np.ones(key.size, bool)
    new[1:] = (key[1:] != key[:-1]) | (score[1:] != score[:-1])
    key, score = key[new], score[new]
    first = np.ones(key.size, bool)
    first[1:] = key[1:] != key[:-1]
    rank = np.arange(key.size) - np.maximum.accumulate(np.where(first, np.arange(key.size), 0))
    n_lev = int(rank.max()) + 1 if rank.size else 0
    thr = np.full((n_p * n_f, n_lev), np.inf)
    thr[key, rank] = score
    tp_lev, fp_lev, _ = _pass2(s, thr.reshape(n_p, n_f, n_lev), per_frame=True)
    tp_at = tp_lev.reshape(n_p * n_f, n_lev)[key, rank]
    fp_at = fp_lev.reshape(n_p * n_f, n_lev)[key, rank]
    d_tp = (tp_at - np.where(first, 0.0, np.roll(tp_at, 1))).astype(np.int64)  # change from the level above
    d_fp = (fp_at - np.where(first, 0.0, np.roll(fp_at, 1))).astype(np.int64)
    lev_prob, lev_frame = key // n_f, key % n_f

    steps = []
    for p in range(n_p):
        sel, lsel = tp_prob == p, lev_prob == p
        u = np.unique(tp_score[sel])  # ascending; column q holds the (q + 1)-th highest
        n_col = u.size
        col = n_col - np.searchsorted(u, score[lsel], side="right")  # first column at or below the level
        keep = (col < n_col) & ((d_tp[lsel] != 0) | (d_fp[lsel] != 0))
        steps.append(_ProblemSteps(
            thresholds=_read_only(u[::-1]), tp_frame=_read_only(tp_frame[sel]),
            tp_col=_read_only(n_col - np.searchsorted(u, tp_score[sel], side="right")),
            step_frame=_read_only(lev_frame[lsel][keep]), step_col=_read_only(col[keep]),
            step_tp=_read_only(d_tp[lsel][keep]), step_fp=_read_only(d_fp[lsel][keep])))
    frame_num_gt = np.zeros((n_f, len(s.classes), len(DIFFICULTIES)), np.int64)
    for ci in range(len(s.classes)):
        for li in range(len(DIFFICULTIES)):
            frame_num_gt[:, ci, li] = np.bincount(s.G.frame[s.ig_g[ci, li] == 0], minlength=n_f)
    return FrameAPStatistics(s.classes, metric, bool(loose), n_f, _read_only(frame_num_gt), tuple(steps))


# ----------------------------------------------------------------------------------------- files
def read_detection_frames(label_dir: os.PathLike | str, result_dir: os.PathLike | str,
                          ids: Optional[Sequence[str]] = None) -> tuple[list[str], list[Labels], list[Labels]]:
    """Read KITTI label_2 ground truth and result files (16 columns) for ``ids`` (default: every label file).

    A missing result file means no detections for that frame; a missing label file is an error.
    """
    label_dir, result_dir = Path(label_dir), Path(result_dir)
    if not label_dir.is_dir():
        raise DataError("label folder not found", label_dir)
    if not result_dir.is_dir():
        raise DataError("result folder not found", result_dir)
    if ids is None:
        ids = [p.stem for p in list_files(label_dir, "*.txt")]
        if not ids:
            raise DataError("no label files (*.txt) found", label_dir)
    gts, dets = [], []
    for i in ids:
        gts.append(read_labels(label_dir / f"{i}.txt"))
        rp = result_dir / f"{i}.txt"
        if not rp.is_file():
            dets.append(Labels.empty(with_score=True))
            continue
        d = read_labels(rp)
        if len(d) and d.score is None:
            raise DataError("result lines have 15 columns, expected 16 (the 16th is the score)", rp)
        dets.append(d if len(d) else Labels.empty(with_score=True))
    return list(ids), gts, dets


def evaluate_detection_dirs(label_dir: os.PathLike | str, result_dir: os.PathLike | str,
                            ids_file: Optional[os.PathLike | str] = None, loose: bool = False,
                            classes: Sequence[str] = CLASSES) -> DetectionResult:
    """KITTI AP of the result files in ``result_dir`` against ``label_dir`` (frames from ``ids_file`` or all)."""
    ids = read_id_list(ids_file) if ids_file is not None else None
    _, gts, dets = read_detection_frames(label_dir, result_dir, ids)
    return evaluate_detection(gts, dets, classes, loose)
