"""The file side of the odometry evaluator: TUM files through evo's reader and association, KITTI ground truth
timed by times.txt, folders of sequences as the devkit pairs them, and bad files as one DataError each."""

from __future__ import annotations

import numpy as np
import pytest
from evo.core.trajectory import PoseTrajectory3D

from pipeline.errors import DataError
from pipeline.eval.odometry_files import (
    evaluate_odometry_dirs,
    evaluate_odometry_files,
    read_trajectory,
    sequence_files,
)
from pipeline.kitti.files import read_poses, read_times, read_tum_poses, write_poses, write_times, write_tum_poses


@pytest.fixture(scope="module")
def seq00(kitti_samples):
    odo = kitti_samples / "odometry"
    return (odo / "poses" / "00.txt", odo / "gpl3_evo" / "results" / "KITTI_00_ORB.txt",
            odo / "gpl3_evo" / "sequences" / "00" / "times.txt")


def test_orb_slam_00_as_tum_scores_as_the_kitti_file(seq00, tmp_path):
    gt, est, times = seq00
    t = read_times(times)
    tum = tmp_path / "00.tum"
    write_tum_poses(tum, t, read_poses(est).poses)
    kitti = evaluate_odometry_files(gt, est)[0]
    res, traj_gt, _ = evaluate_odometry_files(gt, tum, fmt="tum", times_path=times)
    assert type(traj_gt) is PoseTrajectory3D and traj_gt.num_poses == 4541
    np.testing.assert_array_equal(traj_gt.timestamps, t)
    assert len(res.segments) == len(kitti.segments) == 3283
    np.testing.assert_array_equal(res.segments.last_frame, kitti.segments.last_frame)  # positions are exact
    # the published devkit figures; the two agree to 2e-5 only because the file's rotations are orthonormal to
    # about 9 digits and a quaternion holds the orthonormal rotation (the exact agreement: test_eval_cli)
    assert res.t_rel_pct == pytest.approx(0.6997, rel=1e-4)
    assert res.r_rel_deg_per_100m == pytest.approx(0.2534, rel=1e-3)
    assert res.t_rel_pct == pytest.approx(kitti.t_rel_pct, rel=2e-5)
    assert res.r_rel_deg_per_100m == pytest.approx(kitti.r_rel_deg_per_100m, rel=2e-5)
    assert res.ape_rmse_m == pytest.approx(kitti.ape_rmse_m, rel=1e-9)


def test_tracked_frames_only_tum_equals_the_13_column_file(seq00, tmp_path):
    gt, est, times = seq00
    t = read_times(times)[:1500]
    est_poses = read_poses(est).poses[:1500]
    keep = np.setdiff1d(np.arange(1500), np.r_[200:260, 900:905])  # two stretches lost
    write_poses(tmp_path / "est13.txt", est_poses[keep], keep)
    write_tum_poses(tmp_path / "est.tum", t[keep] + 0.004, est_poses[keep])  # a clock 4 ms late: evo pairs it
    write_poses(tmp_path / "gt.txt", read_poses(gt).poses[:1500])
    write_times(tmp_path / "times.txt", t)
    by_index = evaluate_odometry_files(tmp_path / "gt.txt", tmp_path / "est13.txt")[0]
    by_time = evaluate_odometry_files(tmp_path / "gt.txt", tmp_path / "est.tum", fmt="tum",
                                      times_path=tmp_path / "times.txt")[0]
    np.testing.assert_array_equal(by_time.segments.first_frame, by_index.segments.first_frame)
    assert by_time.poses == keep.size and len(by_time.segments) == len(by_index.segments) > 100
    assert by_time.t_rel_pct == pytest.approx(by_index.t_rel_pct, rel=2e-5)
    # a TUM ground truth (same stamps) instead of KITTI + times.txt: the same pairing
    write_tum_poses(tmp_path / "gt.tum", t, read_poses(gt).poses[:1500])
    by_tum_gt = evaluate_odometry_files(tmp_path / "gt.tum", tmp_path / "est.tum", fmt="tum")[0]
    np.testing.assert_array_equal(by_tum_gt.segments.first_frame, by_index.segments.first_frame)


