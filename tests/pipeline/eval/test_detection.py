"""KITTI object AP: overlaps against hand-computed values, the devkit's rules on crafted scenes, and the
vectorised engine against a plain loop-by-loop reading of the devkit's logic (the oracle below)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from pipeline.errors import DataError
from pipeline.eval.detection import (
    CLASSES,
    MIN_OVERLAP,
    MIN_OVERLAP_LOOSE,
    bev_polygons,
    convex_intersection_area,
    evaluate_detection,
    format_table,
    iou_2d,
    iou_3d,
    iou_3d_pairs,
    iou_bev,
    iou_bev_pairs,
    labels_to_boxes3d,
    overlap_2d_pairs,
    read_detection_frames,
)
from pipeline.kitti.files import Labels, read_labels


# ----------------------------------------------------------------------------------------- helpers
def make_labels(rows, scores=None) -> Labels:
    """rows: (type, trunc, occ, alpha, (x1, y1, x2, y2), (h, w, l), (x, y, z), ry)."""
    if not rows:
        return Labels.empty(with_score=scores is not None)
    return Labels(
        type=np.array([r[0] for r in rows], dtype="<U16"),
        truncated=np.array([r[1] for r in rows], float),
        occluded=np.array([r[2] for r in rows], np.int64),
        alpha=np.array([r[3] for r in rows], float),
        bbox=np.array([r[4] for r in rows], float).reshape(-1, 4),
        dimensions=np.array([r[5] for r in rows], float).reshape(-1, 3),
        location=np.array([r[6] for r in rows], float).reshape(-1, 3),
        rotation_y=np.array([r[7] for r in rows], float),
        score=None if scores is None else np.asarray(scores, float),
    )


def as_detections(gt: Labels, score: float = 1.0, drop_dontcare: bool = True) -> Labels:
    lab = gt.select(gt.type != "DontCare") if drop_dontcare else gt
    return Labels(lab.type, lab.truncated, lab.occluded, lab.alpha, lab.bbox, lab.dimensions, lab.location,
                  lab.rotation_y, np.full(len(lab), score))


CAR = ("Car", 0.0, 0, 0.3, (100, 100, 200, 200), (1.5, 2.0, 4.0), (0.0, 1.5, 20.0), 0.0)


def car(bbox=(100, 100, 200, 200), x=0.0, z=20.0, ry=0.0, alpha=0.3, typ="Car", occ=0, trunc=0.0, y=1.5,
        dims=(1.5, 2.0, 4.0)):
    return (typ, trunc, occ, alpha, bbox, dims, (x, y, z), ry)


def box7(x, z, l, w, ry, y=1.5, h=1.5):
    return [x, y, z, h, w, l, ry]


# ----------------------------------------------------------------------------------------- overlaps
def test_iou_2d_hand_values():
    a = np.array([[0, 0, 10, 10]], float)
    b = np.array([[0, 0, 10, 10], [5, 0, 15, 10], [10, 0, 20, 10], [2, 2, 4, 4], [20, 20, 30, 30]], float)
    np.testing.assert_allclose(iou_2d(a, b)[0], [1.0, 50 / 150, 0.0, 4 / 100, 0.0])
    # the DontCare criterion divides by the area of the first box
    np.testing.assert_allclose(overlap_2d_pairs(b[3:4], a, "a"), [1.0])


def test_bev_iou_axis_aligned_and_rotated_hand_values():
    a = np.array([box7(0, 0, 4, 2, 0.0)])
    cases = {
        "identical": (box7(0, 0, 4, 2, 0.0), 1.0),
        "half-shift": (box7(2, 0, 4, 2, 0.0), 4 / 12),
        "touching": (box7(4, 0, 4, 2, 0.0), 0.0),
        "apart": (box7(10, 0, 4, 2, 0.0), 0.0),
        "rotated 90 deg (2x2 core)": (box7(0, 0, 4, 2, math.pi / 2), 4 / 12),
        "rotated 180 deg": (box7(0, 0, 4, 2, math.pi), 1.0),
        "nested": (box7(0.5, 0.2, 1, 0.5, 0.7), 0.5 / 8),
    }
    b = np.array([v[0] for v in cases.values()])
    got = iou_bev(a, b)[0]
    for (name, (_, want)), g in zip(cases.items(), got):
        assert g == pytest.approx(want, abs=1e-12), name


def test_bev_iou_square_and_its_45_degree_turn_is_one_over_sqrt2():
    # intersection of a square with its 45-degree rotation is a regular octagon: IoU = 1 / sqrt(2)
    sq = np.array([box7(3.0, 17.0, 2, 2, 0.4)])
    turned = np.array([box7(3.0, 17.0, 2, 2, 0.4 + math.pi / 4)])
    assert iou_bev(sq, turned)[0, 0] == pytest.approx(1 / math.sqrt(2), abs=1e-12)


def test_rotated_touching_and_nested():
    ry = 0.523
    d = np.array([math.cos(ry), -math.sin(ry)])  # box length axis in (x, z) for this ry (box_corners' convention)
    a = box7(0, 0, 4, 2, ry)
    touching = box7(*(4.0 * d), 4, 2, ry)  # shifted by one length along its own axis: shares an edge
    assert iou_bev(np.array([a]), np.array([touching]))[0, 0] == pytest.approx(0.0, abs=1e-12)
    big = box7(1, 2, 10, 8, -0.3)
    small = box7(1.5, 2.5, 2, 1, 1.1)
    assert iou_bev(np.array([big]), np.array([small]))[0, 0] == pytest.approx(2 / 80, abs=1e-12)
    assert iou_bev(np.array([small]), np.array([small]))[0, 0] == pytest.approx(1.0, abs=1e-12)


def test_iou_3d_multiplies_bev_intersection_by_height_overlap():
    a = np.array([box7(0, 0, 4, 2, 0.0, y=0.0, h=2.0)])
    b = np.array([box7(2, 0, 4, 2, 0.0, y=-1.0, h=2.0)])  # y ranges [-2, 0] and [-3, -1]: overlap 1
    inter = 4.0 * 1.0
    assert iou_3d(a, b)[0, 0] == pytest.approx(inter / (16 + 16 - inter), abs=1e-12)
    c = np.array([box7(0, 0, 4, 2, 0.0, y=-2.0, h=2.0)])  # stacked on top: touching in y
    assert iou_3d(a, c)[0, 0] == pytest.approx(0.0, abs=1e-12)
    assert iou_bev(a, c)[0, 0] == pytest.approx(1.0)


def _cross(u, v):
    return u[0] * v[1] - u[1] * v[0]


def _hull_intersection_area(p, q):
    """Independent exact area: vertices of each inside the other plus edge crossings, then a convex hull."""
    pts = []

    def inside(pt, poly):
        s = [_cross(poly[(i + 1) % 4] - poly[i], pt - poly[i]) for i in range(4)]
        return all(v >= -1e-12 for v in s) or all(v <= 1e-12 for v in s)

    pts += [v for v in p if inside(v, q)]
    pts += [v for v in q if inside(v, p)]
    for i in range(4):
        a, b = p[i], p[(i + 1) % 4]
        for j in range(4):
            c, d = q[j], q[(j + 1) % 4]
            den = _cross(b - a, d - c)
            if abs(den) < 1e-15:
                continue
            t = _cross(c - a, d - c) / den
            u = _cross(c - a, b - a) / den
            if 0 <= t <= 1 and 0 <= u <= 1:
                pts.append(a + t * (b - a))
    if len(pts) < 3:
        return 0.0
    pts = np.array(pts)
    try:
        return ConvexHull(pts).volume
    except Exception:  # degenerate (collinear) intersection
        return 0.0


def test_convex_intersection_matches_an_independent_computation(rng):
    n = 300
    a = np.column_stack([rng.uniform(-2, 2, n), np.zeros(n), rng.uniform(-2, 2, n), np.ones(n),
                         rng.uniform(0.5, 3, n), rng.uniform(0.5, 5, n), rng.uniform(-np.pi, np.pi, n)])
    b = np.column_stack([rng.uniform(-2, 2, n), np.zeros(n), rng.uniform(-2, 2, n), np.ones(n),
                         rng.uniform(0.5, 3, n), rng.uniform(0.5, 5, n), rng.uniform(-np.pi, np.pi, n)])
    pa, pb = bev_polygons(a), bev_polygons(b)
    got = convex_intersection_area(pa, pb)
    want = np.array([_hull_intersection_area(pa[i], pb[i]) for i in range(n)])
    assert (want > 0).sum() > 150  # the test exercises real overlaps
    np.testing.assert_allclose(got, want, atol=1e-9)
    # symmetric, and pairwise == all-pairs diagonal
    np.testing.assert_allclose(convex_intersection_area(pb, pa), got, atol=1e-9)
    np.testing.assert_allclose(iou_bev_pairs(a, b), np.diag(iou_bev(a, b)), atol=1e-12)
    np.testing.assert_allclose(iou_3d_pairs(a, b), np.diag(iou_3d(a, b)), atol=1e-12)


def test_overlap_shape_checks():
    # box arrays of the wrong shape are a caller's error: ValueError, not the CLI's DataError
    with pytest.raises(ValueError, match=r"\(N, 7\)"):
        iou_bev(np.zeros((2, 6)), np.zeros((1, 7)))
    with pytest.raises(ValueError, match=r"\(N, 4\)"):
        iou_2d(np.zeros((2, 3)), np.zeros((1, 4)))
    with pytest.raises(ValueError, match="same shape"):
        overlap_2d_pairs(np.zeros((2, 4)), np.zeros((3, 4)))
    with pytest.raises(ValueError, match="same shape"):
        iou_3d_pairs(np.zeros((2, 7)), np.zeros((3, 7)))
    with pytest.raises(ValueError, match=r"\(P, 4, 2\)"):
        convex_intersection_area(np.zeros((2, 4, 2)), np.zeros((2, 3, 2)))


# ----------------------------------------------------------------------------------------- AP rules
def frames_of(n, gt_rows_fn, det_rows_fn):
    gts, dets = [], []
    for i in range(n):
        g = gt_rows_fn(i)
        d = det_rows_fn(i)
        gts.append(make_labels(g))
        dets.append(make_labels([r for r, _ in d], [s for _, s in d]))
    return gts, dets


def test_gt_against_itself_gives_100_with_aos_equal_to_ap():
    gts, dets = frames_of(50, lambda i: [car(alpha=0.1 * i), car(bbox=(300, 120, 330, 200), x=-5, z=30,
                                                                   typ="Pedestrian", dims=(1.7, 0.6, 0.8))],
                          lambda i: [])
    dets = [as_detections(g) for g in gts]
    r = evaluate_detection(gts, dets)
    for m in ("2d", "bev", "3d", "aos"):
        np.testing.assert_allclose(r.ap_r40["Car"][m], 100.0)
        np.testing.assert_allclose(r.ap_r11["Car"][m], 100.0)
        np.testing.assert_allclose(r.ap_r40["Pedestrian"][m], 100.0)
    # no Cyclist ground truth: the devkit gives 0
    np.testing.assert_allclose(r.ap_r40["Cyclist"]["2d"], 0.0)
    assert list(r.num_gt["Car"]) == [50, 50, 50]


def test_orientation_similarity():
    gts, _ = frames_of(50, lambda i: [car()], lambda i: [])
    for offset, want in ((np.pi, 0.0), (np.pi / 2, 50.0), (np.pi / 3, 75.0)):
        dets = [as_detections(g) for g in gts]
        dets = [Labels(d.type, d.truncated, d.occluded, d.alpha + offset, d.bbox, d.dimensions, d.location,
                       d.rotation_y, d.score) for d in dets]
        r = evaluate_detection(gts, dets)
        np.testing.assert_allclose(r.ap_r40["Car"]["2d"], 100.0)
        np.testing.assert_allclose(r.ap_r40["Car"]["aos"], want, atol=1e-9)
    # an alpha of -10 ("no orientation") switches AOS off, as in the devkit
    dets = [as_detections(g) for g in gts]
    dets[3] = Labels(dets[3].type, dets[3].truncated, dets[3].occluded, np.array([-10.0]), dets[3].bbox,
                     dets[3].dimensions, dets[3].location, dets[3].rotation_y, dets[3].score)
    assert evaluate_detection(gts, dets).ap_r40["Car"]["aos"] is None


@pytest.mark.parametrize("dx_px, matched", [(17.6, True), (17.7, False), (16.0, True), (18.0, False)])
def test_2d_match_needs_iou_strictly_above_threshold(dx_px, matched):
    iou = (100 - dx_px) / (100 + dx_px)  # 100x100 boxes shifted by dx: 0.70068 / 0.69924 / ...
    assert (iou > 0.7) == matched
    gts, dets = frames_of(50, lambda i: [car()],
                          lambda i: [(car(bbox=(100 + dx_px, 100, 200 + dx_px, 200)), 0.8)])
    r = evaluate_detection(gts, dets)
    assert r.ap_r40["Car"]["2d"][1] == pytest.approx(100.0 if matched else 0.0)


@pytest.mark.parametrize("dx_m, matched", [(0.70, True), (0.71, False)])
def test_bev_and_3d_match_just_above_and_below(dx_m, matched):
    iou = (4 - dx_m) / (4 + dx_m)  # 4 m x 2 m boxes shifted along their length: 0.70213 / 0.69851
    assert (iou > 0.7) == matched
    gts, dets = frames_of(50, lambda i: [car()], lambda i: [(car(x=dx_m), 0.8)])
    r = evaluate_detection(gts, dets)
    for m in ("bev", "3d"):
        assert r.ap_r40["Car"][m][0] == pytest.approx(100.0 if matched else 0.0)
    # the loose set (0.5 for Car BEV / 3D) accepts both
    assert evaluate_detection(gts, dets, loose=True).ap_r40["Car"]["3d"][0] == pytest.approx(100.0)


def test_r40_versus_r11_on_a_hand_derived_curve():
    # 80 cars; 40 found (score 0.9) and 40 false positives scoring higher (0.95) elsewhere:
    # precision is 0.5 at each of the 21 thresholds (recall 0 .. 0.5 in steps of 1/40), then 0.
    def dets(i):
        out = [(car(bbox=(600, 100, 700, 200), x=15, z=40), 0.95)] if i >= 40 else []
        if i < 40:
            out.append((car(), 0.9))
        return out

    gts, dt = frames_of(80, lambda i: [car()], dets)
    r = evaluate_detection(gts, dt, classes=("Car",))
    assert r.ap_r40["Car"]["2d"][0] == pytest.approx(20 / 40 * 50.0)  # entries 1..20 of 40
    assert r.ap_r11["Car"]["2d"][0] == pytest.approx(6 / 11 * 50.0)  # entries 0, 4, .., 20
    np.testing.assert_allclose(r.precision["Car"]["2d"][0][:21], 0.5)
    np.testing.assert_allclose(r.precision["Car"]["2d"][0][21:], 0.0)


def test_few_ground_truths_follow_the_devkit_sampling():
    # with n < 41 valid boxes the devkit fills only n of the 41 precision entries
    for n in (1, 3, 10, 40, 41):
        gts, _ = frames_of(n, lambda i: [car()], lambda i: [])
        r = evaluate_detection(gts, [as_detections(g) for g in gts], classes=("Car",))
        assert r.ap_r40["Car"]["2d"][0] == pytest.approx((min(n, 41) - 1) / 40 * 100)
        assert r.ap_r11["Car"]["2d"][0] == pytest.approx(len(range(0, min(n, 41), 4)) / 11 * 100)


def test_dontcare_removes_false_positives_in_2d_only():
    dc = ("DontCare", -1, -1, -10, (500, 100, 600, 200), (-1, -1, -1), (-1000, -1000, -1000), -10)
    gts, dets = frames_of(
        50, lambda i: [car(), dc],
        lambda i: [(car(), 0.5), (car(bbox=(510, 110, 590, 190), x=20, z=50), 0.9)])
    r = evaluate_detection(gts, dets, classes=("Car",))
    assert r.ap_r40["Car"]["2d"][0] == pytest.approx(100.0)
    assert r.ap_r40["Car"]["bev"][0] == pytest.approx(50.0)
    assert r.ap_r40["Car"]["3d"][0] == pytest.approx(50.0)


def test_neighbour_classes_and_small_detections_are_not_false_positives():
    van = car(bbox=(400, 100, 500, 200), x=10, z=30, typ="Van")
    sitting = car(bbox=(800, 100, 850, 200), x=-8, z=15, typ="Person_sitting", dims=(1.2, 0.6, 0.8))
    ped = car(bbox=(300, 100, 340, 200), x=-3, z=25, typ="Pedestrian", dims=(1.7, 0.6, 0.8))
    gts, dets = frames_of(
        50, lambda i: [car(), van, sitting, ped],
        lambda i: [(car(), 0.5), (car(bbox=(400, 100, 500, 200), x=10, z=30), 0.9),  # car det on the van
                   (car(bbox=(800, 100, 850, 200), x=-8, z=15, typ="Pedestrian", dims=(1.2, 0.6, 0.8)), 0.9),
                   (car(bbox=(300, 100, 340, 200), x=-3, z=25, typ="Pedestrian", dims=(1.7, 0.6, 0.8)), 0.7),
                   (car(bbox=(900, 100, 950, 120), x=12, z=60), 0.99)])  # 20 px high: ignored
    r = evaluate_detection(gts, dets)
    for m in ("2d", "bev", "3d"):
        np.testing.assert_allclose(r.ap_r40["Car"][m], 100.0)
        np.testing.assert_allclose(r.ap_r40["Pedestrian"][m], 100.0)
    # the same car detection with no van under it is a false positive
    gts2 = [g.select(g.type != "Van") for g in gts]
    assert evaluate_detection(gts2, dets).ap_r40["Car"]["2d"][0] == pytest.approx(50.0)


def test_difficulty_filters():
    # a 30 px high car: not easy (needs > 40 px) but moderate; occlusion 2: hard only
    gts, dets = frames_of(50, lambda i: [car(bbox=(100, 100, 200, 130)), car(bbox=(300, 100, 400, 200), x=8,
                                                                           occ=2)],
                          lambda i: [])
    r = evaluate_detection(gts, [as_detections(g) for g in gts], classes=("Car",))
    assert list(r.num_gt["Car"]) == [0, 50, 100]
    np.testing.assert_allclose(r.ap_r40["Car"]["2d"], [0.0, 100.0, 100.0])


def test_input_checks():
    # argument errors of the pure evaluator (frame lists always come paired from read_detection_frames)
    with pytest.raises(ValueError, match="frames"):
        evaluate_detection([Labels.empty()], [])
    with pytest.raises(ValueError, match="unknown class"):
        evaluate_detection([], [], classes=("Truck",))
    # detections without scores are the data's fault: DataError
    with pytest.raises(DataError, match="score"):
        evaluate_detection([make_labels([car()])], [make_labels([car()])])


# ----------------------------------------------------------------------------------------- oracle
def _oracle_stats(g, d, ov, igg, igd, dc, compute_fp, thresh, min_ov, metric):
    """The devkit's compute_statistics for one frame, loop by loop."""
    nd = len(d)
    assigned = [False] * nd
    ign_thr = [compute_fp and d.score[j] < thresh for j in range(nd)]
    tp = fp = fn = 0
    tps, deltas = [], []
    for i in range(len(g)):
        if igg[i] == -1:
            continue
        det_idx, valid, max_ov, ign_det = -1, -1e7, 0.0, False
        for j in range(nd):
            if igd[j] == -1 or assigned[j] or ign_thr[j]:
                continue
            o = ov[j, i]
            if not compute_fp and o > min_ov and d.score[j] > valid:
                det_idx, valid = j, d.score[j]
            elif compute_fp and o > min_ov and (o > max_ov or ign_det) and igd[j] == 0:
                max_ov, det_idx, valid, ign_det = o, j, 1, False
            elif compute_fp and o > min_ov and valid == -1e7 and igd[j] == 1:
                det_idx, valid, ign_det = j, 1, True
        if valid == -1e7 and igg[i] == 0:
            fn += 1
        elif valid != -1e7 and (igg[i] == 1 or igd[det_idx] == 1):
            assigned[det_idx] = True
        elif valid != -1e7:
            tp += 1
            tps.append(d.score[det_idx])
            deltas.append(g.alpha[i] - d.alpha[det_idx])
            assigned[det_idx] = True
    sim = 0.0
    if compute_fp:
        for j in range(nd):
            if not (assigned[j] or igd[j] in (-1, 1) or ign_thr[j]):
                fp += 1
        nstuff = 0
        if metric == "2d":
            for k in range(len(dc)):
                for j in range(nd):
                    if assigned[j] or igd[j] in (-1, 1) or ign_thr[j]:
                        continue
                    if overlap_2d_pairs(d.bbox[j:j + 1], dc[k:k + 1], "a")[0] > min_ov:
                        assigned[j] = True
                        nstuff += 1
        fp -= nstuff
        sim = sum((1 + math.cos(x)) / 2 for x in deltas)
    return tp, fp, fn, sim, tps


