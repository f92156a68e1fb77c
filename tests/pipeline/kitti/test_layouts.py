"""Dataset layouts: listing frames and naming what is missing."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import DataError
from pipeline.kitti import calib, files, layouts


def test_object_layout_on_samples(kitti_samples):
    lay = layouts.ObjectLayout(kitti_samples / "object")
    assert [f.frame_id for f in lay.frames("val")] == ["000001", "000002", "000004", "000005"]
    assert [f.frame_id for f in lay.frames("train")] == ["000000", "000003"]
    assert len(lay.split_ids("train")) == 3712 and len(lay.split_ids("val")) == 3769
    assert len(lay.missing_ids("val")) == 3769 - 4
    f = lay.frame("val", "000001")
    assert f.label_2.is_file() and f.calib.is_file() and not f.image_3.exists()
    assert layouts.detect_layout(kitti_samples / "object") == "object"
    assert layouts.find_layout(kitti_samples, "object") == kitti_samples / "object"


def test_object_layout_errors(tmp_path):
    with pytest.raises(DataError, match="folder not found"):
        layouts.ObjectLayout(tmp_path / "nope")
    (tmp_path / "training").mkdir()
    lay = layouts.ObjectLayout(tmp_path)
    with pytest.raises(DataError, match="calib folder not found") as e:
        lay.frames("val")
    assert e.value.path == str(tmp_path / "training" / "calib")
    with pytest.raises(DataError, match="unknown object split"):
        lay.frames("bogus")


def test_odometry_layout(kitti_samples, tmp_path):
    lay = layouts.OdometryLayout(kitti_samples / "odometry")
    assert len(lay.pose_files()) == 11
    seq = tmp_path / "sequences" / "00"
    seq.mkdir(parents=True)
    with pytest.raises(DataError, match="no calib.txt") as e:
        layouts.OdometryLayout(tmp_path).sequence("00")
    assert e.value.path == str(seq / "calib.txt")
    with pytest.raises(DataError, match="sequence 07 folder not found"):
        layouts.OdometryLayout(tmp_path).sequence("07")


def make_depth_tree(root, kitti_samples, frames=("0000000005", "0000000006"), size=(8, 16)):
    """A tiny depth-completion tree: one drive with sparse, GT, RGB and raw calib."""
    drive = root / "val" / "2011_09_26_drive_0002_sync"
    c = calib.read_object_calib(kitti_samples / "object" / "training" / "calib" / "000001.txt")
    calib.write_raw_calib(drive / "calib_cam_to_cam.txt", drive / "calib_velo_to_cam.txt", c, size[::-1])
    rng = np.random.default_rng(1)
    for name in frames:
        d = rng.uniform(1, 80, size) * (rng.uniform(size=size) < 0.3)
        files.write_depth_png(drive / "proj_depth" / "velodyne_raw" / "image_02" / f"{name}.png", d)
        files.write_depth_png(drive / "proj_depth" / "groundtruth" / "image_02" / f"{name}.png", d)
        files.write_image(drive / "image_02" / "data" / f"{name}.png", np.zeros((*size, 3), np.uint8))
    return drive


def test_depth_completion_layout(kitti_samples, tmp_path):
    drive = make_depth_tree(tmp_path, kitti_samples)
    lay = layouts.DepthCompletionLayout(tmp_path)
    frames = lay.frames("val")
    assert [f.name for f in frames] == [f"{drive.name}/0000000005", f"{drive.name}/0000000006"]
    assert frames[0].groundtruth.is_file() and frames[0].rgb.is_file() and frames[0].dense is None
    assert frames[0].calib == (drive / "calib_cam_to_cam.txt", drive / "calib_velo_to_cam.txt")
    assert frames[0].pred_name == f"{drive.name}_0000000005.png"
    assert layouts.detect_layout(tmp_path) == "depth_completion"


def test_depth_completion_cropped_names(tmp_path):
    base = tmp_path / "val_selection_cropped"
    stem = "2011_09_26_drive_0002_sync_{}_0000000005_image_02"
    for sub, tok in (("velodyne_raw", "velodyne_raw"), ("groundtruth_depth", "groundtruth_depth"), ("image", "image")):
        (base / sub).mkdir(parents=True)
        (base / sub / (stem.format(tok) + ".png")).write_bytes(b"")
    (base / "intrinsics").mkdir()
    (base / "intrinsics" / (stem.format("image") + ".txt")).write_text("1 0 0 0 1 0 0 0 1\n")
    (f,) = layouts.DepthCompletionLayout(tmp_path).frames("val_selection_cropped")
    assert f.groundtruth.name == stem.format("groundtruth_depth") + ".png"
    assert f.rgb.name == stem.format("image") + ".png" and f.intrinsics.is_file()


def test_missing_rgb_is_named(kitti_samples, tmp_path):
    drive = make_depth_tree(tmp_path, kitti_samples)
    for p in (drive / "image_02" / "data").iterdir():
        p.unlink()
    (drive / "image_02" / "data").rmdir()
    with pytest.raises(DataError, match="no RGB folder"):
        layouts.DepthCompletionLayout(tmp_path).frames("val")


def test_detect_layout_unknown(tmp_path):
    with pytest.raises(DataError, match="no KITTI layout recognised"):
        layouts.detect_layout(tmp_path)


def test_temporaries_and_dotfiles_are_never_frames(kitti_samples, tmp_path):
    """A killed writer's ``.<stem>.<host>-<pid>.<rand>.tmp.png`` (and any dotfile) is not listed as a frame."""
    import shutil

    from pipeline.fsutil import HOST_TAG

    root = tmp_path / "object"
    for d in ("calib", "image_2", "label_2", "velodyne"):
        shutil.copytree(kitti_samples / "object" / "training" / d, root / "training" / d)
    shutil.copytree(kitti_samples / "object" / "ImageSets", root / "ImageSets")
    (root / "training" / "calib" / f".000009.{HOST_TAG}-1.abcdefgh.tmp.txt").write_text("half")
    (root / "training" / "calib" / ".hidden.txt").write_text("x")
    lay = layouts.ObjectLayout(root)
    assert lay.ids_on_disk("val") == lay.ids_on_disk("train") == [f"{i:06d}" for i in range(6)]
    drive = tmp_path / "dc" / "val" / "2011_09_26_drive_0001_sync"
    sp = drive / "proj_depth" / "velodyne_raw" / "image_02"
    sp.mkdir(parents=True)
    (drive / "image_02" / "data").mkdir(parents=True)
    files.write_depth_png(sp / "0000000000.png", np.ones((8, 8), np.float32))
    files.write_depth_png(sp / f".0000000001.{HOST_TAG}-1.abcdefgh.tmp.png", np.ones((8, 8), np.float32))
    names = [f.name for f in layouts.DepthCompletionLayout(tmp_path / "dc").frames("val")]
    assert names == ["2011_09_26_drive_0001_sync/0000000000"]
