"""``run slam``'s typed results and summary.md (pipeline.runs.slam_report), without running ORB-SLAM."""

from __future__ import annotations

import json
import types
from pathlib import Path

import numpy as np
import pytest

import pipeline.eval.odometry_files as odometry_files
from pipeline.errors import DataError
from pipeline.runs.slam_report import (
    MODES,
    MeanStd,
    ModeSummary,
    RunRecord,
    SlamSummary,
    markdown_summary,
    paper_table6,
    score_run,
    summarise_mode,
)

TRACKING = {"failed": False, "reason": None, "returncode": 0, "frames": 10, "tracked_frac": 0.9,
            "trajectory_frames": 9, "matched_points": 300.0, "fps": 20.0, "wall_s": 1.5, "log": "/l/run_0.log"}


def _rec(k: int, **kw) -> RunRecord:
    return RunRecord(run=k, **{**TRACKING, **kw})


def test_run_record_to_json_is_the_runs_json_record():
    rec = _rec(1, t_rel_pct=1.5, r_rel_deg_per_100m=0.25, ape_rmse_m=0.02, scale=1.0, segments=3,
               trajectory="/o/rgbd_dense/run_1.txt")
    want = {"run": 1, "failed": False, "reason": None, "returncode": 0, "frames": 10, "tracked_frac": 0.9,
            "trajectory_frames": 9, "matched_points": 300.0, "fps": 20.0, "wall_s": 1.5, "log": "/l/run_0.log",
            "t_rel_pct": 1.5, "r_rel_deg_per_100m": 0.25, "ape_rmse_m": 0.02, "scale": 1.0, "segments": 3,
            "trajectory": "/o/rgbd_dense/run_1.txt", "not_scored": None}
    assert rec.to_json() == want and list(rec.to_json()) == list(want)  # runs.json's key order too
    assert RunRecord.from_json(json.loads(json.dumps(want))) == rec
    with pytest.raises(ValueError, match=r"missing \['not_scored'\], unknown \['mode'\]"):
        RunRecord.from_json({**{k: v for k, v in want.items() if k != "not_scored"}, "mode": "rgbd"})


def test_run_record_state():
    assert _rec(0, failed=True, reason="never initialised").state() == "failed: never initialised"
    assert _rec(0, ape_rmse_m=0.0123, not_scored="no segment of 100 m").state() == \
        "not scored: no segment of 100 m (APE 0.012 m)"
    assert _rec(0, not_scored="x").state() == "not scored: x (APE n/a m)"
    assert _rec(0, t_rel_pct=1.234, r_rel_deg_per_100m=0.5, ape_rmse_m=0.126).state() == \
        "t_rel 1.23 %, r_rel 0.50 deg/100m, APE 0.13 m"


class _Run:
    def __init__(self, failed: bool):
        self.failed = failed

    def summary(self) -> dict:
        return {"mode": "rgbd", **TRACKING, "failed": self.failed, "reason": "lost" if self.failed else None}


@pytest.mark.parametrize("outcome, want", [
    (types.SimpleNamespace(t_rel_pct=np.float64(1.25), r_rel_deg_per_100m=0.5, ape_rmse_m=0.02,
                           scale=np.float64(1.0), segments=[1, 2]),
     {"t_rel_pct": 1.25, "r_rel_deg_per_100m": 0.5, "ape_rmse_m": 0.02, "scale": 1.0, "segments": 2,
      "not_scored": None}),
    (types.SimpleNamespace(t_rel_pct=np.nan, r_rel_deg_per_100m=np.nan, ape_rmse_m=0.1, scale=2.0, segments=[]),
     {"t_rel_pct": None, "r_rel_deg_per_100m": None, "ape_rmse_m": 0.1, "scale": 2.0, "segments": 0,
      "not_scored": "no segment of 100 m"}),
    (DataError("cannot align a straight line"),
     {"t_rel_pct": None, "r_rel_deg_per_100m": None, "ape_rmse_m": None, "scale": None, "segments": 0,
      "not_scored": "cannot align a straight line"}),
])
def test_score_run(monkeypatch, outcome, want):
    calls = []

    def fake(gt, traj, align, fmt, times_path):
        calls.append((gt, traj, align, fmt, times_path))
        if isinstance(outcome, Exception):
            raise outcome
        return outcome, None, None

    monkeypatch.setattr(odometry_files, "evaluate_odometry_files", fake)
    rec = score_run(_Run(False), 3, MODES["mono"], Path("/o/mono/run_3.tum"), Path("/gt/00.txt"),
                    Path("/s/00/times.txt"))
    # the TUM file (tracked frames only) is scored, paired with the ground truth by the sequence's timestamps
    assert calls == [(Path("/gt/00.txt"), Path("/o/mono/run_3.tum"), "sim3", "tum", Path("/s/00/times.txt"))]
    assert rec.to_json() == {"run": 3, **TRACKING, **want, "trajectory": "/o/mono/run_3.tum"}
    assert type(rec.to_json()["scale"] or 0.0) is float


def test_failed_run_is_not_scored(monkeypatch):
    monkeypatch.setattr(odometry_files, "evaluate_odometry_files",
                        lambda *a, **k: pytest.fail("a failed run was scored"))
    rec = score_run(_Run(True), 0, MODES["stereo"], Path("/t.tum"), Path("/gt.txt"), Path("/times.txt"))
    assert rec == _rec(0, failed=True, reason="lost") and rec.trajectory is None