def _oracle(gt_frames, det_frames, classes, ov_table):
    """Loop-by-loop reading of the devkit (clean_data, compute_statistics, get_thresholds, eval_class)."""
    MIN_H, MAX_OCC, MAX_TR = (40, 25, 25), (0, 1, 2), (0.15, 0.3, 0.5)
    compute_aos = not any(np.any(d.alpha == -10) for d in det_frames)
    overlaps = []
    for g, d in zip(gt_frames, det_frames):
        gb, db = labels_to_boxes3d(g), labels_to_boxes3d(d)
        overlaps.append({"2d": iou_2d(d.bbox, g.bbox), "bev": iou_bev(db, gb), "3d": iou_3d(db, gb)})
    out = {}
    for c in classes:
        cl = c.lower()
        for metric in ("2d", "bev", "3d"):
            min_ov = ov_table[c][metric]
            for diff in range(3):
                data = []
                n_gt = 0
                for g, d, ovs in zip(gt_frames, det_frames, overlaps):
                    igg, igd, dc = [], [], []
                    for i in range(len(g)):
                        name = g.type[i].lower()
                        h = g.bbox[i, 3] - g.bbox[i, 1]
                        vc = 1 if name == cl else (0 if (cl, name) in (("pedestrian", "person_sitting"),
                                                                        ("car", "van")) else -1)
                        ign = g.occluded[i] > MAX_OCC[diff] or g.truncated[i] > MAX_TR[diff] or h <= MIN_H[diff]
                        if vc == 1 and not ign:
                            igg.append(0)
                            n_gt += 1
                        elif vc == 0 or (ign and vc == 1):
                            igg.append(1)
                        else:
                            igg.append(-1)
                        if name == "dontcare":
                            dc.append(g.bbox[i])
                    for j in range(len(d)):
                        h = abs(d.bbox[j, 3] - d.bbox[j, 1])
                        igd.append(1 if h < MIN_H[diff] else (0 if d.type[j].lower() == cl else -1))
                    dc = np.array(dc).reshape(-1, 4)
                    data.append((g, d, ovs[metric], igg, igd, dc))

                scores = []
                for item in data:
                    scores += _oracle_stats(*item, False, 0.0, min_ov, metric)[4]
                scores = sorted(scores, reverse=True)
                thresholds, cur = [], 0.0
                for i, s in enumerate(scores):
                    lr = (i + 1) / n_gt
                    rr = (i + 2) / n_gt if i < len(scores) - 1 else lr
                    if (rr - cur) < (cur - lr) and i < len(scores) - 1:
                        continue
                    thresholds.append(s)
                    cur += 1 / 40.0
                prec, aos = np.zeros(41), np.zeros(41)
                for t, th in enumerate(thresholds):
                    tp = fp = 0
                    sim = 0.0
                    for item in data:
                        a, b, _, s, _ = _oracle_stats(*item, True, th, min_ov, metric)
                        tp, fp, sim = tp + a, fp + b, sim + s
                    prec[t] = tp / (tp + fp) if tp + fp else 0.0
                    aos[t] = sim / (tp + fp) if tp + fp else 0.0
                for t in range(41):
                    prec[t] = prec[t:].max()
                    aos[t] = aos[t:].max()
                out[(c, metric, diff)] = (prec[1:].sum() / 40 * 100, prec[::4].sum() / 11 * 100)
                if metric == "2d":
                    out[(c, "aos", diff)] = ((aos[1:].sum() / 40 * 100, aos[::4].sum() / 11 * 100)
                                             if compute_aos else None)
    return out


