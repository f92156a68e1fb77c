"""The tiny synthetic world against the KITTI readers, the real samples' statistics, and itself (determinism)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipeline.errors import DataError
from pipeline.kitti import calib as kcalib
from pipeline.kitti import files as kfiles
from pipeline.kitti.check import check_tree
from pipeline.kitti.geometry import observation_angle, points_in_boxes, sparse_depth_from_scan, velo_to_rect
from pipeline.kitti.layouts import DepthCompletionLayout, ObjectLayout, OdometryLayout
from pipeline.synth import writers
from pipeline.synth.presets import SynthPreset, get_preset, load_sensors
from pipeline.synth.writers import MANIFEST, Job, Request, render_world, run_job

H, W = 375, 1242


def _real_points(kitti_samples: Path) -> np.ndarray:
    return np.array([len(kfiles.read_velodyne(p))
                     for p in sorted((kitti_samples / "object/training/velodyne").glob("*.bin"))])


def test_tiny_is_complete(tiny_root):
    man = json.loads((tiny_root / MANIFEST).read_text())
    assert man["status"] == "complete"
    assert man["counts"]["object_train"] == 8 and man["counts"]["object_val"] == 4
    assert man["counts"]["odometry_frames"] == 20
    assert not tiny_root.with_name(tiny_root.name + ".partial").exists()


def test_data_check_accepts_all_three_trees(tiny_root):
    reports = check_tree(tiny_root)
    assert sorted(r.kind for r in reports) == ["depth_completion", "object", "odometry"]
    for r in reports:
        assert r.ok, r.lines()


def test_readers_load_every_file(tiny_root):
    obj = ObjectLayout(tiny_root / "object")
    train, val = obj.frames("train"), obj.frames("val")
    assert (len(train), len(val)) == (8, 4) and not obj.missing_ids("val")
    for f in train + val:
        assert kfiles.read_image(f.image_2).shape == (H, W, 3)
        assert kfiles.read_image(f.image_3).shape == (H, W, 3)
        assert kfiles.read_velodyne(f.velodyne).shape[1] == 4
        kcalib.read_object_calib(f.calib)
        kfiles.read_labels(f.label_2, allow_score=False)
    dets = kfiles.read_rgb_detections(tiny_root / "object/rgb_detections/rgb_detection_val.txt")
    assert set(dets.frame_ids.tolist()) <= {int(f.frame_id) for f in val} and len(dets) > 0
    assert all(p.startswith("dataset/KITTI/object/training/image_2/") for p in dets.paths)
    dc = DepthCompletionLayout(tiny_root / "depth_completion")
    for split, frames in (("train", train), ("val", val)):
        dfr = dc.frames(split)
        assert len(dfr) == len(frames)
        for f in dfr:
            for p in (f.sparse, f.groundtruth, f.dense):
                assert kfiles.read_depth_png(p).shape == (H, W)
            assert kfiles.read_image(f.rgb).shape == (H, W, 3)
            kcalib.read_raw_calib(*f.calib)
    odo = OdometryLayout(tiny_root / "odometry")
    assert odo.sequences() == ["00", "01"]
    for s in odo.sequences():
        sq = odo.sequence(s)
        kcalib.read_odometry_calib(sq.calib)
        t = kfiles.read_times(sq.times)
        poses = kfiles.read_poses(sq.poses).poses
        assert len(t) == len(poses) == sq.frame_count(2) == sq.frame_count(3) == 10
        for i in range(len(t)):
            kfiles.read_image(sq.image(2, i))
            kfiles.read_image(sq.image(3, i))
            kfiles.read_velodyne(sq.velodyne_dir / f"{i:06d}.bin")


def test_calibration_written_is_the_real_one(tiny_root, kitti_samples):
    real = kcalib.read_object_calib(kitti_samples / "object/training/calib/000001.txt")
    for c in (kcalib.read_object_calib(tiny_root / "object/training/calib/000000.txt"),
              kcalib.read_raw_calib(*DepthCompletionLayout(tiny_root / "depth_completion").frames("val")[0].calib)):
        for a, b in zip(c.P, real.P):
            np.testing.assert_allclose(a, b, rtol=1e-9)
        np.testing.assert_allclose(c.T_rect_velo, real.T_rect_velo, atol=1e-9)
    odo = kcalib.read_odometry_calib(tiny_root / "odometry/sequences/00/calib.txt")
    np.testing.assert_allclose(odo.T_rect_velo, real.T_rect_velo, atol=1e-9)


def test_statistics_match_the_real_frames(tiny_root, kitti_samples):
    real = _real_points(kitti_samples)
    real_calib = kcalib.read_object_calib(kitti_samples / "object/training/calib/000001.txt")
    real_density = np.mean([
        (sparse_depth_from_scan(kfiles.read_velodyne(kitti_samples / f"object/training/velodyne/{i:06d}.bin"),
                                real_calib, (H, W)) > 0).mean() for i in (1, 2, 3, 4, 5)])
    assert 0.035 < real_density < 0.05  # the reference itself: about 4 %
    dc = DepthCompletionLayout(tiny_root / "depth_completion")
    obj = ObjectLayout(tiny_root / "object")
    frames = obj.frames("train") + obj.frames("val")
    pts = np.array([len(kfiles.read_velodyne(f.velodyne)) for f in frames])
    assert np.all(np.abs(pts - real.mean()) < 0.3 * real.mean()), (pts, real)
    sparse_d, gt_d, pen, gt_pen, n_pen, n_sparse = [], [], [], [], 0, 0
    for f in dc.frames("train") + dc.frames("val"):
        sparse = kfiles.read_depth_png(f.sparse)
        dense = kfiles.read_depth_png(f.dense)
        gt = kfiles.read_depth_png(f.groundtruth)
        sparse_d.append((sparse > 0).mean())
        gt_d.append((gt > 0).mean())
        m = (sparse > 0) & (dense > 0)
        pen.append(((sparse - dense)[m] > 1.0).mean())
        n_pen += int(((sparse - dense)[m] > 1.0).sum())
        n_sparse += int(m.sum())
        g = (gt > 0) & (dense > 0)
        gt_pen.append(((gt - dense)[g] > 1.0).mean())
    assert all(0.03 <= d <= 0.06 for d in sparse_d), sparse_d
    assert all(0.10 <= d <= 0.25 for d in gt_d), gt_d
    # penetration present (KITTI's outlier ratio: 2.12 %); a frame facing a bare wall has almost none
    assert 0.005 <= n_pen / n_sparse <= 0.05, pen
    assert max(pen) <= 0.05 and np.mean(np.array(pen) > 0.005) >= 0.5, pen
    assert max(gt_pen) == 0.0  # the ground truth keeps no penetrating return


def test_sparse_depth_is_the_projection_of_the_written_scan(tiny_root):
    obj = ObjectLayout(tiny_root / "object")
    dc = DepthCompletionLayout(tiny_root / "depth_completion")
    f = obj.frames("val")[0]
    d = [x for x in dc.frames("val") if x.rgb.read_bytes() == f.image_2.read_bytes()]
    assert len(d) == 1  # the object frame's image is the depth-completion frame's RGB
    scan = kfiles.read_velodyne(f.velodyne)
    expect = sparse_depth_from_scan(scan, kcalib.read_object_calib(f.calib), (H, W))
    np.testing.assert_array_equal(kfiles.read_depth_png(d[0].sparse), np.rint(expect * 256) / 256)


def test_labels_are_consistent_with_geometry(tiny_root):
    obj = ObjectLayout(tiny_root / "object")
    kinds, n = set(), 0
    for f in obj.frames("train") + obj.frames("val"):
        lab = kfiles.read_labels(f.label_2, allow_score=False)
        calib = kcalib.read_object_calib(f.calib)
        pts = velo_to_rect(kfiles.read_velodyne(f.velodyne), calib)
        care = lab.type != "DontCare"
        assert np.all(lab.bbox[:, 0] >= 0) and np.all(lab.bbox[:, 2] <= W - 1)
        assert np.all(lab.bbox[:, 1] >= 0) and np.all(lab.bbox[:, 3] <= H - 1)
        assert np.all(lab.bbox[:, 0] <= lab.bbox[:, 2]) and np.all(lab.bbox[:, 1] <= lab.bbox[:, 3])
        if care.any():
            c = lab.select(care)
            inside = points_in_boxes(pts, c.dimensions, c.location, c.rotation_y).sum(axis=1)
            assert np.all(inside > 0), inside
            np.testing.assert_allclose(c.alpha, np.round(observation_angle(c.location, c.rotation_y), 2), atol=0.011)
            assert np.all((c.truncated >= 0) & (c.truncated <= 1))
            assert set(c.occluded.tolist()) <= {0, 1, 2}
            assert np.all(c.location[:, 2] > 0)
            kinds |= set(c.type.tolist())
            n += len(c)
        dc = lab.select(~care)
        assert np.all(dc.truncated == -1) and np.all(dc.dimensions == -1) and np.all(dc.location == -1000)
    assert n > 30 and {"Car", "Pedestrian"} <= kinds


def test_orb_finds_enough_keypoints(tiny_root):
    orb = cv2.ORB_create(nfeatures=5000)
    obj = ObjectLayout(tiny_root / "object")
    images = [f.image_2 for f in obj.frames("train") + obj.frames("val")]
    images += sorted((tiny_root / "odometry/sequences").glob("*/image_[23]/*.png"))
    for p in images:
        grey = cv2.cvtColor(kfiles.read_image(p), cv2.COLOR_RGB2GRAY)
        assert len(orb.detect(grey, None)) >= 1500, p


def test_odometry_poses_drive_about_a_metre_a_frame(tiny_root):
    for s in ("00", "01"):
        pf = kfiles.read_poses(tiny_root / f"odometry/poses/{s}.txt")
        np.testing.assert_allclose(pf.poses[0], np.eye(4), atol=1e-12)
        step = np.linalg.norm(np.diff(pf.poses[:, :3, 3], axis=0), axis=1)
        assert 0.6 < step.mean() < 1.3
        np.testing.assert_allclose(pf.poses[:, 1, 3], 0.0, atol=1e-9)  # a flat world: the camera stays level
        t = kfiles.read_times(tiny_root / f"odometry/sequences/{s}/times.txt")
        np.testing.assert_allclose(np.diff(t), 0.1, atol=1e-6)


def _tree_hashes(root: Path, sub: str) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted((root / sub).rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_same_seed_same_bytes_across_threads_and_chunks(tiny_root, tiny_seed, tmp_path):
    """Re-render two frames of a val drive with 2 ray-casting threads, and sequence 01 frames 3..6 as a work
    unit of their own (so the world is culled differently), in this process: every file equals the session's
    render (made by worker processes, 1 thread each, whole drives and sequences as units)."""
    req = Request(get_preset("tiny"), tiny_seed, None, load_sensors())
    w = req.preset.gt_window
    run_job((req, Job("drive", 2, w + 1, w + 3), str(tmp_path), 2))
    run_job((req, Job("sequence", 1, 3, 7), str(tmp_path), 1))
    new = {**_tree_hashes(tmp_path, "object"), **_tree_hashes(tmp_path, "depth_completion"),
           **_tree_hashes(tmp_path, "odometry")}
    assert len(new) == 2 * 5 + 2 * 4 + 2 + 4 * 3
    old = {k: v for k, v in {**_tree_hashes(tiny_root, "object"), **_tree_hashes(tiny_root, "depth_completion"),
                             **_tree_hashes(tiny_root, "odometry")}.items() if k in new}
    assert old.keys() == new.keys()
    diff = [k for k in new if new[k] != old[k]]
    assert not diff, diff


@pytest.mark.parametrize("name", ["tiny", "default", "large"])
def test_work_units_cover_every_frame_once_and_end_short(name):
    preset = get_preset(name)
    jobs = writers.plan_jobs(preset)
    assert len({j.name for j in jobs}) == len(jobs)
    for q in range(preset.odometry_sequences):
        frames = sorted(f for j in jobs if j.kind == "sequence" and j.index == q for f in range(j.start, j.stop))
        assert frames == list(range(preset.sequence_frames(q)))
    drives = sorted(j.index for j in jobs if j.kind == "drive")
    assert drives == list(range(preset.train_drives + preset.val_drives))
    assert all(j.frames == preset.frames_per_drive for j in jobs if j.kind == "drive")
    # handed out longest first; the last units are the sequences' short tail pieces
    last = jobs[-2 * writers.TAIL_PIECES:]
    assert all(j.kind == "sequence" and j.frames <= -(-preset.chunk_frames // writers.TAIL_PIECES) for j in last)
    assert all(j.frames == preset.chunk_frames for j in jobs if j.kind == "sequence" and j not in last)
    assert all(j.block == (preset.sequence_frames(j.index) - preset.chunk_frames, preset.sequence_frames(j.index))
               for j in last)  # culled as one block: the cut does not change a pixel


def test_finished_tree_is_reused_and_other_content_refused(tiny_root, tiny_seed, tmp_path):
    res = render_world(tiny_root, preset="tiny", seed=tiny_seed, progress=False)
    assert res.reused and res.seconds < 5
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "something.txt").write_text("mine")
    with pytest.raises(DataError, match="exists"):
        render_world(tmp_path / "x", preset="tiny", seed=tiny_seed, progress=False)


@pytest.mark.slow
def test_a_failed_run_never_looks_finished_and_resumes(tmp_path, monkeypatch):
    out = tmp_path / "w"
    calls = []
    real = writers.UnitTask.__call__

    def failing(self, job):
        calls.append(job.name)
        if job.kind == "drive" and job.index == 1:
            raise RuntimeError("killed")
        return real(self, job)

    monkeypatch.setattr(writers.UnitTask, "__call__", failing)
    small = SynthPreset("micro", train_drives=1, val_drives=1, frames_per_drive=1, odometry_sequences=1,
                         odometry_frames=2, gt_window=1, chunk_frames=2)
    with pytest.raises(RuntimeError):
        render_world(out, preset=small, seed=1, workers=1, progress=False)
    assert not out.exists()
    partial = out.with_name("w.partial")
    assert not (partial / MANIFEST).exists()
    done = sorted(p.stem for p in (partial / ".frames").glob("*.json"))
    assert done and len(done) < len(writers.plan_jobs(small))  # the units finished before the failure are recorded
    calls.clear()

    def recording(self, job):
        calls.append(job.name)
        return real(self, job)

    monkeypatch.setattr(writers.UnitTask, "__call__", recording)
    res = render_world(out, preset=small, seed=1, workers=1, progress=False)
    assert sorted(calls) == sorted(j.name for j in writers.plan_jobs(small) if j.name not in done)  # resumed
    assert (out / MANIFEST).is_file() and not partial.exists()
    assert res.counts["object_train"] == 1 and res.counts["object_val"] == 1 and res.counts["odometry_frames"] == 2


def test_figure_next_to_the_data(tiny_root):
    info = kfiles.read_png_info(tiny_root / "figure.png")
    assert (info.width, info.height) == (W, 4 * (H + 28))
    assert "SIMULATED" in (tiny_root / "SYNTHETIC.md").read_text()


MICRO = SynthPreset("micro", train_drives=1, val_drives=1, frames_per_drive=1, odometry_sequences=1,
                    odometry_frames=2, gt_window=1, chunk_frames=2)


def _all_hashes(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_parts_rendered_apart_equal_the_whole_tree(tmp_path):
    """The drives first (what a detection run renders), the sequences later (a SLAM run): the same files, byte
    for byte, as one render of both, with the same manifest; nothing is rendered twice."""
    whole = render_world(tmp_path / "whole", preset=MICRO, seed=1, progress=False)
    apart = tmp_path / "apart"
    first = render_world(apart, preset=MICRO, seed=1, parts=("object",), progress=False)
    assert not (apart / "odometry").exists() and (apart / "object" / "ImageSets" / "val.txt").is_file()
    assert json.loads((apart / MANIFEST).read_text())["parts"] == ["object"]
    assert first.counts["object_val"] == 1 and "odometry_frames" not in first.counts
    assert "not rendered yet" in (apart / "SYNTHETIC.md").read_text()
    assert render_world(apart, preset=MICRO, seed=1, parts="object", progress=False).reused
    second = render_world(apart, preset=MICRO, seed=1, parts=("odometry",), progress=False)
    assert not second.reused and not apart.with_name("apart.partial").exists()
    assert second.counts == whole.counts and second.stats == whole.stats
    assert _all_hashes(apart) == _all_hashes(tmp_path / "whole")
    assert render_world(apart, preset=MICRO, seed=1, progress=False).reused


def test_unknown_part_is_refused_by_name(tmp_path):
    with pytest.raises(DataError, match="'lidar'"):
        render_world(tmp_path / "w", preset=MICRO, seed=1, parts="object,lidar", progress=False)
    assert writers.check_parts("odometry,object") == ("object", "odometry")
    assert {j.kind for j in writers.plan_jobs(get_preset("default"), ("odometry",))} == {"sequence"}
