"""``pipeline eval depth|detection|odometry`` through ``pipeline.cli.main``: JSON layouts, printed tables,
and one-line errors with exit code 2 for bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.kitti.files import PNG_SIGNATURE, read_times, write_depth_png, write_poses, write_times, write_tum_poses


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


def curvy_drive(n: int, scale: float = 1.0, yaw_drift: float = 0.0, seed: int = 0) -> np.ndarray:
    """(n, 4, 4) camera poses 1 m a frame along a winding road (rotations exactly orthonormal), optionally with a
    scale error and a heading drift per frame."""
    rng = np.random.default_rng(seed)
    yaw = np.cumsum(rng.normal(0.0, 0.02, n))
    poses = np.tile(np.eye(4), (n, 1, 1))
    for i in range(1, n):
        poses[i, :3, 3] = poses[i - 1, :3, 3] + [math.sin(yaw[i]), 0.0, math.cos(yaw[i])]
    for i in range(n):
        a = yaw[i] + yaw_drift * i
        poses[i, :3, :3] = [[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]]
    poses[:, :3, 3] *= scale
    return poses


def odometry_json(capsys, *args: str, out) -> dict:
    assert main(["eval", "odometry", *args, "--json", str(out)]) == 0, capsys.readouterr().err
    return json.loads(out.read_text())


def test_eval_odometry_tum_converted_from_kitti_scores_the_same(tmp_path, capsys):
    n = 600
    write_poses(tmp_path / "gt.txt", curvy_drive(n))
    write_times(tmp_path / "times.txt", 0.1036 * np.arange(n) + 0.004 * np.sin(np.arange(n)))
    est = curvy_drive(n, scale=1.03, yaw_drift=3e-5)
    write_poses(tmp_path / "est.txt", est)
    write_tum_poses(tmp_path / "est.tum", read_times(tmp_path / "times.txt"), est)
    kitti = odometry_json(capsys, "--gt", str(tmp_path / "gt.txt"), "--est", str(tmp_path / "est.txt"),
                          out=tmp_path / "k.json")
    tum = odometry_json(capsys, "--gt", str(tmp_path / "gt.txt"), "--times", str(tmp_path / "times.txt"),
                        "--format", "tum", "--est", str(tmp_path / "est.tum"), out=tmp_path / "t.json")
    assert kitti["t_rel_pct"] > 2.0 and kitti["r_rel_deg_per_100m"] > 0.1  # a real error to agree on
    for key in ("t_rel_pct", "r_rel_deg_per_100m", "ape_rmse_m"):
        assert tum[key] == pytest.approx(kitti[key], rel=1e-9), key
    for L in ("100", "400", "500"):
        assert tum["per_length"][L] == pytest.approx(kitti["per_length"][L], rel=1e-9)
    # evo's options by their evo names: the estimate's clock 2 s ahead, taken back by --t_offset
    write_tum_poses(tmp_path / "late.tum", read_times(tmp_path / "times.txt") + 2.0, est)
    late = odometry_json(capsys, "--gt", str(tmp_path / "gt.txt"), "--times", str(tmp_path / "times.txt"),
                         "--format", "tum", "--est", str(tmp_path / "late.tum"), "--t_offset", "-2",
                         "--t_max_diff", "0.001", out=tmp_path / "l.json")
    assert late["t_rel_pct"] == pytest.approx(kitti["t_rel_pct"], rel=1e-9)


def test_eval_odometry_folders_per_sequence_and_pooled(tmp_path, capsys):
    gt_dir, est_dir = tmp_path / "poses", tmp_path / "results"
    drives = {"00": (400, 1.02, 0.0), "01": (900, 1.0, 4e-5), "02": (300, 1.0, 0.0)}
    for name, (n, scale, drift) in drives.items():
        write_poses(gt_dir / f"{name}.txt", curvy_drive(n, seed=int(name)))
        if name != "02":  # no estimate for 02: missing, not an error
            write_poses(est_dir / f"{name}.txt", curvy_drive(n, scale, drift, seed=int(name)))
    rep = odometry_json(capsys, "--gt-dir", str(gt_dir), "--est-dir", str(est_dir), "--md", str(tmp_path / "t.md"),
                        out=tmp_path / "all.json")
    text = capsys.readouterr().out
    assert rep["missing"] == ["02"] and list(rep["sequences"]) == ["00", "01"]
    single = {}
    for name in ("00", "01"):
        single[name] = odometry_json(capsys, "--gt", str(gt_dir / f"{name}.txt"), "--est",
                                     str(est_dir / f"{name}.txt"), out=tmp_path / f"{name}.json")
        for key in ("t_rel_pct", "r_rel_deg_per_100m", "ape_rmse_m", "per_length"):
            assert rep["sequences"][name][key] == single[name][key]
    # the devkit's average, from each sequence's per-length counts and means: all segments pooled
    seg = {k: sum(v["segments"] for v in s["per_length"].values()) for k, s in single.items()}
    for key in ("t_rel_pct", "r_rel_deg_per_100m"):
        pooled = sum(v[key] * v["segments"] for s in single.values() for v in s["per_length"].values()
                     if v["segments"]) / sum(seg.values())
        assert rep["total"][key] == pytest.approx(pooled, rel=1e-12)
        assert rep["total"][key] != pytest.approx((single["00"][key] + single["01"][key]) / 2, rel=1e-3)
    assert rep["total"]["segments"] == sum(seg.values()) and seg["01"] > 2 * seg["00"] > 0
    lines = text.splitlines()
    assert any(line.split()[:2] == ["02", "missing"] for line in lines)
    row00 = next(line.split() for line in lines if line.split()[:1] == ["00"])
    assert row00[1:5] == ["400", str(seg["00"]), f"{single['00']['t_rel_pct']:.4f}",
                          f"{single['00']['r_rel_deg_per_100m']:.4f}"]
    md = (tmp_path / "t.md").read_text()
    assert "| 02 | missing |" in md and f"| all (2 scored) | | {rep['total']['segments']} |" in md


@pytest.mark.parametrize("text, problem", [
    ("0.0 0 0 0 0 0 0 1\n0.1 0 0 1 0 0 1\n", "line 2 has 7 columns"),
    ("0.0 0 0 0 0 0 0 1\n0.1 0 0 nan 0 0 0 1\n", "line 2 holds a non-finite value"),
    ("0.0 0 0 0 0 0 0 1\n0.2 0 0 1 0 0 0 1\n0.1 0 0 2 0 0 0 1\n", "timestamps must increase"),
], ids=["7-columns", "nan", "unsorted"])
def test_eval_odometry_bad_tum_file_is_one_line(tmp_path, capsys, text, problem):
    poses = np.tile(np.eye(4), (3, 1, 1))
    write_poses(tmp_path / "gt.txt", poses)
    write_times(tmp_path / "times.txt", [0.0, 0.1, 0.2])
    est = tmp_path / "est.tum"
    est.write_text(text)
    out = tmp_path / "odo.json"
    assert main(["eval", "odometry", "--gt", str(tmp_path / "gt.txt"), "--times", str(tmp_path / "times.txt"),
                 "--format", "tum", "--est", str(est), "--json", str(out)]) == 2
    assert problem in one_error_line(capsys, est)
    assert not out.exists()


def test_eval_odometry_needs_one_pair_of_inputs(tmp_path, capsys):
    assert main(["eval", "odometry", "--gt", str(tmp_path / "a.txt"), "--est-dir", str(tmp_path)]) == 2
    assert "--gt-dir" in capsys.readouterr().err
