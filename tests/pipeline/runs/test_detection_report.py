"""``run detection``'s typed results and summary.md (pipeline.runs.detection_report), without running anything."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.runs.detection_report import (
    APBlock,
    ClassAP,
    DetectionSummary,
    SeededAP,
    ap_block,
    markdown_summary,
    paper_claims,
)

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
        "inputs": {"sparse": {"Car": {"3d": [None, 12.345, 50.0], "3d_std": [None, 0.0, 0.0],
                                      "bev": [None, 20.0, 30.0], "bev_std": [None, 0.0, 0.0],
                                      "2d": [None, 40.0, 41.0], "2d_std": [None, 0.0, 0.0]},
                              "Pedestrian": {"3d": [1.0, 2.0, 3.0], "3d_std": [0.0] * 3, "bev": [4.0, 5.0, 6.0],
                                             "bev_std": [0.0] * 3, "2d": [7.0, 8.0, 9.0], "2d_std": [0.0] * 3},
                              "Cyclist": {k: [None] * 3 for k in ("3d", "3d_std", "bev", "bev_std", "2d", "2d_std")}}},
        "seeds": 1, "frames": 4, "frustums": {"sparse": 7}}
    # key order is part of the file: summary.json lists data, split, recall_points, inputs, seeds, frames, frustums
    assert list(got) == ["data", "split", "recall_points", "inputs", "seeds", "frames", "frustums"]
    assert list(got["inputs"]["sparse"]["Car"]) == ["3d", "3d_std", "bev", "bev_std", "2d", "2d_std"]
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


def _block(car_mod: float) -> APBlock:
    full = ClassAP((1.0, car_mod, 3.0), (1.0, car_mod, 3.0), (1.0, car_mod, 3.0))
    return APBlock({"Car": full, "Pedestrian": full, "Cyclist": ClassAP(NONE3, NONE3, NONE3)})


def test_seeded_ap_mean_and_sample_std_by_hand():
    b = SeededAP((_block(70.0), _block(74.0), _block(78.0)))
    assert b.seeds == 3 and b.mean("Car", "3d") == (1.0, 74.0, 3.0)
    assert b.std("Car", "3d") == pytest.approx((0.0, 4.0, 0.0))  # sample std of 70, 74, 78 (ddof 1)
    assert b.mean("Cyclist", "bev") == NONE3 and b.std("Cyclist", "2d") == NONE3
    s = DetectionSummary("d", "val", 3, {"sparse": b, "dense": _block(10.0)}, {"sparse": 1, "dense": 1})
    assert s.seeds == {"sparse": 3, "dense": 1}
    md = markdown_summary(s, "d", True, {})
    assert "| Sparse LiDAR (`sparse`) | 1.00 ± 0.00 | 74.00 ± 4.00 | 3.00 ± 0.00 |" in md


class _Delta:
    def __init__(self, mod, lo, hi):
        self.delta = np.array([0.0, mod, 0.0])
        self.ci = np.array([[0.0, 0.0], [lo, hi], [0.0, 0.0]])


def test_paper_claims_verdicts_by_hand():
    deltas = {"dense_pp": {"Pedestrian": _Delta(5.0, 1.0, 9.0), "Cyclist": _Delta(-4.0, -8.0, -1.0)},
              "dense": {"Car": _Delta(0.5, -2.0, 2.5), "Pedestrian": _Delta(-1.0, -4.0, 2.0),
                        "Cyclist": _Delta(-9.0, -12.0, -5.0)}}
    pp = {"Car": _Delta(1.0, -1.0, 3.0)}
    claims = paper_claims(deltas, pp)
    got = {(c["input"], c["reference"], c["class"]): c["verdict"] for c in claims}
    assert got == {("dense_pp", "sparse", "Pedestrian"): "holds", ("dense_pp", "sparse", "Cyclist"): "refuted",
                   ("dense", "sparse", "Car"): "holds", ("dense", "sparse", "Pedestrian"): "inconclusive",
                   ("dense", "sparse", "Cyclist"): "refuted", ("dense_pp", "dense", "Car"): "inconclusive"}
    assert all(c["difficulty"] == "moderate" for c in claims) and claims[0]["ci"] == [1.0, 9.0]
    s = DetectionSummary("d", "val", 3, {"sparse": _block(1.0)}, {"sparse": 1}, claims=claims,
                         valid_gt={"Car": [3, 12, 14], "Pedestrian": [1, 4, 4], "Cyclist": [0, 0, 0]})
    md = markdown_summary(s, "d", True, {})
    assert "- **refuted**: DenseLiDAR with PP beats sparse LiDAR for Cyclist" in md
    # fewer than 10 valid moderate objects: the markdown says the AP is degenerate, for those classes only
    assert "Degenerate AP" in md and "Pedestrian (4), Cyclist (0)" in md and "Car (12)" not in md


def test_world_spread_by_hand():
    from pipeline.runs.detection_report import markdown_worlds, world_spread

    def world(car_mod, d2_mod):
        s = DetectionSummary("w", "val", 3, {"sparse": _block(car_mod)}, {"sparse": 1},
                             detector_2d={"Car": (1.0, d2_mod, 1.0), "Pedestrian": (1.0, 2.0, 3.0),
                                          "Cyclist": NONE3})
        return s.to_json()

    spread = world_spread({"train": world(90.0, 95.0), "a": world(60.0, 70.0), "b": world(70.0, 80.0)},
                          unseen=["a", "b"])
    car = spread["inputs"]["sparse"]["Car"]
    assert car["per_world"] == {"train": 90.0, "a": 60.0, "b": 70.0}
    assert car["mean_unseen"] == pytest.approx(65.0) and car["std_unseen"] == pytest.approx(np.sqrt(50.0))
    assert spread["detector_2d"]["Car"]["mean_unseen"] == pytest.approx(75.0)
    assert spread["inputs"]["sparse"]["Cyclist"]["mean_unseen"] is None  # no valid ground truth
    md = markdown_worlds(spread, "val")
    assert "| `sparse` | Car | 90.00 | 60.00 | 70.00 | 65.00 ± 7.07 |" in md and "train (train world)" in md
    with pytest.raises(ValueError, match="no summary"):
        world_spread({"a": world(1.0, 1.0)}, unseen=["c"])


def test_cross_checks_flag_a_detector_that_fails_on_the_scans_points():
    from pipeline.runs.detection_report import cross_checks

    def row(on_sparse, *others):
        return {"sparse": on_sparse, **{k: SeededAP((_block(v),)) for k, v in zip(("dense", "dense_pp"), others)}}

    cross = {"sparse": row(SeededAP((_block(80.0),)), 70.0, 72.0),
             "dense": row(SeededAP((_block(65.0), _block(67.0))), 75.0, 74.0),
             "dense_pp": row(SeededAP((_block(78.0),)), 1.0, 79.0)}
    checks = {(c["input"], c["class"]): c for c in cross_checks(cross)}
    assert checks[("dense", "Car")]["difference"] == pytest.approx(-14.0) and checks[("dense", "Car")]["ok"] is False
    assert checks[("dense_pp", "Car")]["ok"] is True and checks[("dense_pp", "Cyclist")]["ok"] is None
    s = DetectionSummary("d", "val", 3, {n: cross[n][n] for n in cross}, {n: 1 for n in cross}, cross=cross,
                         checks=cross_checks(cross))
    md = markdown_summary(s, "d", True, {})
    assert "**Suspect trainings**" in md and "`dense` Car (-14.00)" in md and "`dense_pp` Car" not in md


def test_holdout_curve_rows_by_hand():
    from pipeline.runs.detection_report import HOLDOUT_COLUMNS, holdout_curve_rows

    hist = [{"epoch": 0, "lr": 1e-3, "seconds": 10.4, "total": 5.0, "holdout_loss": 4.0, "holdout_box_error": 0.5},
            {"epoch": 1, "lr": 5e-4, "seconds": 20.3, "total": 3.0, "holdout_loss": 3.5, "holdout_box_error": 0.4},
            {"epoch": 2, "lr": 5e-4, "seconds": 20.0, "total": 2.0, "holdout_loss": 3.9, "holdout_box_error": 0.45}]
    metas = {"dcu": [{"history": hist, "epoch": 1, "extra": {"train_seed": 2, "best_epoch": 1}}],
             "sparse": [{"history": hist[:1], "epoch": 0, "extra": {}}]}
    rows = holdout_curve_rows(metas)
    assert [tuple(r) for r in rows] == [HOLDOUT_COLUMNS] * 4
    assert [(r["input"], r["seed"], r["epoch"], r["train_seconds_cum"], r["kept"]) for r in rows] == [
        ("dcu", 2, 0, 10, 0), ("dcu", 2, 1, 31, 1), ("dcu", 2, 2, 51, 0), ("sparse", 0, 0, 10, 1)]
    assert rows[1]["holdout_box_error"] == 0.4 and rows[2]["train_loss"] == 2.0
    # no held-out set: NaN held-out columns
    nan = holdout_curve_rows({"sparse": [{"history": [{"epoch": 0, "lr": 1e-3, "seconds": 1, "total": 1.0}]}]})
    assert np.isnan(nan[0]["holdout_box_error"]) and np.isnan(nan[0]["holdout_loss"])