def random_scene(rng, n_frames):
    """Crowded little frames: clusters of boxes, duplicate detections, tied scores, heights near the cuts."""
    types = ["Car", "Car", "Car", "Van", "Pedestrian", "Pedestrian", "Person_sitting", "Cyclist", "DontCare", "Misc"]
    gts, dets = [], []
    for _ in range(n_frames):
        rows = []
        for _ in range(rng.integers(2, 9)):
            t = types[rng.integers(len(types))]
            cx, cz = rng.uniform(-3, 3), rng.uniform(10, 14)
            x1, y1 = rng.uniform(0, 60), rng.uniform(0, 40)
            h = rng.choice([24.5, 25.0, 30.0, 40.0, 41.0, 60.0])
            rows.append((t, rng.choice([0.0, 0.1, 0.2, 0.4, 0.6]), int(rng.integers(0, 4)), rng.uniform(-3, 3),
                         (x1, y1, x1 + rng.uniform(20, 60), y1 + h), (1.5, rng.uniform(1.5, 2), rng.uniform(3, 4.5)),
                         (cx, 1.5, cz), rng.uniform(-np.pi, np.pi)))
        g = make_labels(rows)
        drows, dscores = [], []
        for i in range(len(g)):
            for _ in range(rng.integers(0, 3)):  # 0..2 detections per object (duplicates)
                t = g.type[i] if rng.random() < 0.8 else str(rng.choice(["Car", "Pedestrian", "Cyclist"]))
                j = rng.normal(0, 1, 4) * rng.choice([0.0, 2.0, 6.0])
                b = g.bbox[i] + j
                drows.append((t, 0.0, 0, g.alpha[i] + rng.normal(0, 0.3), tuple(b), tuple(g.dimensions[i]),
                              tuple(g.location[i] + np.array([rng.normal(0, 0.3), 0, rng.normal(0, 0.3)])),
                              g.rotation_y[i] + rng.normal(0, 0.2)))
                dscores.append(round(rng.uniform(0, 1), 1))
        for _ in range(rng.integers(0, 3)):  # stray detections
            x1, y1 = rng.uniform(0, 60), rng.uniform(0, 40)
            drows.append((str(rng.choice(["Car", "Pedestrian", "Cyclist"])), 0.0, 0, 0.0,
                          (x1, y1, x1 + 40, y1 + rng.choice([20.0, 30.0, 45.0])), (1.5, 1.8, 4.0),
                          (rng.uniform(-3, 3), 1.5, rng.uniform(10, 14)), 0.0))
            dscores.append(round(rng.uniform(0, 1), 1))
        gts.append(g)
        dets.append(make_labels(drows, dscores))
    return gts, dets


