"""KITTI odometry t_rel / r_rel on evo trajectories: the published ORB-SLAM check, hand-derived trajectories,
alignment and APE through evo, frame-skipping estimates, evo's time association and the devkit's pooling over
sequences."""

from __future__ import annotations

import math

import numpy as np
import pytest
from evo.core.trajectory import PosePath3D, PoseTrajectory3D

from pipeline.errors import DataError
from pipeline.eval.odometry import (
    LENGTHS_M,
    associate_by_time,
    evaluate_odometry,
    pool_sequences,
    segment_errors,
    trajectory_distances,
)
from pipeline.eval.odometry_files import evaluate_odometry_files, read_trajectory
from pipeline.kitti.files import read_poses, write_poses


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def straight_line(n, step_m=1.0):
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 2, 3] = np.arange(n) * step_m
    return poses


def path(poses):
    return PosePath3D(poses_se3=list(poses))


@pytest.fixture(scope="module")
def seq00(kitti_samples):
    odo = kitti_samples / "odometry"
    return odo / "poses" / "00.txt", odo / "gpl3_evo" / "results" / "KITTI_00_ORB.txt"


def test_orb_slam_on_sequence_00_matches_the_devkit(seq00):
    gt, est = seq00
    res, traj_gt, traj_est = evaluate_odometry_files(gt, est)
    assert res.t_rel_pct == pytest.approx(0.6997, rel=1e-3)
    assert res.r_rel_deg_per_100m == pytest.approx(0.2534, rel=1e-3)
    assert (round(res.t_rel_pct, 4), round(res.r_rel_deg_per_100m, 4)) == (0.6997, 0.2534)  # float32 as the devkit
    # pooled over all segments, not a mean of the per-length means
    seg = res.segments
    assert len(seg) == sum(v.segments for v in res.per_length.values())
    pooled = sum(v.t_rel_pct * v.segments for v in res.per_length.values()) / len(seg)
    assert res.t_rel_pct == pytest.approx(pooled, rel=1e-12)
    assert abs(res.t_rel_pct - np.mean([v.t_rel_pct for v in res.per_length.values()])) > 1e-3
    assert traj_gt.num_poses == traj_est.num_poses == 4541
    assert res.ape_rmse_m > 1.0  # unaligned ORB-SLAM drift on 00 is metres
    # an SE(3) alignment moves the trajectory but cannot change relative errors; it lowers the APE
    res_se3 = evaluate_odometry_files(gt, est, "se3")[0]
    assert res_se3.t_rel_pct == pytest.approx(res.t_rel_pct, rel=1e-9)
    assert res_se3.ape_rmse_m < res.ape_rmse_m


def test_scale_error_gives_the_chord_over_length_identity(seq00):
    gt = read_poses(seq00[0]).poses
    for s in (1.02, 0.98):
        est = gt.copy()
        est[:, :3, 3] *= s
        seg = segment_errors(gt, est)
        chord = np.linalg.norm(gt[seg.last_frame, :3, 3] - gt[seg.first_frame, :3, 3], axis=1)
        # E = (I, (1 - s) R_l^-1 (t_l - t_f)): t_err = |1 - s| * chord / length, no rotation error
        # (to 1e-6: the file's rotations are orthonormal to about 9 digits only)
        np.testing.assert_allclose(seg.t_err, 0.02 * chord / seg.length_m, rtol=1e-6)
        np.testing.assert_allclose(seg.r_err, 0.0, atol=1e-9)
        assert seg.t_err.mean() * 100 == pytest.approx(1.2332, abs=1e-4)


