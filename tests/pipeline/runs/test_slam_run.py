"""``pipeline run slam`` end to end on a small textured-wall world in KITTI's odometry layout (with Velodyne
scans made from the exact depth), through ``pipeline.cli.main``: depth exports, runs, scoring, tables,
failures as '-', caching, the default vocabulary and one-line errors for bad input."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipeline.cli import main
from pipeline.completion.pseudo_depth import pseudo_depth
from pipeline.kitti.calib import Calib, read_object_calib, read_odometry_calib
from pipeline.kitti.files import read_depth_png, read_image, read_poses, read_times, read_tum_poses, write_velodyne
from pipeline.kitti.geometry import image_to_rect, rect_to_velo

W, H = 621, 188  # half KITTI's size: four times less work for every stage
N = 12
ROWS = range(50, H, 3)   # the "LiDAR" samples every 3rd pixel of every 3rd row below row 50
COLS = range(0, W, 3)
ENTRY_KEYS = {"runs", "failures", "t_rel_pct", "r_rel_deg_per_100m", "tracked_frac", "matched_points", "fps"}


@pytest.fixture(scope="module")
def world(tmp_path_factory, kitti_samples: Path) -> dict:
    """``sequences/00`` (12 frames of 621 x 188 from KITTI's rig at half resolution, a wall 8 m ahead painted
    with a real KITTI image, 0.1 m a frame of
    sideways drive on a gentle arc towards the wall), ``poses/00.txt``, Velodyne scans sampling the exact camera-2 depth on a grid, a k 4 L 3
    vocabulary and a DenseLiDAR checkpoint whose zero residual head predicts the pseudo depth exactly."""
    import torch

    from pipeline.completion.model import DCU
    from pipeline.torchutil import save_checkpoint
    from slam.planar import lateral_trajectory, wall_scene, write_planar_sequence
    from slam.vocabulary import build_vocabulary_from_images, write_vocabulary

    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("slam_world")
    full = read_object_calib(kitti_samples / "object/training/calib/000001.txt")
    half = np.diag([0.5, 0.5, 1.0])
    calib = Calib(P=tuple(half @ P for P in full.P), R0_rect=full.R0_rect, Tr_velo_to_cam=full.Tr_velo_to_cam)
    texture = cv2.resize(read_image(kitti_samples / "object/training/image_2/000001.png"), (W, H),
                         interpolation=cv2.INTER_AREA)
    poses = lateral_trajectory(N)
    poses[:, 2, 3] += 0.005 * np.arange(N) ** 2  # an arc, not a line: a Sim(3) alignment needs that
    seq = write_planar_sequence(root, "00", wall_scene(texture, calib), calib, poses, W, H)
    odo = read_odometry_calib(seq / "calib.txt")
    v, u = np.meshgrid(np.array(ROWS), np.array(COLS), indexing="ij")
    for i in range(N):
        z = read_depth_png(seq / "depth_2" / f"{i:06d}.png")[v, u]
        assert (z > 0).all()  # the wall fills the view
        pts = rect_to_velo(image_to_rect(u, v, z, odo.P[2]), odo)
        write_velodyne(seq / "velodyne" / f"{i:06d}.bin",
                       np.hstack([pts, np.full((pts.shape[0], 1), 0.5)]).astype(np.float32))
    (root / "SYNTHETIC.md").write_text("a textured-wall test world\n")
    images = sorted((kitti_samples / "object/training/image_2").glob("*.png"))
    voc = write_vocabulary(root / "voc_k4_L3.txt", build_vocabulary_from_images(images, k=4, levels=3, seed=0))
    model = DCU(width=0.05)
    weights = root / "zero_residual.pt"
    save_checkpoint(weights, model, {**model.hparams, "rectification": True, "rectify_threshold_m": 1.0})
    return {"root": root, "seq": seq, "voc": voc, "weights": weights}


@pytest.fixture(autouse=True)
def _restore_log_handlers():
    """The command adds a file and a stderr handler to the ``pipeline`` logger; drop them after each test so
    that no later test writes to an earlier test's captured stream."""
    import logging

    logger = logging.getLogger("pipeline")
    before = list(logger.handlers)
    yield
    for h in logger.handlers[:]:
        if h not in before:
            logger.removeHandler(h)
            h.close()