@pytest.mark.parametrize("seed, loose", [(1, False), (2, True)])
def test_vectorised_engine_equals_the_loop_oracle(seed, loose):
    rng = np.random.default_rng(seed)
    gts, dets = random_scene(rng, 300)
    r = evaluate_detection(gts, dets, loose=loose)
    want = _oracle(gts, dets, CLASSES, MIN_OVERLAP_LOOSE if loose else MIN_OVERLAP)
    nonzero = 0
    for (c, m, diff), v in want.items():
        if v is None:
            assert r.ap_r40[c][m] is None
            continue
        assert r.ap_r40[c][m][diff] == pytest.approx(v[0], abs=1e-9), (c, m, diff)
        assert r.ap_r11[c][m][diff] == pytest.approx(v[1], abs=1e-9), (c, m, diff)
        nonzero += v[0] > 0
    assert nonzero > 25  # the scene is not trivially empty


def test_engine_equals_oracle_on_the_benchmark_scenes():
    from pipeline.bench.eval import synthetic_detection_frames

    gts, dets = synthetic_detection_frames(150, seed=3)
    r = evaluate_detection(gts, dets)
    want = _oracle(gts, dets, CLASSES, MIN_OVERLAP)
    for (c, m, diff), v in want.items():
        assert r.ap_r40[c][m][diff] == pytest.approx(v[0], abs=1e-9), (c, m, diff)