def test_scale_error_on_a_straight_line_by_hand():
    # 1 m per frame along z: a segment of nominal length L from frame f ends at frame f + L + 1 (first frame
    # strictly beyond f + L), so |t| = L + 1 and t_err = 0.02 (L + 1) / L.
    n = 1000
    gt = straight_line(n)
    est = gt.copy()
    est[:, :3, 3] *= 1.02
    res = evaluate_odometry(path(gt), path(est))
    want, count = [], 0
    for L in LENGTHS_M:
        k = len([f for f in range(0, n, 10) if f + L + 1 <= n - 1])
        want += [0.02 * (L + 1) / L] * k
        assert res.per_length[L].segments == k
        count += k
    assert len(res.segments) == count
    assert res.t_rel_pct == pytest.approx(100 * np.mean(want), rel=1e-6)  # float32 per segment, as the devkit
    assert res.r_rel_deg_per_100m == pytest.approx(0.0, abs=1e-9)
    # Umeyama cannot align a straight line (rank-1 covariance): a one-line error, not a crash
    with pytest.raises(DataError, match="alignment"):
        evaluate_odometry(path(gt), path(est), align="sim3")


def test_sim3_alignment_removes_a_scale_error(seq00):
    gt = read_poses(seq00[0]).poses[:1500]
    est = gt.copy()
    est[:, :3, 3] *= 1.02
    res = evaluate_odometry(path(gt), path(est), align="sim3")
    assert res.scale == pytest.approx(1 / 1.02, rel=1e-9)
    assert res.t_rel_pct == pytest.approx(0.0, abs=1e-6)
    assert res.ape_rmse_m == pytest.approx(0.0, abs=1e-6)
    assert evaluate_odometry(path(gt), path(est)).t_rel_pct > 1.0


def test_heading_drift_on_a_straight_line_by_hand():
    # estimate yaws by w rad per frame (positions exact): the rotation error of a segment from f to f + L + 1
    # is w (L + 1), so r_err = w (L + 1) / L
    n, w = 800, 1e-4
    gt = straight_line(n)
    est = gt.copy()
    for i in range(n):
        est[i, :3, :3] = ry(w * i)
    res = evaluate_odometry(path(gt), path(est))
    want = []
    for L in LENGTHS_M:
        want += [w * (L + 1) / L] * len([f for f in range(0, n, 10) if f + L + 1 <= n - 1])
    # 1e-4: the devkit takes acos in float32, whose resolution near an angle of 0.01 rad is about 1e-5 rad
    assert res.r_rel_deg_per_100m == pytest.approx(math.degrees(np.mean(want)) * 100, rel=1e-4)
    assert res.per_length[800].segments == 0
    assert res.as_report()["per_length"]["800"] == {"t_rel_pct": None, "r_rel_deg_per_100m": None, "segments": 0}


def test_distances_accumulate_in_float32_like_the_devkit():
    p = np.zeros((4, 3))
    p[:, 0] = [0.0, 0.1, 0.2, 0.3]
    d = trajectory_distances(p)
    assert d.dtype == np.float32
    assert d[3] == np.float32(np.float32(np.float32(0.1) + np.float32(0.1)) + np.float32(0.1))


def test_inputs_are_not_modified_and_apes():
    gt = straight_line(300)
    gt[:, 0, 3] = 0.001 * np.arange(300) ** 2 / 300  # a gentle curve: Umeyama needs non-collinear points
    est = gt.copy()
    est[:, 0, 3] += 1.0  # constant 1 m offset: APE 1 unaligned, 0 after SE(3)
    t_gt, t_est = path(gt), path(est)
    res = evaluate_odometry(t_gt, t_est, align="none")
    assert res.ape_rmse_m == pytest.approx(1.0)
    assert evaluate_odometry(t_gt, t_est, align="se3").ape_rmse_m == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_array_equal(np.array(t_est.poses_se3), est)