def test_tum_reader_is_evos_and_the_checks_name_the_file(tmp_path):
    p = tmp_path / "a.tum"
    p.write_text("# comment evo skips\n0.0 1 2 3 0 0 0 1\n0.1 1 2 4 0 0 0.7071067811865476 0.7071067811865476\n")
    traj, ids = read_trajectory(p, "tum")
    assert ids is None and type(traj) is PoseTrajectory3D and traj.name == str(p)  # evo's reader names it so
    np.testing.assert_allclose(traj.poses_se3[1][:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(read_tum_poses(p).poses, np.asarray(traj.poses_se3), atol=1e-12)
    trailing = tmp_path / "t.tum"
    trailing.write_text("0.0 1 2 3 0 0 0 1 \n")  # evo refuses trailing spaces; the checked values are used
    traj = read_trajectory(trailing, "tum")[0]
    assert traj.name == "t.tum"
    np.testing.assert_allclose(traj.positions_xyz, [[1, 2, 3]])
    cases = {"cols": ("0.0 1 2 3 0 0 1\n", "7 columns"), "nan": ("0.0 1 2 3 0 0 0 1\n0.1 1 2 nan 0 0 0 1\n",
                                                                "non-finite"),
             "back": ("0.2 1 2 3 0 0 0 1\n0.1 1 2 3 0 0 0 1\n", "timestamps must increase"),
             "zero": ("0.0 1 2 3 0 0 0 0\n", "zero quaternion")}
    for name, (text, problem) in cases.items():
        bad = tmp_path / f"{name}.tum"
        bad.write_text(text)
        with pytest.raises(DataError, match=problem) as e:
            read_trajectory(bad, "tum")
        assert e.value.path == str(bad)


def test_pairing_by_time_needs_timestamps(tmp_path):
    poses = np.tile(np.eye(4), (5, 1, 1))
    write_poses(tmp_path / "gt.txt", poses)
    write_tum_poses(tmp_path / "est.tum", 0.1 * np.arange(5), poses)
    with pytest.raises(DataError, match="--times") as e:
        evaluate_odometry_files(tmp_path / "gt.txt", tmp_path / "est.tum", fmt="tum", gt_fmt="kitti")
    assert e.value.path == str(tmp_path / "est.tum")
    write_times(tmp_path / "times.txt", 0.1 * np.arange(6))
    with pytest.raises(DataError, match="6 lines for 5 ground-truth poses") as e:
        evaluate_odometry_files(tmp_path / "gt.txt", tmp_path / "est.tum", fmt="tum", times_path=tmp_path / "times.txt")
    assert e.value.path == str(tmp_path / "times.txt")


def test_folders_pair_by_name_and_report_missing(tmp_path):
    gt_dir, est_dir, times_dir = tmp_path / "poses", tmp_path / "res", tmp_path / "sequences"
    poses = np.tile(np.eye(4), (30, 1, 1))
    poses[:, 2, 3] = np.arange(30.0)
    for name in ("00", "01", "02"):
        write_poses(gt_dir / f"{name}.txt", poses)
        write_times(times_dir / name / "times.txt", 0.1 * np.arange(30))
    write_tum_poses(est_dir / "00.tum", 0.1 * np.arange(30), poses)
    write_tum_poses(est_dir / "02.txt", 0.1 * np.arange(30), poses)  # a TUM estimate named as the devkit names it
    (est_dir / ".00.tum.tmp").write_text("a killed writer's temporary\n")
    files = sequence_files(gt_dir, est_dir, "tum", times_dir=times_dir)
    assert [(s.name, s.est and s.est.name, s.times and s.times.parent.name) for s in files] == [
        ("00", "00.tum", "00"), ("01", None, None), ("02", "02.txt", "02")]
    res, trajs = evaluate_odometry_dirs(gt_dir, est_dir, fmt="tum", times_dir=times_dir)
    assert list(res.sequences) == ["00", "02"] and res.missing == ("01",) and set(trajs) == {"00", "02"}
    assert res.segments == 0 and np.isnan(res.t_rel_pct)  # 29 m: no segment, never an invented number
    with pytest.raises(DataError, match="no times.txt for sequence 00") as e:
        evaluate_odometry_dirs(gt_dir, est_dir, fmt="tum", times_dir=tmp_path)
    assert e.value.path == str(tmp_path)
    with pytest.raises(DataError, match="results folder not found"):
        evaluate_odometry_dirs(gt_dir, tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match="no ground-truth pose files"):
        evaluate_odometry_dirs(tmp_path / "empty", est_dir)
