"""``run indoor``'s report: averages over frames, the monotonicity verdict, the paper's Table 7 beside, labels."""

from __future__ import annotations

import math

import pytest

from pipeline.config.completion import CompletionConfig
from pipeline.runs.completion_studies import ABLATION
from pipeline.runs.indoor import method_config
from pipeline.runs.indoor_report import PAPER_TABLE7, average_scores, falls_monotonically, markdown_summary


def rec(rmse100, rmse1000, pts=None):
    m = {"100": {"rmse_m": rmse100, "rel": 0.1, "delta1": 0.9}, "1000": {"rmse_m": rmse1000, "rel": 0.05, "delta1": 1.0}}
    if pts is not None:
        for n in m:
            m[n]["points_in"] = pts
    return {"pseudo": m, "denselidar": m, "dcu": m}


def test_average_over_frames_by_hand():
    s = average_scores([rec(0.4, 0.2, 100), rec(0.2, 0.1, 98)], ("pseudo", "denselidar"), (100, 1000))
    assert s["denselidar"]["100"] == {"rmse_m": pytest.approx(0.3), "rel": pytest.approx(0.1),
                                      "delta1": pytest.approx(0.9), "points_in": 99.0}
    assert s["pseudo"]["1000"]["rmse_m"] == pytest.approx(0.15)
    assert average_scores([rec(math.nan, 0.1)], ("pseudo",), (100,))["pseudo"]["100"]["rmse_m"] is None
    with pytest.raises(ValueError):
        average_scores([], ("pseudo",), (100,))


def test_monotonic_verdict():
    v = {"100": {"rmse_m": 0.3}, "300": {"rmse_m": 0.2}, "1000": {"rmse_m": 0.2}}
    assert not falls_monotonically(v, (100, 300, 1000))  # equal is not a fall
    assert falls_monotonically(v, (1000, 100))  # sorted by count, not by the order given
    v["1000"]["rmse_m"] = None
    assert not falls_monotonically(v, (100, 1000))


def summary(synthetic: bool) -> dict:
    scores = average_scores([rec(0.4, 0.2, 100)], ("pseudo", "denselidar", "dcu"), (100, 1000))
    return {"data": "synthetic indoor world (preset indoor, seed 0; NYUv2 layout, not NYUv2)" if synthetic
            else "NYUv2 (labelled file) at /x", "synthetic": synthetic, "protocol": "paper", "protocol_note": "p",
            "split": "val", "frames": 1, "samples": [100, 1000], "training": "t",
            "methods": {"denselidar": scores["denselidar"], "dcu": scores["dcu"]}, "pseudo": scores["pseudo"]}


def test_markdown_puts_the_paper_beside_and_labels_synthetic_data():
    md = markdown_summary(summary(True))
    assert "**These are synthetic frames, not NYUv2**" in md
    row = next(line for line in md.splitlines() if line.startswith("| 100 |"))
    assert row == "| 100 | 0.400 | 0.400 | 0.400 | 0.381 | 0.298 |"  # ours, then the paper's DeepLiDAR, DenseLiDAR
    header = md.splitlines()[md.splitlines().index(row) - 2]
    assert "single DCU (stand-in for DeepLiDAR)" in header and "paper's Table 7 (NYUv2): DeepLiDAR" in header
    assert "Points reaching DenseLiDAR after rectification (mean per frame): 100: 100, 1000: 100" in md
    assert "RMSE falls monotonically from 100 to 1000 points" in md
    assert "not NYUv2**" not in markdown_summary(summary(False))


def test_paper_table7_as_in_the_paper():
    assert PAPER_TABLE7["DenseLiDAR"][10000] == 0.101 and PAPER_TABLE7["DeepLiDAR"][5000] == 0.189
    assert all(PAPER_TABLE7["DenseLiDAR"][n] < PAPER_TABLE7["DeepLiDAR"][n] for n in PAPER_TABLE7["DeepLiDAR"])


def test_the_methods_switches_are_the_ablation_baseline_and_the_paper_unit():
    base = dict(ABLATION)["baseline"]
    dcu = method_config(CompletionConfig(), "dcu")
    assert {k: getattr(dcu, k) for k in base} == base
    full = dict(ABLATION)["+residual"]
    dl = method_config(CompletionConfig(rectification=False), "denselidar")
    assert {k: getattr(dl, k) for k in full} == full
