"""``pipeline data check``: accepts the real samples, names each malformed file in one line, exit code 2."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest

from pipeline.cli import main
from pipeline.kitti.check import check_tree

from .test_layouts import make_depth_tree


def test_real_object_tree_passes(kitti_samples, capsys):
    assert main(["data", "check", str(kitti_samples / "object")]) == 0
    out = capsys.readouterr().out
    assert "KITTI object layout" in out
    assert "val: frames with files: 4" in out and "train: frames with files: 2" in out
    assert "val: listed without files: 3765" in out and "training: frames on disk: 6" in out
    assert out.strip().endswith("OK")


def test_real_odometry_tree_passes(kitti_samples):
    (rep,) = check_tree(kitti_samples / "odometry")
    assert rep.ok and rep.counts["pose files"] == 11


@pytest.fixture
def object_tree(tmp_path, kitti_samples):
    src = kitti_samples / "object"
    root = tmp_path / "object"
    for sub in ("calib", "image_2", "label_2", "velodyne"):
        (root / "training" / sub).mkdir(parents=True)
        for fid in ("000001", "000002"):
            ext = {"calib": "txt", "label_2": "txt", "image_2": "png", "velodyne": "bin"}[sub]
            shutil.copy(src / "training" / sub / f"{fid}.{ext}", root / "training" / sub / f"{fid}.{ext}")
    (root / "ImageSets").mkdir()
    (root / "ImageSets" / "val.txt").write_text("000001\n000002\n000003\n")
    (root / "unrelated").mkdir()
    (root / "unrelated" / "junk.bin").write_bytes(b"123")
    return root


def _one_problem(capsys, argv, needle):
    assert main(argv) == 2
    out = capsys.readouterr().out.strip().splitlines()
    problems = [line for line in out if needle in line]
    assert len(problems) == 1, out
    assert out[-1] == "1 problem(s)"
    return problems[0]


def test_clean_copy_passes_and_counts_missing_ids(object_tree, capsys):
    assert main(["data", "check", str(object_tree)]) == 0
    out = capsys.readouterr().out
    assert "val: frames with files: 2" in out and "val: listed without files: 1" in out


def test_truncated_bin(object_tree, capsys):
    p = object_tree / "training" / "velodyne" / "000002.bin"
    p.write_bytes(p.read_bytes()[:-5])
    line = _one_problem(capsys, ["data", "check", str(object_tree)], "000002.bin")
    assert line.startswith(str(p)) and "truncated" in line


def test_calib_missing_p2(object_tree, capsys):
    p = object_tree / "training" / "calib" / "000001.txt"
    p.write_text("\n".join(x for x in p.read_text().splitlines() if not x.startswith("P2")))
    line = _one_problem(capsys, ["data", "check", str(object_tree)], "000001.txt")
    assert line == f"{p}: calibration key 'P2' missing"


def test_label_with_14_columns(object_tree, capsys):
    p = object_tree / "training" / "label_2" / "000002.txt"
    lines = p.read_text().splitlines()
    lines[0] = " ".join(lines[0].split()[:14])
    p.write_text("\n".join(lines) + "\n")
    line = _one_problem(capsys, ["data", "check", str(object_tree)], "label_2")
    assert line == f"{p}: label line 1 has 14 columns, expected 15"


def test_8bit_depth_png(tmp_path, kitti_samples, capsys):
    drive = make_depth_tree(tmp_path, kitti_samples)
    p = drive / "proj_depth" / "groundtruth" / "image_02" / "0000000006.png"
    cv2.imwrite(str(p), np.zeros((8, 16), np.uint8))
    line = _one_problem(capsys, ["data", "check", str(tmp_path)], "0000000006.png")
    assert line.startswith(str(p)) and "16-bit" in line and "8-bit" in line


def test_depth_tree_passes(tmp_path, kitti_samples):
    make_depth_tree(tmp_path, kitti_samples)
    (rep,) = check_tree(tmp_path)
    assert rep.ok, rep.problems
    assert rep.counts["val: frames"] == 2 and rep.counts["val: with groundtruth"] == 2


def test_not_a_kitti_tree(tmp_path, capsys):
    assert main(["data", "check", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {tmp_path}: no KITTI layout recognised")
