"""``pipeline eval depth|detection|odometry`` through ``pipeline.cli.main``: JSON layouts, printed tables,
and one-line errors with exit code 2 for bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.kitti.files import PNG_SIGNATURE, write_depth_png, write_poses


def one_error_line(capsys, path) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert str(path) in err[0]
    return err[0]


# ----------------------------------------------------------------------------------------- depth
def test_eval_depth_json(tmp_path, capsys):
    gt = np.zeros((4, 6), np.float32)
    gt[1, 1], gt[2, 4] = 10.0, 20.0
    pred = np.zeros((4, 6), np.float32)
    pred[1, 0], pred[1, 5] = 11.0, 12.0  # row 1 becomes 11, 11, 11, 11, 11, 12 (interior gap -> min)
    pred[2, :] = 18.0
    write_depth_png(tmp_path / "gt" / "0000000005.png", gt)
    write_depth_png(tmp_path / "pred" / "0000000005.png", pred)
    out = tmp_path / "depth.json"
    assert main(["eval", "depth", "--gt", str(tmp_path / "gt"), "--pred", str(tmp_path / "pred"),
                 "--json", str(out)]) == 0
    rep = json.loads(out.read_text())
    assert set(rep) == {"frames", "rmse_mm", "mae_mm", "irmse_per_km", "imae_per_km", "per_frame"}
    assert rep["frames"] == 1
    assert rep["mae_mm"] == pytest.approx(1000 * (1 + 2) / 2)
    assert rep["rmse_mm"] == pytest.approx(1000 * math.sqrt((1 + 4) / 2))
    assert rep["imae_per_km"] == pytest.approx(1000 * (abs(1 / 10 - 1 / 11) + abs(1 / 20 - 1 / 18)) / 2)
    assert set(rep["per_frame"]["0000000005.png"]) == {"rmse_mm", "mae_mm", "irmse_per_km", "imae_per_km"}
    assert "RMSE  [mm]   : 1581.14" in capsys.readouterr().out


def test_eval_depth_size_mismatch_is_one_line(tmp_path, capsys):
    write_depth_png(tmp_path / "gt" / "a.png", np.ones((10, 12)))
    write_depth_png(tmp_path / "pred" / "a.png", np.ones((10, 13)))
    out = tmp_path / "depth.json"
    assert main(["eval", "depth", "--gt", str(tmp_path / "gt"), "--pred", str(tmp_path / "pred"),
                 "--json", str(out)]) == 2
    line = one_error_line(capsys, tmp_path / "pred" / "a.png")
    assert "13x10" in line and "12x10" in line
    assert not out.exists()


# ----------------------------------------------------------------------------------------- detection
CAR_GT = "Car 0.00 0 0.30 100.00 100.00 200.00 200.00 1.50 2.00 4.00 0.00 1.50 20.00 0.00\n"


def write_frames(tmp_path, n, det_line):
    (tmp_path / "label").mkdir()
    (tmp_path / "res").mkdir()
    for i in range(n):
        (tmp_path / "label" / f"{i:06d}.txt").write_text(CAR_GT)
        if det_line is not None:
            (tmp_path / "res" / f"{i:06d}.txt").write_text(det_line)


def test_eval_detection_json_and_table(tmp_path, capsys):
    # 50 frames, each a car found with 3D IoU (4 - 0.9) / (4 + 0.9) = 0.63: a hit for 2D, a miss for 3D at 0.7,
    # a hit with --loose (0.5)
    write_frames(tmp_path, 50, CAR_GT.strip().replace(" 0.00 1.50 20.00 ", " 0.90 1.50 20.00 ") + " 0.9\n")
    out = tmp_path / "ap.json"
    args = ["eval", "detection", "--gt", str(tmp_path / "label"), "--pred", str(tmp_path / "res")]
    assert main(args + ["--json", str(out)]) == 0
    rep = json.loads(out.read_text())
    assert rep["recall_points"] == 40
    assert set(rep) == {"recall_points", "Car", "Pedestrian", "Cyclist"}
    assert set(rep["Car"]) == {"3d", "bev", "2d", "aos"}
    assert rep["Car"]["2d"] == pytest.approx([100.0, 100.0, 100.0])
    assert rep["Car"]["aos"] == pytest.approx([100.0, 100.0, 100.0])
    assert rep["Car"]["3d"] == pytest.approx([0.0, 0.0, 0.0])
    assert rep["Pedestrian"]["2d"] == [0.0, 0.0, 0.0]
    text = capsys.readouterr().out
    assert "Car AP_R40@0.70, 0.70, 0.70:" in text and "bbox AP:100.0000, 100.0000, 100.0000" in text
    assert main(args + ["--json", str(out), "--loose", "--recall-points", "11"]) == 0
    rep = json.loads(out.read_text())
    assert rep["recall_points"] == 11
    assert rep["Car"]["3d"] == pytest.approx([100.0, 100.0, 100.0])
    assert "Car AP_R11@0.70, 0.50, 0.50:" in capsys.readouterr().out


def test_eval_detection_ids_and_missing_results(tmp_path, capsys):
    write_frames(tmp_path, 45, None)  # no result files at all: no detections
    ids = tmp_path / "ids.txt"
    ids.write_text("".join(f"{i:06d}\n" for i in range(0, 45, 2)))
    out = tmp_path / "ap.json"
    assert main(["eval", "detection", "--gt", str(tmp_path / "label"), "--pred", str(tmp_path / "res"),
                 "--ids", str(ids), "--json", str(out)]) == 0
    assert json.loads(out.read_text())["Car"]["2d"] == [0.0, 0.0, 0.0]
    assert "frames: 23" in capsys.readouterr().out


def test_eval_detection_wrong_column_count_is_one_line(tmp_path, capsys):
    write_frames(tmp_path, 3, CAR_GT.strip() + " 0.9\n")
    bad = tmp_path / "res" / "000001.txt"
    bad.write_text(CAR_GT)  # 15 columns: no score
    assert main(["eval", "detection", "--gt", str(tmp_path / "label"), "--pred", str(tmp_path / "res")]) == 2
    assert "15 columns" in one_error_line(capsys, bad)
    bad.write_text("Car 0 0 0 1 2 3\n")
    assert main(["eval", "detection", "--gt", str(tmp_path / "label"), "--pred", str(tmp_path / "res")]) == 2
    assert "7 columns" in one_error_line(capsys, bad)


# ----------------------------------------------------------------------------------------- odometry
@pytest.mark.slow
def test_eval_odometry_json_and_plots(kitti_samples, tmp_path, capsys):
    odo = kitti_samples / "odometry"
    out = tmp_path / "odo.json"
    plots = tmp_path / "plots"
    assert main(["eval", "odometry", "--gt", str(odo / "poses" / "00.txt"),
                 "--est", str(odo / "gpl3_evo" / "results" / "KITTI_00_ORB.txt"),
                 "--json", str(out), "--plots", str(plots)]) == 0
    rep = json.loads(out.read_text())
    assert set(rep) == {"t_rel_pct", "r_rel_deg_per_100m", "ape_rmse_m", "per_length"}
    assert rep["t_rel_pct"] == pytest.approx(0.6997, rel=1e-3)
    assert rep["r_rel_deg_per_100m"] == pytest.approx(0.2534, rel=1e-3)
    assert list(rep["per_length"]) == [str(L) for L in range(100, 900, 100)]
    assert set(rep["per_length"]["100"]) == {"t_rel_pct", "r_rel_deg_per_100m", "segments"}
    assert sum(v["segments"] for v in rep["per_length"].values()) > 3000
    for name in ("per_length.png", "trajectory.png"):
        assert (plots / name).read_bytes()[:8] == PNG_SIGNATURE
    assert "t_rel [%]          : 0.6997" in capsys.readouterr().out


def test_eval_odometry_non_finite_pose_is_one_line(kitti_samples, tmp_path, capsys):
    est = tmp_path / "est.txt"
    poses = np.tile(np.eye(4), (5, 1, 1))
    write_poses(est, poses)
    lines = est.read_text().splitlines()
    lines[3] = lines[3].rsplit(" ", 1)[0] + " inf"
    est.write_text("\n".join(lines) + "\n")
    out = tmp_path / "odo.json"
    assert main(["eval", "odometry", "--gt", str(kitti_samples / "odometry" / "poses" / "00.txt"),
                 "--est", str(est), "--json", str(out)]) == 2
    assert "line 4" in one_error_line(capsys, est)
    assert not out.exists()