def slam_args(world: dict, out: Path, *extra: str, vocabulary: bool = True) -> list[str]:
    args = ["run", "slam", "--seq", "00", "--data", str(world["root"]), "--out", str(out),
            "--weights", str(world["weights"]), "--set", "slam.pace=false", *extra]
    return args + (["--vocabulary", str(world["voc"])] if vocabulary else [])


def one_error_line(capsys) -> str:
    err = [line for line in capsys.readouterr().err.strip().splitlines() if not line.startswith("[pipeline]")]
    assert len(err) == 1, err
    return err[0]


# ----------------------------------------------------------------------------------------- end to end
@pytest.mark.slow
def test_every_mode_end_to_end(world, tmp_path, capsys):
    out = tmp_path / "res"
    assert main(slam_args(world, out, "--runs", "2", "--set", "slam.max_lost_frac=0.5")) == 0
    seq_out = out / "slam" / "00"
    summary = json.loads((seq_out / "summary.json").read_text())
    assert set(summary) == {"seq", "data", "modes"} and summary["seq"] == "00"
    assert summary["data"].startswith("synthetic world at")
    assert list(summary["modes"]) == ["mono", "stereo", "rgbd_sparse", "rgbd_dense", "rgbd_dense_pp"]
    for entry in summary["modes"].values():
        assert set(entry) == ENTRY_KEYS and entry["runs"] == 2
        assert set(entry["t_rel_pct"]) == {"mean", "std"} == set(entry["r_rel_deg_per_100m"])
        # 1.1 m of drive holds no 100 m segment: the devkit's errors are undefined, never invented
        assert entry["t_rel_pct"]["mean"] is None
    dense = summary["modes"]["rgbd_dense"]
    assert dense["failures"] == 0 and dense["tracked_frac"] == 1.0 and dense["matched_points"] > 300
    assert dense["fps"] > 0

    runs = json.loads((seq_out / "runs.json").read_text())
    gt = read_poses(world["root"] / "poses" / "00.txt").poses
    for k, rec in enumerate(runs["modes"]["rgbd_dense"]):
        assert not rec["failed"] and rec["ape_rmse_m"] < 0.02 and rec["scale"] == 1.0
        assert rec["trajectory"] == str(seq_out / "rgbd_dense" / f"run_{k}.tum")  # the scored file
        kitti = seq_out / "rgbd_dense" / f"run_{k}.txt"
        assert {len(line.split()) for line in kitti.read_text().splitlines()} == {12}  # as evo_ape kitti wants
        traj = read_poses(kitti)
        assert traj.poses.shape[0] == N  # one row per frame
        np.testing.assert_allclose(traj.poses[0], gt[0], atol=1e-9)  # anchored at the ground truth
        assert np.abs(traj.poses[:, :3, 3] - gt[:N, :3, 3]).max() < 0.05  # camera 0, metres, over 1.4 m
        tum = read_tum_poses(kitti.with_suffix(".tum"))
        np.testing.assert_array_equal(tum.times_s, read_times(world["seq"] / "times.txt")[:N])
        np.testing.assert_allclose(tum.poses, traj.poses, atol=1e-9)
    mono = [r for r in runs["modes"]["mono"] if not r["failed"]]
    assert mono and all(r["scale"] != 1.0 and r["ape_rmse_m"] < 0.05 for r in mono)  # scored after Sim(3)

    # the depth sources: the scan re-projects onto its grid exactly; a zero residual gives the pseudo depth
    rgbd = seq_out / "rgbd"
    sparse = read_depth_png(rgbd / "sparse" / "depth_2" / "000005.png")
    truth = read_depth_png(world["seq"] / "depth_2" / "000005.png")
    assert (sparse > 0).sum() == len(ROWS) * len(COLS)
    v, u = np.nonzero(sparse)
    assert set(v) == set(ROWS) and set(u) == set(COLS)
    np.testing.assert_allclose(sparse[v, u], truth[v, u], atol=1 / 256)
    d = read_depth_png(rgbd / "dense" / "depth_2" / "000005.png")
    np.testing.assert_allclose(d, pseudo_depth(sparse), atol=1 / 256 + 1e-4)
    pp = read_depth_png(rgbd / "dense_pp" / "depth_2" / "000005.png")
    np.testing.assert_array_equal(pp, d)  # prediction == pseudo depth: post-processing keeps every pixel
    assulines = (rgbd / "dense" / "associations.txt").read_text().splitlines()
    assert len(assulines) == N and assulines[3].split()[1] == "image_2/000003.png"

    md = (seq_out / "summary.md").read_text()
    assert "**Data: synthetic world at" in md and "not KITTI results" in md and "paper: KITTI 00" in md
    row = next(line for line in md.splitlines() if line.startswith("| +OursD(w PP) |"))
    assert "0.70/0.24" in row and row.endswith("| 402 |")
    assert (seq_out / "figures" / "trajectories.png").stat().st_size > 10_000
    assert "| Stereo |" in capsys.readouterr().out

    # a second call finds every stage done and reruns nothing
    stamp = (seq_out / "rgbd_dense" / "run_0.txt").stat().st_mtime_ns
    assert main(slam_args(world, out, "--runs", "2", "--set", "slam.max_lost_frac=0.5")) == 0
    assert (seq_out / "rgbd_dense" / "run_0.txt").stat().st_mtime_ns == stamp
    assert json.loads((seq_out / "summary.json").read_text()) == summary


