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

Everything here is vectorised over boxes, frames, classes, difficulties and metrics; the only Python loops run
over the 4 clip edges of the polygon clipper, over the position of a ground truth within its frame in the
greedy matching, and over the <= 41 recall steps.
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


def _recall_thresholds(scores: np.ndarray, n_gt: int) -> np.ndarray:
    """The devkit's score thresholds: walk the true-positive scores from the highest and keep the one whose
    recall is nearest to each of the 41 recall steps 0, 1/40, .., 1 (same floating-point arithmetic)."""
    v = np.sort(scores)[::-1]
    n = v.size
    if n == 0:
        return v
    i = np.arange(n)
    l_rec = (i + 1) / n_gt
    r_rec = np.where(i < n - 1, (i + 2) / n_gt, l_rec)
    not_last = i < n - 1
    out = []
    cur = 0.0
    start = 0
    while start < n:
        ok = ~(((r_rec[start:] - cur) < (cur - l_rec[start:])) & not_last[start:])
        j = start + int(np.argmax(ok))  # ok[-1] is always True
        out.append(v[j])
        cur += 1.0 / (N_SAMPLE_PTS - 1.0)
        start = j + 1
    return np.asarray(out)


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


def _count_at_least(scores_by_prob: list, thr: np.ndarray) -> np.ndarray:
    """(P, T) number of scores >= each threshold, per problem (``scores_by_prob[p]`` sorted ascending)."""
    out = np.zeros(thr.shape)
    for p, s in enumerate(scores_by_prob):
        if s.size:
            out[p] = s.size - np.searchsorted(s, thr[p], side="left")
    return out


