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


# ----------------------------------------------------------------------------------------- raw
RAW_DRIVE = "2011_09_26_drive_0001_sync"


def make_raw_date(root, kitti_samples, fids=("000001", "000002"), drive=RAW_DRIVE):
    """A KITTI raw date folder ``root/2011_09_26``: one drive of real object frames (``fids`` as 0000000000, ...)
    with the calibration of 000001 written as raw files in the date folder."""
    import shutil

    t = kitti_samples / "object" / "training"
    d = root / drive[:10] / drive
    (d / "image_02" / "data").mkdir(parents=True)
    (d / "velodyne_points" / "data").mkdir(parents=True)
    for i, fid in enumerate(fids):
        shutil.copyfile(t / "image_2" / f"{fid}.png", d / "image_02" / "data" / f"{i:010d}.png")
        shutil.copyfile(t / "velodyne" / f"{fid}.bin", d / "velodyne_points" / "data" / f"{i:010d}.bin")
    c = calib.read_object_calib(t / "calib" / "000001.txt")
    calib.write_raw_calib(d.parent / "calib_cam_to_cam.txt", d.parent / "calib_velo_to_cam.txt", c, (1242, 375))
    return d


def test_raw_layout_from_a_drive_a_date_and_a_folder_of_dates(kitti_samples, tmp_path):
    drive = make_raw_date(tmp_path / "raw", kitti_samples, fids=("000001", "000002", "000003"))
    (drive / "velodyne_points" / "data" / "0000000002.bin").unlink()  # an image without its scan
    (drive / "velodyne_points" / "data" / "0000000003.bin").write_bytes(b"")  # and a scan without its image
    date = drive.parent
    for root in (drive, date, date.parent):
        lay = layouts.RawLayout(root)
        assert lay.drives() == [drive]
        assert layouts.detect_layout(root) == "raw"
    frames = layouts.RawLayout(date).frames(drive)
    assert [f.name for f in frames] == [f"{RAW_DRIVE}/{i:010d}" for i in range(4)]
    assert frames[0].image == drive / "image_02" / "data" / "0000000000.png"
    assert frames[0].velodyne == drive / "velodyne_points" / "data" / "0000000000.bin"
    assert (frames[1].drive, frames[1].frame) == (RAW_DRIVE, "0000000001")
    assert [f.missing for f in frames] == [[], [], [frames[2].velodyne], [frames[3].image]]
    assert frames[0].calib == (date / "calib_cam_to_cam.txt", date / "calib_velo_to_cam.txt")
    # a calibration file inside the drive folder is preferred to the one above it
    (drive / "calib_velo_to_cam.txt").write_text((date / "calib_velo_to_cam.txt").read_text())
    assert layouts.RawLayout(drive).calib(drive) == (date / "calib_cam_to_cam.txt", drive / "calib_velo_to_cam.txt")


def test_raw_layout_is_not_taken_for_another_layout(kitti_samples, tmp_path):
    drive = make_depth_tree(tmp_path / "dc", kitti_samples)  # a depth-completion drive: proj_depth and image_02/data
    assert not layouts.RawLayout.is_drive(drive)
    with pytest.raises(DataError, match="no drive folder"):
        layouts.RawLayout(drive.parent)
    # a KITTI root holding raw/<date>/... is not itself a raw tree (check_tree then finds raw/ below it)
    make_raw_date(tmp_path / "kitti" / "raw", kitti_samples)
    with pytest.raises(DataError, match="no KITTI layout recognised"):
        layouts.detect_layout(tmp_path / "kitti")
    assert layouts.find_layout(tmp_path / "kitti", "raw") == tmp_path / "kitti" / "raw"


def test_raw_missing_calibration_is_named(kitti_samples, tmp_path):
    drive = make_raw_date(tmp_path, kitti_samples)
    (drive.parent / "calib_velo_to_cam.txt").unlink()
    with pytest.raises(DataError, match="raw calibration file not found") as e:
        layouts.RawLayout(drive).frames(drive)
    assert e.value.path == str(drive.parent / "calib_velo_to_cam.txt")


def test_data_check_reports_a_raw_tree(kitti_samples, tmp_path):
    from pipeline.kitti.check import check_tree

    drive = make_raw_date(tmp_path / "kitti" / "raw", kitti_samples, fids=("000001", "000002", "000003"))
    (drive / "velodyne_points" / "data" / "0000000001.bin").unlink()
    (rep,) = check_tree(tmp_path / "kitti")
    assert (rep.kind, rep.root, rep.ok) == ("raw", tmp_path / "kitti" / "raw", True)
    assert rep.counts == {"drives": 1, f"{RAW_DRIVE}: frames": 3, f"{RAW_DRIVE}: without a scan": 1,
                          f"{RAW_DRIVE}: without an image": 0}
    assert "0000000001.bin" in rep.notes[0]
    # a truncated scan, a key missing from cam_to_cam and an image of another size: each named
    bad_scan = drive / "velodyne_points" / "data" / "0000000002.bin"
    bad_scan.write_bytes(bad_scan.read_bytes()[:16 * 100 + 3])
    c2c = drive.parent / "calib_cam_to_cam.txt"
    c2c.write_text("".join(ln + "\n" for ln in c2c.read_text().splitlines() if not ln.startswith("R_rect_00")))
    small = drive / "image_02" / "data" / "0000000002.png"
    files.write_image(small, np.zeros((370, 1224, 3), np.uint8))
    (rep,) = check_tree(drive.parent)
    got = dict(rep.problems)
    assert set(got) == {str(bad_scan), str(c2c), str(small)}
    assert "truncated" in got[str(bad_scan)] and "R_rect_00" in got[str(c2c)] and "1224x370" in got[str(small)]