@pytest.mark.slow
def test_broken_settings_key_fails_and_the_next_run_proceeds(world, tmp_path, capsys):
    """RGBD.DepthMapFactor written as an integer: ORB-SLAM3 calls exit(-1) in RGB-D mode (the only mode that
    reads the key). Both RGB-D runs fail ('-'), and the command goes on: the stereo runs after them work."""
    from slam.settings import format_settings, settings_from_calib

    calib = read_odometry_calib(world["seq"] / "calib.txt")
    text = format_settings(settings_from_calib(calib, W, H))
    broken = tmp_path / "broken.yaml"
    broken.write_text(text.replace("RGBD.DepthMapFactor: 256.0\n", "RGBD.DepthMapFactor: 256\n"))
    assert broken.read_text() != text
    out = tmp_path / "res"
    assert main(slam_args(world, out, "--modes", "rgbd_sparse,stereo", "--runs", "2", "--settings", str(broken))) == 0
    seq_out = out / "slam" / "00"
    summary = json.loads((seq_out / "summary.json").read_text())["modes"]
    assert summary["rgbd_sparse"]["failures"] == 2 and summary["rgbd_sparse"]["t_rel_pct"]["mean"] is None
    assert summary["stereo"]["failures"] == 0 and summary["stereo"]["tracked_frac"] == 1.0
    runs = json.loads((seq_out / "runs.json").read_text())["modes"]
    for rec in runs["rgbd_sparse"]:
        assert rec["returncode"] == 255 and "exit(-1)" in rec["reason"]
        assert "RGBD.DepthMapFactor parameter must be a real number" in Path(rec["log"]).read_text()
    assert not list((seq_out / "rgbd_sparse").glob("run_*.txt")) and not list((seq_out / "rgbd_sparse").glob("run_*.tum"))
    assert (seq_out / "stereo" / "run_1.txt").is_file() and (seq_out / "stereo" / "run_1.tum").is_file()
    md = (seq_out / "summary.md").read_text()
    assert "| +SparseD | - | 2/2 |" in md


