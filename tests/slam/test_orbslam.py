"""ORB-SLAM runs in child processes: pose conversion by hand, failures as results, RGB-D / stereo / mono."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest

from pipeline.errors import DataError
from pipeline.kitti.calib import read_odometry_calib
from pipeline.kitti.files import read_poses, read_times, read_tum_poses
from slam.orbslam import (
    Mode,
    SlamFrames,
    cam2_to_cam0,
    match_times,
    quaternion_to_matrix,
    run_orbslam,
    sequence_frames,
)
from slam.settings import settings_from_calib, write_settings

W, H = 1242, 375


@pytest.fixture(scope="module")
def settings_path(tmp_path_factory, real_calib):
    return write_settings(tmp_path_factory.mktemp("settings") / "kitti.yaml", settings_from_calib(real_calib, W, H))


# ----------------------------------------------------------------------------------------- pose maths
def test_cam2_to_cam0_by_hand(real_calib):
    """Camera 2 turns 90 deg about its own y axis (a yaw) without moving; camera 0, rigidly 6 cm to its
    right, swings round it. Numbers from P2 of calib/000001.txt:
    t = K^-1 p4 = ((44.85728 - 609.5593 * 2.745884e-3) / 721.5377, .., 2.745884e-3) = (0.059849, .., 0.002746);
    camera 0's centre is at +t in camera 2's frame, so after R it is at R t = (t_z, t_y, -t_x) in camera 2's
    world, i.e. R t - t = (t_z - t_x, 0, -t_x - t_z) in camera 0's world."""
    t_z = 2.745884e-03
    t_x = (44.85728 - 609.5593 * t_z) / 721.5377
    P2 = np.eye(4)
    P2[:3, :3] = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]  # rot_y(+90 deg)
    P0 = cam2_to_cam0(np.stack([np.eye(4), P2]), real_calib)
    np.testing.assert_allclose(P0[0], np.eye(4), atol=1e-12)        # the reference frame stays the origin
    np.testing.assert_allclose(P0[1, :3, :3], P2[:3, :3], atol=1e-12)  # the rig turns as one body
    np.testing.assert_allclose(P0[1, :3, 3], [t_z - t_x, 0.0, -t_x - t_z], atol=1e-9)
    np.testing.assert_allclose(P0[1, :3, 3], [-0.057103, 0.0, -0.062595], atol=1e-6)
    # a pure translation of the rig moves both cameras alike
    P2t = np.eye(4)
    P2t[:3, 3] = [1.0, -0.2, 3.0]
    np.testing.assert_allclose(cam2_to_cam0(P2t[None], real_calib)[0], P2t, atol=1e-12)