def test_frame_skipping_estimate_scores_only_segments_it_covers(seq00, tmp_path):
    gt_path, est_path = seq00
    gt = read_poses(gt_path).poses
    est = read_poses(est_path).poses
    keep = np.arange(3, 3000)  # frames 3..2999, written with a leading frame index (13 columns)
    write_poses(tmp_path / "est13.txt", est[keep], keep)
    traj, ids = read_trajectory(tmp_path / "est13.txt")
    np.testing.assert_array_equal(ids, keep)
    res = evaluate_odometry_files(gt_path, tmp_path / "est13.txt")[0]
    full = segment_errors(gt, est)
    covered = np.isin(full.first_frame, keep) & np.isin(full.last_frame, keep)
    assert len(res.segments) == int(covered.sum()) > 0
    assert res.t_rel_pct == pytest.approx(100 * full.t_err[covered].mean(), rel=1e-12)
    assert res.r_rel_deg_per_100m == pytest.approx(np.degrees(full.r_err[covered].mean()) * 100, rel=1e-12)


def test_reader_uses_evo_and_accepts_trailing_spaces(tmp_path, seq00):
    traj, ids = read_trajectory(seq00[0])
    assert ids is None and traj.num_poses == 4541 and type(traj) is PosePath3D
    p = tmp_path / "trailing.txt"
    p.write_text("1 0 0 0 0 1 0 0 0 0 1 0 \n1 0 0 0 0 1 0 0 0 0 1 2.5 \n")
    traj, ids = read_trajectory(p)
    assert ids is None
    np.testing.assert_allclose(traj.positions_xyz[1], [0, 0, 2.5])


def test_bad_inputs(tmp_path, seq00):
    gt_path, _ = seq00
    short = tmp_path / "short.txt"
    write_poses(short, straight_line(10))
    with pytest.raises(DataError) as e:
        evaluate_odometry_files(gt_path, short)
    assert e.value.path == str(short) and "10 estimated poses" in e.value.message
    beyond = tmp_path / "beyond.txt"
    write_poses(beyond, straight_line(2), frame_ids=np.array([0, 10**6]))
    with pytest.raises(DataError, match="within") as e:
        evaluate_odometry_files(gt_path, beyond)
    assert e.value.path == str(beyond)
    bad = tmp_path / "nan.txt"
    bad.write_text("1 0 0 0 0 1 0 0 0 0 1 nan\n")
    with pytest.raises(DataError, match="non-finite") as e:
        read_trajectory(bad)
    assert e.value.path == str(bad)
    # degenerate data is the data's fault (DataError); a wrong argument or array is the caller's (ValueError)
    with pytest.raises(DataError, match="at least 3 poses"):
        evaluate_odometry(path(straight_line(2)), path(straight_line(2)), align="se3")
    with pytest.raises(ValueError, match="alignment"):
        evaluate_odometry(path(straight_line(5)), path(straight_line(5)), align="sim2")
    with pytest.raises(ValueError, match=r"\(N, 4, 4\)"):
        segment_errors(straight_line(5)[:, :3], straight_line(5))
    with pytest.raises(ValueError, match="estimated poses"):
        segment_errors(straight_line(5), straight_line(4))
    with pytest.raises(ValueError, match="increasing"):
        segment_errors(straight_line(5), straight_line(2), est_frames=np.array([3, 1]))
    nan = straight_line(5)
    nan[2, 0, 3] = np.nan
    with pytest.raises(DataError, match="non-finite"):
        segment_errors(straight_line(5), nan)


# ----------------------------------------------------------------------------------------- timestamps
def timed(poses, stamps):
    return PoseTrajectory3D(poses_se3=list(poses), timestamps=np.asarray(stamps, dtype=np.float64))