# ----------------------------------------------------------------------------------------- real labels
def test_real_kitti_labels_against_themselves(kitti_samples, tmp_path):
    label_dir = kitti_samples / "object" / "training" / "label_2"
    ids, gts, none = read_detection_frames(label_dir, tmp_path)  # no result files: no detections
    assert ids == [f"{i:06d}" for i in range(6)]
    assert all(len(d) == 0 for d in none)
    np.testing.assert_allclose(evaluate_detection(gts, none).ap_r40["Car"]["2d"], 0.0)
    dets = [as_detections(g) for g in gts]
    r = evaluate_detection(gts, dets)
    # valid boxes per difficulty, counted by hand from the six label files
    assert list(r.num_gt["Car"]) == [1, 3, 3]
    assert list(r.num_gt["Pedestrian"]) == [2, 2, 2]
    assert list(r.num_gt["Cyclist"]) == [0, 0, 0]  # the one cyclist is occluded (3)
    # few boxes: the devkit fills only n of the 41 precision entries ((n - 1) / 40 for R40)
    np.testing.assert_allclose(r.ap_r40["Car"]["3d"], [0.0, 5.0, 5.0])
    np.testing.assert_allclose(r.ap_r11["Car"]["3d"], [100 / 11] * 3)
    np.testing.assert_allclose(r.ap_r40["Pedestrian"]["bev"], [2.5] * 3)
    # 50 copies of the six frames: 100 wherever valid ground truth exists, AOS included
    r = evaluate_detection(gts * 50, dets * 50)
    for c in ("Car", "Pedestrian"):
        for m in ("2d", "bev", "3d", "aos"):
            np.testing.assert_allclose(r.ap_r40[c][m], 100.0)
            np.testing.assert_allclose(r.ap_r11[c][m], 100.0)
    np.testing.assert_allclose(r.ap_r40["Cyclist"]["3d"], 0.0)
    text = format_table(r)
    assert "Car AP_R40@0.70, 0.70, 0.70" in text and "100.0000, 100.0000, 100.0000" in text


def test_real_labels_with_dontcare_rows_as_detections_disable_aos(kitti_samples):
    label = read_labels(kitti_samples / "object" / "training" / "label_2" / "000001.txt")
    r = evaluate_detection([label], [as_detections(label, drop_dontcare=False)])
    assert r.ap_r40["Car"]["aos"] is None  # DontCare rows carry alpha -10
