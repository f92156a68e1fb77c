"""``run detection``'s typed results and summary.md (pipeline.runs.detection_report), without running anything."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.runs.detection_report import APBlock, ClassAP, DetectionSummary, ap_block, markdown_summary

NONE3 = (None, None, None)


def _summary() -> DetectionSummary:
    car = ClassAP((None, 12.345, 50.0), (None, 20.0, 30.0), (None, 40.0, 41.0))
    ped = ClassAP((1.0, 2.0, 3.0), (4.0, 5.0, 6.0), (7.0, 8.0, 9.0))
    cyc = ClassAP(NONE3, NONE3, NONE3)
    return DetectionSummary("synthetic world at /w", "val", 4, {"sparse": APBlock({"Car": car, "Pedestrian": ped,
                                                                                  "Cyclist": cyc})},
                            {"sparse": 7})


def test_summary_to_json_is_the_summary_json_layout():
    got = _summary().to_json()
    assert got == {
        "data": "synthetic world at /w", "split": "val", "recall_points": 40,
        "inputs": {"sparse": {"Car": {"3d": [None, 12.345, 50.0], "bev": [None, 20.0, 30.0], "2d": [None, 40.0, 41.0]},
                              "Pedestrian": {"3d": [1.0, 2.0, 3.0], "bev": [4.0, 5.0, 6.0], "2d": [7.0, 8.0, 9.0]},
                              "Cyclist": {"3d": [None] * 3, "bev": [None] * 3, "2d": [None] * 3}}},
        "frames": 4, "frustums": {"sparse": 7}}
    # key order is part of the file: summary.json lists data, split, recall_points, inputs, frames, frustums
    assert list(got) == ["data", "split", "recall_points", "inputs", "frames", "frustums"]
    assert list(got["inputs"]["sparse"]["Car"]) == ["3d", "bev", "2d"]
    assert json.loads(json.dumps(got)) == got


class _Result:
    """The two things ap_block reads of a DetectionResult."""

    def __init__(self, table, num_gt):
        self.table, self.num_gt = table, num_gt

    def ap(self, recall_points):
        assert recall_points == 40
        return self.table


def test_ap_block_none_without_ground_truth_or_finite_value():
    table = {c: {"3d": np.array([0.0, 55.5, np.nan]), "bev": np.array([10.0, 20.0, 30.0]),
                 "2d": np.array([1.0, np.inf, 3.0]), "aos": None} for c in ("Car", "Pedestrian", "Cyclist")}
    num_gt = {"Car": np.array([0, 2, 2]), "Pedestrian": np.array([1, 1, 1]), "Cyclist": np.array([0, 0, 0])}
    block = ap_block(_Result(table, num_gt))
    assert block.to_json() == {
        # no easy Car in the ground truth: None, not the devkit's 0; NaN and inf are None too
        "Car": {"3d": [None, 55.5, None], "bev": [None, 20.0, 30.0], "2d": [None, None, 3.0]},
        "Pedestrian": {"3d": [0.0, 55.5, None], "bev": [10.0, 20.0, 30.0], "2d": [1.0, None, 3.0]},
        "Cyclist": {"3d": [None] * 3, "bev": [None] * 3, "2d": [None] * 3}}
    assert type(block["Car"].ap_3d[1]) is float and block["Pedestrian"].metric("bev") == (10.0, 20.0, 30.0)


def test_bad_values_rejected():
    with pytest.raises(ValueError, match="ap_bev needs 3 values"):
        ClassAP((1.0, 2.0, 3.0), (1.0, 2.0), (1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="metric must be one of"):
        ClassAP(NONE3, NONE3, NONE3).metric("aos")
    with pytest.raises(ValueError, match="differ"):
        DetectionSummary("d", "val", 1, {"sparse": APBlock({})}, {"dense": 3})


def test_markdown_rows_by_hand():
    md = markdown_summary(_summary(), "synthetic world at /w", True, {"sparse": "w/sparse.pt (tiny)"})
    lines = md.splitlines()
    head = ("| Input | Car Eas. | Car Mod. | Car Har. | Pedestrian Eas. | Pedestrian Mod. | Pedestrian Har. | "
            "Cyclist Eas. | Cyclist Mod. | Cyclist Har. |")
    i = lines.index(head[:-1] + "| paper's KITTI Mod. Car / Ped / Cyc | frustums |")
    assert lines[i + 1] == "|---" * 12 + "|"
    assert lines[i + 2] == ("| Sparse LiDAR (`sparse`) | n/a | 12.35 | 50.00 | 1.00 | 2.00 | 3.00 | n/a | n/a | n/a "
                            "| 71.17 / 55.61 / 56.91 | 7 |")
    # the paper's rows and the BEV / 2D tables have no frustum column
    assert lines.count(head) == 3 and lines.count("|---" * 10 + "|") == 3
    assert "| paper, KITTI: DCU | 78.43 | 61.43 | 51.39 | 59.95 | 50.74 | 43.15 | 62.84 | 43.39 | 41.18 |" in lines
    j = lines.index("## AP_BEV (R40, %)")
    assert lines[j + 4] == "| Sparse LiDAR (`sparse`) | n/a | 20.00 | 30.00 | 4.00 | 5.00 | 6.00 | n/a | n/a | n/a |"
    assert "Data: synthetic world at /w (4 frames)." in lines and "SYNTHETIC" in md
    assert lines[-1] == "- `sparse`: w/sparse.pt (tiny)" and md.endswith("\n")
