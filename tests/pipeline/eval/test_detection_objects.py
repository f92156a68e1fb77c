"""Per-object box quality: hand-placed boxes with known IoU and centre error."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.eval.detection_objects import box_centres, match_objects
from pipeline.kitti.files import Labels


def _labels(types, locs, dims, score=None) -> Labels:
    n = len(types)
    return Labels(type=np.array(types, "<U16"), truncated=np.zeros(n), occluded=np.zeros(n, np.int64),
                  alpha=np.zeros(n), bbox=np.tile([100.0, 100, 200, 200], (n, 1)), dimensions=np.array(dims, float),
                  location=np.array(locs, float), rotation_y=np.zeros(n),
                  score=None if score is None else np.array(score, float))


def test_best_match_iou_and_centre_error_by_hand():
    # GT car 2 x 2 x 4 (h, w, l) at z 20; the prediction is the same box moved 1 m along x (ry 0: x is the length
    # axis): intersection 3 x 2 x 2 of 4 x 2 x 2 -> IoU 12 / (16 + 16 - 12) = 0.6, centre error 1 m
    gt = _labels(["Car", "Pedestrian"], [[0, 1.5, 20], [5, 1.5, 10]], [[2, 2, 4], [1.8, 0.6, 0.8]])
    det = _labels(["Car", "Car"], [[1, 1.5, 20], [30, 1.5, 40]], [[2, 2, 4], [2, 2, 4]], score=[0.9, 0.8])
    m = match_objects([gt], [det], "Car")
    assert m.best_iou == pytest.approx([0.6]) and m.centre_error_m == pytest.approx([1.0])
    # no pedestrian prediction: unmatched, IoU 0
    p = match_objects([gt], [det], "Pedestrian")
    assert p.best_iou.tolist() == [0.0] and np.isnan(p.centre_error_m[0])
    assert p.summary() == {"objects": 1, "matched_share": 0.0, "median_best_iou_3d": 0.0,
                           "median_centre_error_m": None}


def test_no_overlap_takes_the_nearest_centre_and_medians_pool_frames():
    gt = [_labels(["Pedestrian"], [[0, 1.7, 10]], [[1.7, 0.6, 0.8]]),
          _labels(["Pedestrian"], [[0, 1.7, 10]], [[1.7, 0.6, 0.8]])]
    det = [_labels(["Pedestrian", "Pedestrian"], [[3, 1.7, 10], [0, 1.7, 14]], [[1.7, 0.6, 0.8]] * 2, [0.5, 0.9]),
           _labels(["Pedestrian"], [[0, 1.7, 10.2]], [[1.7, 0.6, 0.8]], [0.7])]
    m = match_objects(gt, det, "Pedestrian")
    assert m.centre_error_m == pytest.approx([3.0, 0.2])  # frame 0: no overlap, the nearer centre (3 m, not 4 m)
    # frame 1: 0.2 m along z, where the box is w = 0.6 wide (ry 0): overlap 0.4 / 0.6 -> IoU (2/3) / (4/3) = 0.5
    assert m.best_iou[0] == 0.0 and m.best_iou[1] == pytest.approx(0.5)
    s = m.summary()
    assert s["objects"] == 2 and s["matched_share"] == 1.0 and s["median_centre_error_m"] == pytest.approx(1.6)
    assert box_centres(np.array([[0, 1.7, 10, 1.7, 0.6, 0.8, 0]]))[0] == pytest.approx([0, 0.85, 10])


def test_detections_profile_by_hand():
    from pipeline.eval.detection_objects import detections_profile

    def boxes(types, bbox, score=None):
        n = len(types)
        return Labels(type=np.array(types, "<U16"), truncated=np.zeros(n), occluded=np.zeros(n, np.int64),
                      alpha=np.zeros(n), bbox=np.array(bbox, float).reshape(-1, 4), dimensions=np.ones((n, 3)),
                      location=np.zeros((n, 3)), rotation_y=np.zeros(n),
                      score=None if score is None else np.array(score, float))

    gt = [boxes(["Car", "DontCare"], [[0, 0, 100, 50], [300, 0, 400, 50]]), boxes(["Pedestrian"], [[0, 0, 20, 60]])]
    det = [boxes(["Car", "Car", "Car"], [[0, 0, 100, 50], [300, 0, 400, 50], [500, 0, 600, 50]], [0.9, 0.3, 0.2]),
           boxes(["Car"], [[0, 0, 20, 60]], [0.5])]
    p = detections_profile(gt, det, "Car")
    # frame 0: one match (0.9); one on a DontCare region (0.3) and one on nothing (0.2): both background, a
    # DontCare region is no object; frame 1: a car on the pedestrian: not background (IoU 1 with a GT box), no match
    assert p["gt_per_frame"] == 0.5 and p["detections_per_frame"] == 2.0 and p["median_gt_height_px"] == 50.0
    assert p["matched_share"] == 0.25 and p["background_share"] == 0.5
    assert p["median_score_matched"] == 0.9 and p["median_score_background"] == pytest.approx(0.25)


def test_frustum_box_purity_by_hand():
    from pipeline.eval.detection_objects import frustum_box_purity

    # a pedestrian 1.6 x 0.6 x 0.8 (h, w, l) standing at x 0, z 10 (bottom centre y 1.6, ry 0; 2D box 100-200 px);
    # frustum 0: four scan points on its front (z 9.8) and four filled ones, two inside (z 10.2), two 3 m behind
    gt = {7: _labels(["Pedestrian"], [[0.0, 1.6, 10.0]], [[1.6, 0.6, 0.8]])}
    scan = [[0.1, 1.0, 9.8], [-0.1, 1.2, 9.8], [0.0, 0.5, 9.8], [0.2, 0.8, 9.8]]
    fill = [[0.1, 1.0, 10.2], [-0.1, 1.1, 10.2], [0.0, 1.0, 13.0], [0.1, 1.0, 13.0]]
    pts = np.array([scan + fill] * 4, float)
    from_sparse = np.array([[True] * 4 + [False] * 4] * 4)
    box2d = np.array([[100.0, 100, 200, 200], [100.0, 100, 200, 200], [500.0, 100, 600, 200], [100.0, 100, 200, 200]])
    # frustum 1 is a Car (no Car in the frame), 2 meets no box, 3 lies in a frame without labels: only 0 counts
    out = frustum_box_purity(pts, from_sparse, ["Pedestrian", "Car", "Pedestrian", "Pedestrian"], box2d,
                             [7, 7, 7, 8], gt)
    assert list(out) == ["Pedestrian"]
    p = out["Pedestrian"]
    assert p["frustums"] == 1 and p["scan_in_box"] == 1.0 and p["fill_in_box"] == 0.5
    # range offsets within 1 m of the centre: the scan's front at -0.2 m, the filled points inside at +0.2 m
    # (the two 3 m behind are not near); range is the x-z distance from the camera
    assert p["scan_range_offset_m"] == pytest.approx(np.median([np.hypot(x, z) - 10 for x, _, z in scan]))
    assert p["fill_range_offset_m"] == pytest.approx(np.median([np.hypot(x, z) - 10 for x, _, z in fill[:2]]))
    assert p["fill_range_offset_m"] > 0.19 and p["scan_range_offset_m"] < -0.19