def test_quaternion_and_time_matching():
    s = np.sqrt(0.5)
    R = quaternion_to_matrix(np.array([[0.0, 0.0, s, s]]))[0]  # 90 deg about z
    np.testing.assert_allclose(R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    t = np.array([0.0, 0.1036, 0.2072])
    np.testing.assert_array_equal(match_times(t, np.array([0.2072004, 0.0, 0.15])), [2, 0, -1])


def test_contract_errors_and_times_file_errors(tmp_path, real_calib):
    # arrays and arguments a caller got wrong: ValueError (a traceback), raised before any child starts
    with pytest.raises(ValueError, match=r"\(N, 4, 4\)"):
        cam2_to_cam0(np.eye(4), real_calib)
    images = tuple(tmp_path / f"{i:06d}.png" for i in range(3))
    with pytest.raises(ValueError, match="3 images but 2 timestamps"):
        SlamFrames(np.array([0.0, 0.1]), images)
    frames = SlamFrames(np.array([0.0, 0.1, 0.2]), images)
    settings, voc = tmp_path / "s.yaml", tmp_path / "v.txt"
    settings.write_text("%YAML:1.0\n")
    voc.write_text("")
    with pytest.raises(ValueError, match="needs a second stream"):
        run_orbslam("rgbd", frames, settings, voc, tmp_path / "run", W, H)
    with pytest.raises(ValueError, match="max_lost_frac"):
        run_orbslam("mono", frames, settings, voc, tmp_path / "run", W, H, max_lost_frac=2.0)
    assert not (tmp_path / "run").exists()
    # timestamps that do not increase are the user's times.txt: DataError naming it
    seq = tmp_path / "seq"
    seq.mkdir()
    (seq / "times.txt").write_text("0.0\n0.1\n0.1\n")
    with pytest.raises(DataError, match="increase") as e:
        sequence_frames(seq, Mode.MONOCULAR)
    assert e.value.path == str(seq / "times.txt")


# ----------------------------------------------------------------------------------------- runs
def test_rgbd_tracks_and_trajectory_is_camera0(tmp_path, planar_root, planar_seq, settings_path, small_vocab):
    frames = sequence_frames(planar_seq, Mode.RGBD)
    run = run_orbslam("rgbd", frames, settings_path, small_vocab, tmp_path / "run", W, H, timeout_s=120)
    assert not run.failed, run.reason
    assert run.tracked_frac == 1.0 and run.ok.all() and run.mean_map_points > 300 and run.fps > 0
    assert np.isfinite(run.track_time_s).all()
    assert "ORB-SLAM3" in run.log_path.read_text()  # the child's stdout went to the log
    calib = read_odometry_calib(planar_seq / "calib.txt")
    gt = read_poses(planar_root / "poses" / "00.txt").poses
    ids, poses = run.trajectory_cam0(calib)
    assert list(ids) == list(range(len(frames)))
    # 1.1 m of sideways drive, estimated to within 2 cm in the camera-0 frame of the ground truth
    assert np.abs(poses[:, :3, 3] - gt[ids, :3, 3]).max() < 0.02
    times = read_times(planar_seq / "times.txt")
    files = run.write_trajectory(tmp_path / "run_0.txt", calib, times, anchor=gt[ids[0]])
    assert files.held_frames.size == 0  # every frame tracked: the KITTI file is the trajectory itself
    back = read_poses(files.kitti)
    np.testing.assert_allclose(back.poses, gt[ids[0]] @ np.linalg.inv(poses[0]) @ poses, atol=1e-9)
    tum = read_tum_poses(files.tum)
    np.testing.assert_array_equal(tum.times_s, times[ids])
    np.testing.assert_allclose(tum.poses, back.poses, atol=1e-9)
    # a real ORB-SLAM trajectory as `run slam` writes it: evo's own CLI reads both files as they are
    from pipeline.kitti.files import write_tum_poses

    write_tum_poses(tmp_path / "gt.tum", times, gt)
    (tmp_path / "home").mkdir()
    ape_kitti = _rmse(_evo("evo_ape", "kitti", str(planar_root / "poses" / "00.txt"), str(files.kitti),
                           home=tmp_path / "home"))
    ape_tum = _rmse(_evo("evo_ape", "tum", str(tmp_path / "gt.tum"), str(files.tum), home=tmp_path / "home"))
    assert ape_kitti == pytest.approx(ape_tum, abs=2e-6) and 0 < ape_tum < 0.02


def test_broken_settings_key_fails_and_next_run_proceeds(tmp_path, planar_seq, settings_path, small_vocab):
    text = settings_path.read_text()
    broken = tmp_path / "broken.yaml"
    broken.write_text(text.replace("Camera.fps: 10\n", "Camera.fps: 10.0\n"))  # an int key written as a real
    frames = sequence_frames(planar_seq, Mode.RGBD).head(4)
    bad = run_orbslam("rgbd", frames, broken, small_vocab, tmp_path / "bad", W, H, timeout_s=120)
    assert bad.failed and bad.returncode == 255 and "exit(-1)" in bad.reason
    assert "Camera.fps parameter must be an integer" in bad.log_path.read_text()
    assert (bad.states == -9).all() and bad.traj_frames.size == 0
    good = run_orbslam("rgbd", frames, settings_path, small_vocab, tmp_path / "good", W, H, timeout_s=120)
    assert not good.failed and good.ok.all()


def test_no_depth_never_initialises(tmp_path, planar_seq, settings_path, small_vocab):
    from slam.sequence import export_rgbd_sequence

    seq = export_rgbd_sequence(planar_seq, tmp_path / "empty", lambda i: np.zeros((H, W), np.float32), frames=range(4))
    frames = sequence_frames(seq.root, Mode.RGBD, frames=seq.frame_ids)
    run = run_orbslam("rgbd", frames, settings_path, small_vocab, tmp_path / "run", W, H, timeout_s=120)
    assert run.failed and run.reason == "never initialised"
    assert run.returncode == 0 and run.mean_map_points == 0.0
    # ORB-SLAM3 itself says OK on the first frame, with a map of 0 points, then loses it
    assert run.ok[0] and not run.tracked.any()


@pytest.mark.slow
def test_stereo_and_mono(tmp_path, planar_seq, settings_path, small_vocab):
    stereo = run_orbslam("stereo", sequence_frames(planar_seq, "stereo").head(6), settings_path, small_vocab,
                         tmp_path / "stereo", W, H, timeout_s=120)
    assert not stereo.failed, stereo.reason
    assert stereo.ok.all() and stereo.map_points.min() > 200
    # the stereo map is metric: 0.5 m of drive in 5 frames
    assert np.linalg.norm(stereo.traj_cam2[-1, :3, 3]) == pytest.approx(0.51, abs=0.05)
    mono = run_orbslam("mono", sequence_frames(planar_seq, "mono"), settings_path, small_vocab,
                       tmp_path / "mono", W, H, timeout_s=120, max_lost_frac=0.0)
    # monocular needs a few frames (parallax) to initialise: tracked from then on, but strictly more than
    # 0 % of the frames are lost, so with max_lost_frac 0 the run counts as a failure
    assert mono.returncode == 0 and mono.initialised and not mono.ok[0]
    assert mono.failed and mono.reason.startswith("lost")


def test_crash_and_timeout_are_results(tmp_path, planar_seq, settings_path, small_vocab):
    crasher = tmp_path / "crash.sh"
    crasher.write_text("#!/bin/sh\necho about to crash\nkill -SEGV $$\n")
    crasher.chmod(crasher.stat().st_mode | stat.S_IXUSR)
    frames = sequence_frames(planar_seq, Mode.RGBD).head(3)
    run = run_orbslam("rgbd", frames, settings_path, small_vocab, tmp_path / "c", W, H, python=str(crasher))
    assert run.failed and run.reason == "crashed (SIGSEGV)" and run.returncode == -11
    assert "about to crash" in run.log_path.read_text()
    slow = tmp_path / "slow.sh"
    slow.write_text("#!/bin/sh\nexec sleep 30\n")
    slow.chmod(slow.stat().st_mode | stat.S_IXUSR)
    run = run_orbslam("rgbd", frames, settings_path, small_vocab, tmp_path / "t", W, H, python=str(slow),
                      timeout_s=0.5)
    assert run.failed and run.reason.startswith("timed out") and run.returncode is None


def test_bad_input_raises_before_any_run(tmp_path, planar_seq, settings_path, small_vocab):
    frames = sequence_frames(planar_seq, Mode.RGBD).head(3)
    with pytest.raises(DataError, match="1242x375, the ORB-SLAM settings say 1216x352"):
        run_orbslam("rgbd", frames, settings_path, small_vocab, tmp_path / "a", 1216, 352)
    gone = sequence_frames(planar_seq, Mode.RGBD, depth_dir=tmp_path / "nodepth").head(3)
    with pytest.raises(DataError, match="3 of 3 frames missing"):
        run_orbslam("rgbd", gone, settings_path, small_vocab, tmp_path / "b", W, H)
    with pytest.raises(DataError, match="vocabulary"):
        run_orbslam("rgbd", frames, settings_path, tmp_path / "ORBvoc.txt", tmp_path / "c", W, H)
    assert not os.path.exists(tmp_path / "a")


def test_undecodable_image_in_the_child_is_a_data_error(tmp_path, planar_seq, settings_path, small_vocab):
    import shutil

    seq = tmp_path / "seq"
    shutil.copytree(planar_seq, seq)
    png = seq / "image_2" / "000002.png"
    png.write_bytes(png.read_bytes()[:200])  # a valid header, a truncated body
    frames = sequence_frames(seq, Mode.RGBD).head(4)
    with pytest.raises(DataError, match="cannot decode") as e:
        run_orbslam("rgbd", frames, settings_path, small_vocab, tmp_path / "run", W, H, timeout_s=120)
    assert e.value.path == str(png.resolve())


def test_run_many_writes_anchored_trajectories(tmp_path, planar_root, planar_seq, settings_path, small_vocab):
    from slam.orbslam import failure_count, run_many

    calib = read_odometry_calib(planar_seq / "calib.txt")
    gt = read_poses(planar_root / "poses" / "00.txt").poses
    frames = sequence_frames(planar_seq, Mode.RGBD, frames=range(3, 8))
    # Paced at the sequence's rate, as `run slam` feeds frames: fed unpaced on a busy machine, ORB-SLAM may shut
    # down before local mapping has caught up and lose frames (seen with both cores saturated).
    runs = run_many("rgbd", frames, settings_path, small_vocab, tmp_path / "rgbd", 2, calib=calib,
                    anchor_poses=gt, width=W, height=H, timeout_s=120, pace=True,
                    seq_times_s=read_times(planar_seq / "times.txt"))
    assert failure_count(runs) == 0
    times = read_times(planar_seq / "times.txt")
    for k in range(2):
        back = read_poses(tmp_path / "rgbd" / f"run_{k}.txt")  # 12 columns: one row per input frame, 3..7
        assert back.poses.shape[0] == 5
        np.testing.assert_allclose(back.poses[0], gt[3], atol=1e-9)   # the map starts at frame 3
        assert np.abs(back.poses[:, :3, 3] - gt[3:8, :3, 3]).max() < 0.02
        tum = read_tum_poses(tmp_path / "rgbd" / f"run_{k}.tum")  # the frames, by their times.txt stamps
        np.testing.assert_array_equal(tum.times_s, times[3:8])
        np.testing.assert_allclose(tum.poses, back.poses, atol=1e-9)


# ----------------------------------------------------------------------------------------- trajectory files
def test_hold_lost_poses_by_hand():
    from slam.orbslam import hold_lost_poses

    poses = np.tile(np.eye(4), (3, 1, 1))
    poses[:, 0, 3] = [2.0, 3.0, 6.0]  # x = the frame each pose belongs to
    filled, held = hold_lost_poses(np.arange(8), np.array([2, 3, 6]), poses)
    np.testing.assert_array_equal(filled[:, 0, 3], [2, 2, 2, 3, 3, 3, 6, 6])
    np.testing.assert_array_equal(np.nonzero(held)[0], [0, 1, 4, 5, 7])
    with pytest.raises(ValueError, match="increasing"):
        hold_lost_poses(np.arange(8), np.array([3, 2, 6]), poses)
    with pytest.raises(ValueError, match="M >= 1"):
        hold_lost_poses(np.arange(8), np.zeros(0, np.int64), np.zeros((0, 4, 4)))


def _evo(tool: str, *args: str, home) -> str:
    """Run evo's own command-line tool; returns its stdout (exit code 0 asserted)."""
    import subprocess
    import sys
    from pathlib import Path

    exe = Path(sys.executable).with_name(tool)
    cmd = [str(exe)] if exe.is_file() else [sys.executable, "-c", f"from evo.cli.entry_points import {tool[4:]} as m; m()"]
    env = {**os.environ, "HOME": str(home), "MPLBACKEND": "Agg"}  # evo writes its settings under $HOME/.evo
    done = subprocess.run(cmd + list(args), capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout


def _rmse(evo_out: str) -> float:
    return float(next(line.split()[1] for line in evo_out.splitlines() if line.split()[:1] == ["rmse"]))


def test_run_trajectory_files_are_read_by_evos_cli(tmp_path, real_calib):
    """The writer ``run slam`` uses (SlamRun.write_trajectory, through run_many) on a run that starts at frame 2
    and loses frames 7 and 8: ``evo_ape kitti GT run_0.txt`` and ``evo_ape tum GT.tum run_0.tum`` read the files
    as they are; the TUM file holds exactly the tracked poses, the KITTI one every frame."""
    from pipeline.kitti.files import write_poses, write_times, write_tum_poses
    from slam.orbslam import SlamRun

    n = 14
    a = 0.05 * np.arange(n)
    gt = np.tile(np.eye(4), (n, 1, 1))
    gt[:, 0, 0], gt[:, 0, 2], gt[:, 2, 0], gt[:, 2, 2] = np.cos(a), np.sin(a), -np.sin(a), np.cos(a)
    gt[:, 0, 3], gt[:, 2, 3] = 0.02 * np.arange(n) ** 2, 1.1 * np.arange(n)
    times = 0.1036 * np.arange(n) + 0.3
    tracked = np.array([2, 3, 4, 5, 6, 9, 10, 11, 12, 13])
    T = real_calib.T_cam_rect(2)
    cam2 = T @ (np.linalg.inv(gt[2]) @ gt[tracked]) @ np.linalg.inv(T)  # ORB-SLAM's world: camera 2 at frame 2
    empty = np.zeros(n)
    run = SlamRun(Mode.RGBD, False, None, 0, np.arange(n), empty.astype(np.int16), empty > 0, empty.astype(np.int32),
                  empty, np.full((n, 4, 4), np.nan), tracked, cam2, tmp_path / "orbslam.log", 1.0)
    files = run.write_trajectory(tmp_path / "run_0.txt", real_calib, times, anchor=gt[2])

    rows = [line.split() for line in files.kitti.read_text().splitlines()]
    assert len(rows) == n and {len(r) for r in rows} == {12}  # KITTI: 12 columns, one row per frame
    kitti = read_poses(files.kitti).poses
    np.testing.assert_allclose(kitti[tracked], gt[tracked], atol=1e-9)
    for lost, holds in ((0, 2), (1, 2), (7, 6), (8, 6)):  # before the first: the first; a gap: the last tracked
        np.testing.assert_allclose(kitti[lost], gt[holds], atol=1e-9)
    np.testing.assert_array_equal(files.held_frames, [0, 1, 7, 8])
    text = files.tum.read_text()
    assert "4 frames not tracked" in text and ": 0 1 7 8" in text  # flagged in the header evo skips
    data = [line.split() for line in text.splitlines() if not line.startswith("#")]
    assert len(data) == tracked.size and {len(r) for r in data} == {8}
    tum = read_tum_poses(files.tum)
    np.testing.assert_array_equal(tum.times_s, times[tracked])
    np.testing.assert_allclose(tum.poses, gt[tracked], atol=1e-9)

    write_poses(tmp_path / "gt.txt", gt)
    write_tum_poses(tmp_path / "gt.tum", times, gt)
    write_times(tmp_path / "times.txt", times)
    home = tmp_path / "home"
    home.mkdir()
    out_kitti = _evo("evo_ape", "kitti", str(tmp_path / "gt.txt"), str(files.kitti), home=home)
    out_tum = _evo("evo_ape", "tum", str(tmp_path / "gt.tum"), str(files.tum), home=home)
    _evo("evo_traj", "tum", str(files.tum), home=home)
    assert _rmse(out_tum) < 1e-6  # the tracked poses are the ground truth's
    held = np.linalg.norm(gt[[0, 1, 7, 8], :3, 3] - gt[[2, 2, 6, 6], :3, 3], axis=1)
    assert _rmse(out_kitti) == pytest.approx(np.sqrt((held ** 2).sum() / n), abs=1e-5)  # only the held rows err