def test_association_ties_each_estimated_pose_to_its_ground_truth_frame():
    n = 20
    gt = straight_line(n)
    stamps = 0.1 * np.arange(n)
    keep = np.array([0, 1, 2, 5, 6, 13, 19])  # lost frames 3, 4, 7..12, 14..18
    est = gt[keep].copy()
    est[:, 0, 3] = keep  # x = frame index: shows which pose went where
    jitter = np.array([0.004, -0.009, 0.0, 0.009, -0.003, 0.002, -0.0099])  # within evo's 0.01 s
    path_est, frames = associate_by_time(timed(gt, stamps), timed(est, stamps[keep] + jitter))
    np.testing.assert_array_equal(frames, keep)
    np.testing.assert_array_equal(path_est.positions_xyz[:, 0], keep)
    # evo's offset is added to the estimate's stamps: a clock 5 s ahead associates with offset -5
    _, frames = associate_by_time(timed(gt, stamps), timed(est, stamps[keep] + 5.0), offset_s=-5.0)
    np.testing.assert_array_equal(frames, keep)
    with pytest.raises(DataError, match="no estimated pose associates"):
        associate_by_time(timed(gt, stamps), timed(est, stamps[keep] + 5.0))
    # beyond max_diff a pose is dropped, as evo drops it
    late = stamps[keep].copy()
    late[3] += 0.02
    _, frames = associate_by_time(timed(gt, stamps), timed(est, late))
    np.testing.assert_array_equal(frames, np.delete(keep, 3))
    # two estimated poses within max_diff of one frame: refused, not silently doubled
    with pytest.raises(DataError, match="frame 1"):
        associate_by_time(timed(gt, stamps), timed(gt[:2], [0.1 - 0.004, 0.1 + 0.004]))
    with pytest.raises(ValueError, match="timestamps"):
        associate_by_time(path(gt), timed(est, stamps[keep]))


def test_timed_frame_skipping_estimate_equals_the_frame_index_one():
    n = 700
    gt = straight_line(n)
    gt[:, 0, 3] = 0.0005 * np.arange(n) ** 1.5
    est = gt.copy()
    est[:, :3, 3] *= 1.02
    for i in range(n):
        est[i, :3, :3] = ry(2e-5 * i)
    keep = np.setdiff1d(np.arange(n), np.r_[40:47, 300:333])
    stamps = 0.1 * np.arange(n) + 3.0
    path_est, frames = associate_by_time(timed(gt, stamps), timed(est[keep], stamps[keep]))
    by_time = evaluate_odometry(timed(gt, stamps), path_est, est_frames=frames)
    by_index = evaluate_odometry(path(gt), path(est[keep]), est_frames=keep)
    assert len(by_time.segments) == len(by_index.segments) > 100
    assert by_time.t_rel_pct == by_index.t_rel_pct and by_time.r_rel_deg_per_100m == by_index.r_rel_deg_per_100m


# ----------------------------------------------------------------------------------------- sequences
def test_pooling_over_sequences_weighs_by_segments_as_the_devkit():
    # straight lines with scale errors: every segment of length L has t_err = s (L + 1) / L (see above)
    def seq(n, s):
        gt = straight_line(n)
        est = gt.copy()
        est[:, :3, 3] *= 1 + s
        return evaluate_odometry(path(gt), path(est))

    a, b = seq(400, 0.02), seq(1000, 0.05)
    want = []
    for n, s in ((400, 0.02), (1000, 0.05)):
        for L in LENGTHS_M:
            want += [s * (L + 1) / L] * len([f for f in range(0, n, 10) if f + L + 1 <= n - 1])
    total = pool_sequences({"07": a, "03": b}, missing=["05"])
    assert total.segments == len(want) == len(a.segments) + len(b.segments)
    assert total.t_rel_pct == pytest.approx(100 * np.mean(want), rel=1e-6)
    assert abs(total.t_rel_pct - (a.t_rel_pct + b.t_rel_pct) / 2) > 0.1  # not the mean of the sequences' means
    assert total.r_rel_deg_per_100m == pytest.approx(0.0, abs=1e-9)
    rep = total.as_report()
    assert list(rep["sequences"]) == ["07", "03"] and rep["missing"] == ["05"]
    assert rep["sequences"]["03"]["segments"] == len(b.segments) and rep["total"]["sequences"] == 2
    empty = pool_sequences({}, missing=["00"])
    assert empty.segments == 0 and empty.as_report()["total"]["t_rel_pct"] is None