# ----------------------------------------------------------------------------------------- vocabulary
@pytest.mark.slow
def test_default_vocabulary_is_built_once_and_the_environment_wins(world, tmp_path, monkeypatch):
    from slam.vocabulary import read_vocabulary

    monkeypatch.delenv("PYORBSLAM3_VOCAB", raising=False)
    out = tmp_path / "res"
    small = ["--set", "slam.vocab_k=4", "--set", "slam.vocab_levels=3", "--set", "slam.vocab_images=4",
             "--runs", "1"]
    assert main(slam_args(world, out, "--modes", "stereo", *small, vocabulary=False)) == 0
    runs = json.loads((out / "slam" / "00" / "runs.json").read_text())
    voc = Path(runs["vocabulary"])
    assert voc.parent == out / "cache" / "slam" and voc.name.startswith("orbvoc_k4_L3_")
    v = read_vocabulary(voc)
    assert v.n_words > 16 and (v.weights[v.word_nodes] > 0).all()
    assert not runs["modes"]["stereo"][0]["failed"]  # ORB-SLAM loaded it and tracked
    stamp = voc.stat().st_mtime_ns
    assert main(slam_args(world, out, "--modes", "stereo", *small, vocabulary=False)) == 0
    assert json.loads((out / "slam" / "00" / "runs.json").read_text())["vocabulary"] == str(voc)
    assert voc.stat().st_mtime_ns == stamp  # cached, not rebuilt
    monkeypatch.setenv("PYORBSLAM3_VOCAB", str(world["voc"]))
    assert main(slam_args(world, out, "--modes", "stereo", *small, vocabulary=False)) == 0
    runs = json.loads((out / "slam" / "00" / "runs.json").read_text())
    assert runs["vocabulary"] == str(world["voc"])
    assert runs["modes"]["stereo"][0]["log"]  # another vocabulary: the stereo stage ran again
    assert str(world["voc"]) in Path(runs["modes"]["stereo"][0]["log"]).parent.joinpath("job.json").read_text()