def evaluate_detection(gt_frames: Sequence[Labels], det_frames: Sequence[Labels],
                       classes: Sequence[str] = CLASSES, loose: bool = False) -> DetectionResult:
    """KITTI AP (2D, BEV, 3D, AOS; R40 and R11) of detections against ground truth, frame by frame.

    Args:
        gt_frames: per frame, the ground-truth :class:`~pipeline.kitti.files.Labels` (label_2).
        det_frames: per frame, the detections (with scores); same length as ``gt_frames``.
        classes: classes to evaluate, among ``CLASSES``.
        loose: use the devkit's second set of overlap thresholds.
    """
    if len(gt_frames) != len(det_frames):
        raise ValueError(f"{len(gt_frames)} ground-truth frames but {len(det_frames)} detection frames")
    classes = tuple(classes)
    for c in classes:
        if c not in CLASSES:
            raise ValueError(f"unknown class {c!r}; known: {', '.join(CLASSES)}")
    n_frames = len(gt_frames)
    G = _flatten(gt_frames, False, "ground truth")
    D = _flatten(det_frames, True, "detections")
    ov_table = MIN_OVERLAP_LOOSE if loose else MIN_OVERLAP
    n_c, n_l, n_m = len(classes), 3, 3
    n_prob = n_m * n_c * n_l
    compute_aos = not bool(np.any(D.alpha == -10))

    # ignore flags per (class, difficulty): -1 takes no part, 0 scored, 1 ignored (may absorb a match)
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
    ov = {"2d": overlap_2d_pairs(G.bbox[pg], D.bbox[pd])}
    ov["bev"], ov["3d"] = _bev_3d_pairs(G.box3d[pg], D.box3d[pd])

    # DontCare: largest (intersection / detection area) of each detection with a DontCare region of its frame
    dc_max = np.zeros(D.frame.size)
    dc_idx = np.nonzero(G.type == "dontcare")[0]
    d_cls = np.nonzero(np.isin(D.type, [c.lower() for c in classes]))[0]
    if dc_idx.size and d_cls.size:
        qd, qg = _frame_pairs(D.frame, d_cls, G.frame, dc_idx, n_frames)
        np.maximum.at(dc_max, qd, overlap_2d_pairs(D.bbox[qd], G.bbox[qg], criterion="a"))

    # candidate pairs of all problems (metric, class, difficulty)
    parts = {k: [] for k in ("prob", "gt", "det", "ov", "igd", "igg")}
    for mi, m in enumerate(METRICS):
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
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    has_cand = cat["prob"].size > 0
    if has_cand:
        cand = _build_candidates(cat["prob"], cat["gt"], cat["det"], cat["ov"], cat["igd"], cat["igg"],
                                 D.score[cat["det"]], G.frame, n_frames, D.frame.size)

    # pass 1: score thresholds from the true positives of the highest-score matching
    thresholds = [np.zeros(0)] * n_prob
    if has_cand:
        m1 = _greedy(cand, None)[:, 0]
        ok = m1 >= 0
        tp1 = ok & (cand.group_igg == 0) & (cand.igd[np.where(ok, m1, 0)] == 0)
        tp_prob, tp_score = cand.group_prob[tp1], cand.score[m1[tp1]]
        for p in range(n_prob):
            ci, li = (p // n_l) % n_c, p % n_l
            thresholds[p] = _recall_thresholds(tp_score[tp_prob == p], int(n_valid[ci, li]))
    n_thr = np.array([min(t.size, N_SAMPLE_PTS) for t in thresholds])
    thr = np.full((n_prob, N_SAMPLE_PTS), np.inf)
    for p, t in enumerate(thresholds):
        thr[p, :n_thr[p]] = t[:N_SAMPLE_PTS]

    # pass 2: TP / FP / FN (and orientation similarity) at every threshold
    tp = np.zeros((n_prob, N_SAMPLE_PTS))
    sim = np.zeros((n_prob, N_SAMPLE_PTS))
    assigned0 = np.zeros((n_prob, N_SAMPLE_PTS))
    assigned_dc = np.zeros((n_prob, N_SAMPLE_PTS))
    dcflag_by = {}
    for ci, cname in enumerate(classes):
        dcflag_by[ci] = dc_max > ov_table[cname]["2d"]
    if has_cand:
        score_ok = cand.score[:, None] >= thr[cand.prob]
        m2 = _greedy(cand, score_ok)
        ok = m2 >= 0
        safe = np.where(ok, m2, 0)
        is_tp = ok & (cand.group_igg == 0)[:, None] & (cand.igd[safe] == 0)
        tp = _count(cand.group_prob, is_tp, n_prob)
        if compute_aos:
            delta = G.alpha[cand.group_gt][:, None] - D.alpha[cand.det[safe]]
            sim = _count(cand.group_prob, np.where(is_tp, (1.0 + np.cos(delta)) / 2.0, 0.0), n_prob)
        # rebuild the final assignment state per compact detection from the matches
        assigned = np.zeros((cand.n_cdet, N_SAMPLE_PTS), bool)
        gg, tt = np.nonzero(ok)
        assigned[cand.cdet[m2[gg, tt]], tt] = True
        cd_ci = (cand.cdet_prob // n_l) % n_c
        cd_is2d = (cand.cdet_prob // (n_l * n_c)) == 0
        w0 = assigned & (cand.cdet_igd == 0)[:, None]
        assigned0 = _count(cand.cdet_prob, w0, n_prob)
        dcf = np.zeros(cand.n_cdet, bool)
        for ci in range(n_c):
            sel = cd_ci == ci
            dcf[sel] = dcflag_by[ci][cand.cdet_det[sel]]
        assigned_dc = _count(cand.cdet_prob, w0 & (dcf & cd_is2d)[:, None], n_prob)

    # scored detections above each threshold (all, and those on DontCare regions for the 2D metric)
    above, above_dc = [], []
    for p in range(n_prob):
        mi, ci, li = p // (n_l * n_c), (p // n_l) % n_c, p % n_l
        scored = ig_d[ci, li] == 0
        above.append(np.sort(D.score[scored]))
        above_dc.append(np.sort(D.score[scored & dcflag_by[ci]]) if mi == 0 else np.zeros(0))
    fp = (_count_at_least(above, thr) - assigned0) - (_count_at_least(above_dc, thr) - assigned_dc)

    live = np.arange(N_SAMPLE_PTS)[None, :] < n_thr[:, None]
    denom = tp + fp
    with np.errstate(divide="ignore", invalid="ignore"):
        prec = np.where(live & (denom > 0), tp / np.where(denom > 0, denom, 1), 0.0)
        aos = np.where(live & (denom > 0), sim / np.where(denom > 0, denom, 1), 0.0)
    prec = np.maximum.accumulate(prec[:, ::-1], axis=1)[:, ::-1]
    aos = np.maximum.accumulate(aos[:, ::-1], axis=1)[:, ::-1]
    r40 = prec[:, 1:].sum(axis=1) / 40.0 * 100.0
    r11 = prec[:, ::4].sum(axis=1) / 11.0 * 100.0
    aos40 = aos[:, 1:].sum(axis=1) / 40.0 * 100.0
    aos11 = aos[:, ::4].sum(axis=1) / 11.0 * 100.0

    shape = (n_m, n_c, n_l)
    r40, r11, aos40, aos11 = (x.reshape(shape) for x in (r40, r11, aos40, aos11))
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
        ngt[cname] = n_valid[ci].copy()
        ovs[cname] = dict(ov_table[cname])
    return DetectionResult(classes, ovs, ap40, ap11, curves, ngt, n_frames)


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