def test_summarise_mode_by_hand():
    recs = [_rec(0, t_rel_pct=1.0, r_rel_deg_per_100m=0.2, tracked_frac=1.0, matched_points=400.0, fps=10.0),
            _rec(1, t_rel_pct=3.0, r_rel_deg_per_100m=0.4, tracked_frac=0.8, matched_points=200.0, fps=None),
            _rec(2, failed=True, reason="lost", t_rel_pct=None, tracked_frac=0.3, matched_points=0.0, fps=30.0),
            _rec(3, t_rel_pct=None, tracked_frac=0.9, matched_points=300.0, fps=20.0)]
    s = summarise_mode(recs)
    # t_rel over the 3 runs that did not fail and have one: 1 and 3; tracked / MP over all 4; FPS over 3
    assert s.to_json() == {"runs": 4, "failures": 1, "t_rel_pct": {"mean": 2.0, "std": 1.0},
                           "r_rel_deg_per_100m": {"mean": pytest.approx(0.3), "std": pytest.approx(0.1)},
                           "tracked_frac": 0.75, "matched_points": 225.0, "fps": 20.0}
    assert list(s.to_json()) == ["runs", "failures", "t_rel_pct", "r_rel_deg_per_100m", "tracked_frac",
                                 "matched_points", "fps"]
    assert summarise_mode([]) == ModeSummary(0, 0, MeanStd(None, None), MeanStd(None, None), None, None, None)


def test_slam_summary_to_json():
    entry = ModeSummary(2, 1, MeanStd(1.5, 0.0), MeanStd(0.25, 0.0), 0.5, 123.0, None)
    assert SlamSummary("00", "synthetic world at /w", {"stereo": entry}).to_json() == {
        "seq": "00", "data": "synthetic world at /w",
        "modes": {"stereo": {"runs": 2, "failures": 1, "t_rel_pct": {"mean": 1.5, "std": 0.0},
                             "r_rel_deg_per_100m": {"mean": 0.25, "std": 0.0}, "tracked_frac": 0.5,
                             "matched_points": 123.0, "fps": None}}}


def test_markdown_rows_by_hand():
    none = MeanStd(None, None)
    modes = {"stereo": ModeSummary(2, 0, MeanStd(1.234, 0.5), MeanStd(0.25, 0.125), 1.0, 317.6, 15.04),
             "rgbd_sparse": ModeSummary(2, 2, none, none, 0.1, 5.0, None),
             "rgbd_pseudo": ModeSummary(1, 0, none, none, 0.95, 250.0, 9.96)}
    records = {"rgbd_pseudo": [_rec(0, not_scored="no segment of 100 m")]}
    md = markdown_summary(SlamSummary("00", "KITTI-layout data at /k", modes), False, records, "Fed fast.",
                          kitti_seq="00")
    lines = md.splitlines()
    i = lines.index("| t_rel (%) / r_rel (deg/100m) | 00: this run (mean ± std) | failed runs | tracked frames | MP "
                    "| FPS | paper: KITTI 00 | paper: MP |")
    assert lines[i + 1:i + 6] == [
        "|---|---|---|---|---|---|---|---|",
        "| Stereo | 1.23 ± 0.50 / 0.25 ± 0.12 | 0/2 | 100.0% | 318 | 15.0 | 0.71/0.25 | 318 |",
        "| +SparseD | - | 2/2 | 10.0% | 5 | n/a | - | 0 |",
        "| +PseudoD (IP-Basic) | n/a (no segment of 100 m) | 0/1 | 95.0% | 250 | 10.0 | not in the paper | - |",
        "| +DeepLiDARD | not run here | | | | | 0.83/0.39 | 359 |"]
    assert "**Data: KITTI-layout data at /k.**" in lines and "not KITTI results" not in md
    assert any(line.endswith("ORB-SLAM2 in the paper. Fed fast.") for line in lines)
    # the trajectory files, and the frames the KITTI files hold (10 frames, 9 in the trajectory: 1 held)
    assert "`run_<k>.tum`" in lines[-1] and "`run_<k>.txt`" in lines[-1]
    assert lines[-1].endswith("Frames held in the KITTI files (summed over runs): rgbd_pseudo 1.")
    assert "real KITTI sequence 00 (ORB-SLAM2" in md
    # a sequence that stands for no KITTI sequence (outside 00-10, or the synthetic world's urban 01): n/a, not
    # another sequence's figures
    for seq in ("11", "01"):
        md = markdown_summary(SlamSummary(seq, "synthetic world at /w", {"stereo": modes["stereo"]}), True)
        assert "| Stereo | 1.23 ± 0.50 / 0.25 ± 0.12 | 0/2 | 100.0% | 318 | 15.0 | n/a | 318 |" in md.splitlines()
        assert "stands for none of them" in md and "not KITTI results" in md and "paper: KITTI" not in md
    # the synthetic highway 02 plays KITTI 01's role: KITTI 01's figures (stereo 1.48 / 0.21), not KITTI 02's
    md = markdown_summary(SlamSummary("02", "synthetic world at /w", {"stereo": modes["stereo"]}), True,
                          kitti_seq="01")
    assert "| Stereo | 1.23 ± 0.50 / 0.25 ± 0.12 | 0/2 | 100.0% | 318 | 15.0 | 1.48/0.21 | 318 |" in md.splitlines()
    assert "| FPS | paper: KITTI 01 | paper: MP |" in md and "sequence 01, whose role this sequence plays" in md


def test_paper_table6_cells():
    t = paper_table6()
    assert t["Monocular"]["seqs"]["01"] is None and t["Stereo"]["seqs"]["10"] == (0.66, 0.30)
    assert t["+OursD(w PP)"]["mp"] == 402 and len(t["+SparseD"]["seqs"]) == 11