# ----------------------------------------------------------------------------------------- shards
@pytest.mark.slow
def test_shards_export_their_frames_then_the_runs_start(world, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = Path("res")  # relative, as the default results/: the ORB-SLAM child runs in another folder
    args = slam_args(world, out, "--modes", "rgbd_sparse", "--runs", "1")
    assert main(args + ["--shard", "0/2"]) == 0
    assert "shard 0/2 of sequence 00 done" in capsys.readouterr().out
    pngs = sorted(p.name for p in (out / "slam/00/depth/sparse/sparse").glob("*.png"))
    assert pngs == [f"{i:06d}.png" for i in range(0, N, 2)]
    assert not (out / "slam/00/summary.json").exists()
    assert main(args + ["--shard", "1/2"]) == 0
    summary = json.loads((out / "slam/00/summary.json").read_text())
    assert summary["modes"]["rgbd_sparse"]["runs"] == 1 and summary["modes"]["rgbd_sparse"]["failures"] == 0


# ----------------------------------------------------------------------------------------- bad input
def _linked_sequence(world: dict, root: Path, skip: tuple[str, ...] = (), velodyne_frames=range(N)) -> Path:
    """A copy of the world made of links, without the names in ``skip``, with only some Velodyne scans."""
    seq = root / "sequences" / "00"
    seq.mkdir(parents=True)
    (root / "poses").mkdir()
    os.symlink(world["root"] / "poses" / "00.txt", root / "poses" / "00.txt")
    for name in ("image_2", "image_3", "calib.txt", "times.txt"):
        if name not in skip:
            os.symlink(world["seq"] / name, seq / name)
    (seq / "velodyne").mkdir()
    for i in velodyne_frames:
        os.symlink(world["seq"] / "velodyne" / f"{i:06d}.bin", seq / "velodyne" / f"{i:06d}.bin")
    return seq


def test_sequence_without_calib_is_one_line_and_exit_2(world, tmp_path, capsys):
    data = tmp_path / "nocalib"
    seq = _linked_sequence(world, data, skip=("calib.txt",))
    args = slam_args(world, tmp_path / "res", "--runs", "1")
    args[args.index("--data") + 1] = str(data)
    assert main(args) == 2
    line = one_error_line(capsys)
    assert str(seq / "calib.txt") in line and "no calib.txt" in line
    assert not (tmp_path / "res" / "slam" / "00" / "rgbd").exists()


def test_missing_depth_pngs_or_scans_are_one_line_and_exit_2(world, tmp_path, capsys):
    part = tmp_path / "dense_part"
    part.mkdir()
    for i in range(9):
        shutil.copyfile(world["seq"] / "depth_2" / f"{i:06d}.png", part / f"{i:06d}.png")
    out = tmp_path / "res"
    assert main(slam_args(world, out, "--modes", "rgbd_dense", "--depth", f"dense={part}")) == 2
    line = one_error_line(capsys)
    assert str(part) in line and "depth PNGs missing for 3 of 12 frames: 000009, 000010, 000011" in line

    data = tmp_path / "fewscans"
    _linked_sequence(world, data, velodyne_frames=[i for i in range(N) if i != 4])
    args = slam_args(world, out, "--modes", "rgbd_sparse")
    args[args.index("--data") + 1] = str(data)
    assert main(args) == 2
    line = one_error_line(capsys)
    assert str(data / "sequences" / "00" / "velodyne") in line and "missing for 1 of 12 frames: 000004" in line
    assert not (out / "slam" / "00" / "rgbd").exists() and not (out / "slam" / "00" / "summary.json").exists()


def test_unknown_mode_is_a_config_error(world, tmp_path, capsys):
    assert main(slam_args(world, tmp_path / "res", "--modes", "stereo,rgbd_lidar")) == 2
    line = one_error_line(capsys)
    assert "slam.modes" in line and "rgbd_lidar" in line and "rgbd_dense_pp" in line


def test_rgbd_dcu_feeds_the_single_dcu_baselines_depth(world, tmp_path, capsys):
    import torch

    from pipeline.completion.model import BASELINE_SWITCHES, DCU
    from pipeline.torchutil import save_checkpoint

    out = tmp_path / "res"
    missing = tmp_path / "no_dcu.pt"
    assert main(slam_args(world, out, "--modes", "rgbd_dcu", "--set", f"completion.dcu_weights={missing}")) == 2
    assert str(missing) in one_error_line(capsys) and not (out / "slam" / "00" / "rgbd").exists()
    base = DCU(width=0.05, residual=BASELINE_SWITCHES.residual, depth_input=BASELINE_SWITCHES.depth_input)
    torch.nn.init.zeros_(base.head.weight)
    torch.nn.init.constant_(base.head.bias, 7.25)  # the baseline predicts 7.25 m everywhere
    weights = tmp_path / "dcu.pt"
    save_checkpoint(weights, base, {**base.hparams, "rectification": False, "rectify_threshold_m": 1.0})
    assert main(slam_args(world, out, "--modes", "rgbd_dense,rgbd_dcu", "--runs", "1",
                          "--set", f"completion.dcu_weights={weights}", "--set", "slam.max_lost_frac=1.0")) == 0
    rgbd = out / "slam" / "00" / "rgbd"
    assert np.all(read_depth_png(rgbd / "dcu" / "depth_2" / "000005.png") == 7.25)
    # the DenseLiDAR unit's map (its pseudo depth): the wall, about 7.7 m away, not the baseline's constant
    dense = read_depth_png(rgbd / "dense" / "depth_2" / "000005.png")
    truth = read_depth_png(world["seq"] / "depth_2" / "000005.png")
    assert abs(np.median(dense) - np.median(truth[truth > 0])) < 0.1 and (dense == 7.25).mean() < 0.01
    summary = json.loads((out / "slam" / "00" / "summary.json").read_text())
    assert list(summary["modes"]) == ["rgbd_dense", "rgbd_dcu"]
    assert "| +DcuD (single-DCU baseline) |" in (out / "slam" / "00" / "summary.md").read_text()


def test_pace_factor_feeds_frames_slower(world, tmp_path):
    out = tmp_path / "res"
    assert main(slam_args(world, out, "--modes", "stereo", "--runs", "1", "--set", "slam.pace=true",
                          "--set", "slam.pace_factor=2")) == 0
    rec = json.loads((out / "slam/00/runs.json").read_text())["modes"]["stereo"][0]
    assert not rec["failed"] and rec["wall_s"] >= (N - 1) * 0.1 * 2  # 11 waits of two 0.1 s frame periods
    job = json.loads((Path(rec["log"]).parent / "job.json").read_text())
    assert job["pace"] and [f[1] for f in job["frames"][:3]] == pytest.approx([0.0, 0.2, 0.4])
    assert read_poses(out / "slam/00/stereo/run_0.txt").poses.shape[0] == N
    # the TUM file carries the sequence's timestamps (times.txt), not the slowed feed's
    tum = read_tum_poses(out / "slam/00/stereo/run_0.tum")
    np.testing.assert_array_equal(tum.times_s, read_times(world["seq"] / "times.txt")[:N])
    assert rec["trajectory"].endswith("run_0.tum") and rec["t_rel_pct"] is None and rec["ape_rmse_m"] < 0.05
    assert "1/2 of the sequence's rate" in (out / "slam/00/summary.md").read_text()


def test_the_cached_vocabulary_follows_the_images(tmp_path, monkeypatch):
    """Another world rendered at the same path (other images, same names) must not reuse the old vocabulary."""
    import slam.vocabulary as V
    from pipeline.config.slam import SlamConfig
    from pipeline.runs.common import DataSource
    from pipeline.runs.slam import vocabulary_for

    keys = []
    monkeypatch.setattr(V, "default_vocabulary", lambda cache_dir, images, key, **kw: keys.append(key) or key)
    monkeypatch.delenv("PYORBSLAM3_VOCAB", raising=False)
    rng = np.random.default_rng(0)
    for s in ("00", "01"):
        (tmp_path / "sequences" / s / "image_2").mkdir(parents=True)
        for i in range(3):
            cv2.imwrite(str(tmp_path / "sequences" / s / "image_2" / f"{i:06d}.png"),
                        rng.integers(0, 255, (8, 8, 3), dtype=np.uint8))
    src = DataSource(tmp_path, f"synthetic world at {tmp_path}")
    cfg = SlamConfig()
    vocabulary_for(cfg, src, tmp_path, "00", tmp_path / "cache")
    vocabulary_for(cfg, src, tmp_path, "00", tmp_path / "cache")
    cv2.imwrite(str(tmp_path / "sequences" / "01" / "image_2" / "000001.png"), np.zeros((8, 8, 3), np.uint8))
    vocabulary_for(cfg, src, tmp_path, "00", tmp_path / "cache")
    assert keys[0] == keys[1] != keys[2]
    assert "sequences=01" in keys[0]  # built from the other sequences than the one tracked


# ----------------------------------------------------------------------------------------- several sequences
def _two_sequences(world: dict, root: Path) -> Path:
    """The world's 00 twice, as 00 and 01 (links), each with its poses."""
    (root / "poses").mkdir(parents=True)
    (root / "sequences").mkdir()
    for s in ("00", "01"):
        os.symlink(world["seq"], root / "sequences" / s)
        os.symlink(world["root"] / "poses" / "00.txt", root / "poses" / f"{s}.txt")
    (root / "SYNTHETIC.md").write_text("two copies of the textured-wall test world\n")
    return root


def test_seq_all_runs_each_sequence_and_writes_the_summary_across(world, tmp_path, capsys):
    data = _two_sequences(world, tmp_path / "two")
    out = tmp_path / "res"
    args = slam_args(world, out, "--modes", "stereo", "--runs", "1")
    args[args.index("--data") + 1] = str(data)
    args[args.index("--seq") + 1] = "all"
    assert main(args) == 0
    per_seq = {s: json.loads((out / "slam" / s / "summary.json").read_text()) for s in ("00", "01")}
    for s, summary in per_seq.items():  # each sequence's summary as a single --seq writes it
        assert set(summary) == {"seq", "data", "modes"} and summary["seq"] == s
        assert set(summary["modes"]["stereo"]) == ENTRY_KEYS
    cross = json.loads((out / "slam" / "sequences.json").read_text())
    assert list(cross["sequences"]) == ["00", "01"] and cross["synthetic"]
    for s in ("00", "01"):
        entry = cross["sequences"][s]
        assert entry["frames"] == N and entry["modes"]["stereo"] == per_seq[s]["modes"]["stereo"]
    assert cross["sequences"]["01"]["character"] == "highway"  # no synth manifest: KITTI's numbering
    md = (out / "slam" / "sequences.md").read_text()
    assert "| 00 |" in md and "| 01 | highway | Stereo |" in md and "## The highway" in md
    assert (out / "slam" / "figures" / "sequences_t_rel.png").is_file()
    assert "across sequences:" in capsys.readouterr().out
    # a sequence the tree does not hold: one line naming it, exit 2
    args[args.index("--seq") + 1] = "00,02"
    assert main(args) == 2
    line = one_error_line(capsys)
    assert "unknown sequence '02'" in line and "00, 01" in line
