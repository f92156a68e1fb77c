"""``pipeline data check`` on NYUv2: counts per split, one line per bad file, exit code 2; KITTI trees unchanged."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.nyu.check import check_nyu, is_nyu_layout
from pipeline.nyu.layouts import LABELLED_NAME

from .nyu_writers import H, W, labelled_storage, make_ma_tree, write_labelled, write_ma

PIPELINE = Path(sys.executable).parent / "pipeline"


@pytest.fixture
def ma_tree(tmp_path):
    root = tmp_path / "nyudepthv2"
    make_ma_tree(root, {
        "train": {"bedroom_0001": ["00001", "00002", "00003"], "kitchen_0003": ["00001"]},
        "val": {"office_0002": ["00001", "00002"]},
    })
    return root


def _one_problem(capsys, path, needle):
    assert main(["data", "check", str(path)]) == 2
    captured = capsys.readouterr()
    out = captured.out.strip().splitlines()
    problems = [line for line in out[1:] if needle in line]  # out[0] names the layout
    assert len(problems) == 1, out
    assert out[-1] == "1 problem(s)" and captured.err == ""
    return problems[0]


def test_labelled_file_passes_with_its_split(tmp_path, capsys):
    mat = write_labelled(tmp_path / LABELLED_NAME, *labelled_storage(6))
    for given in (mat, tmp_path):
        assert main(["data", "check", str(given)]) == 0
        out = capsys.readouterr().out.splitlines()
        assert out[0] == f"{mat}: NYUv2 labelled layout"
        assert out[1:] == ["  frames: 6", "  train: frames: 4", "  test: frames: 2", "OK"]


def test_ma_tree_passes_with_counts(ma_tree, capsys):
    (ma_tree / "val" / "office_0002" / "readme.h5").write_bytes(b"")
    assert main(["data", "check", str(ma_tree)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"{ma_tree}: NYUv2 ma-h5 layout"
    assert out[1:5] == ["  train: frames: 4", "  train: scenes: 2", "  val: frames: 2", "  val: scenes: 1"]
    assert "ignored" in out[5] and "readme.h5" in out[5] and out[-1] == "OK"


def test_ma_tree_with_float_rgb(ma_tree, capsys):
    p = ma_tree / "train" / "bedroom_0001" / "00002.h5"
    write_ma(p, np.zeros((3, H, W), np.float32), np.zeros((H, W), np.float32))
    line = _one_problem(capsys, ma_tree, "00002.h5")
    assert line == f"{p}: dataset 'rgb' has dtype float32, expected uint8 (channel, row, column, uint8)"


def test_ma_tree_with_truncated_file(ma_tree, capsys):
    p = ma_tree / "val" / "office_0002" / "00002.h5"
    p.write_bytes(p.read_bytes()[:100_000])
    line = _one_problem(capsys, ma_tree, "00002.h5")
    assert line.startswith(f"{p}: truncated HDF5 file")
    (rep,) = check_nyu(ma_tree)
    assert rep.counts["val: frames"] == 2  # listed, but reported


def test_labelled_file_with_untransposed_depths(tmp_path, capsys):
    images, _ = labelled_storage(3)
    mat = write_labelled(tmp_path / LABELLED_NAME, images, np.zeros((3, H, W), np.float32))
    line = _one_problem(capsys, mat, LABELLED_NAME)
    assert line.startswith(f"{mat}: dataset 'depths' has shape (3, 480, 640), expected (N, 640, 480)")


def test_folder_with_both_layouts_gets_two_reports(ma_tree):
    write_labelled(ma_tree / LABELLED_NAME, *labelled_storage(3))
    reps = check_nyu(ma_tree)
    assert [r.kind for r in reps] == ["labelled", "ma_h5"] and all(r.ok for r in reps)
    assert reps[0].counts["test: frames"] == 1 and reps[1].counts["train: frames"] == 4


def test_kitti_depth_tree_still_goes_to_the_kitti_check(tmp_path, capsys):
    (tmp_path / "train" / "2011_09_26_drive_0001_sync" / "proj_depth").mkdir(parents=True)
    assert not is_nyu_layout(tmp_path)
    assert main(["data", "check", str(tmp_path)]) == 0
    assert capsys.readouterr().out.splitlines()[0] == f"{tmp_path}: KITTI depth-completion layout"


@pytest.mark.skipif(not PIPELINE.is_file(), reason="the pipeline entry point is not installed beside python")
def test_cli_truncated_labelled_file_is_one_line_and_exit_code_2(tmp_path):
    mat = write_labelled(tmp_path / LABELLED_NAME, *labelled_storage(2))
    mat.write_bytes(mat.read_bytes()[:1_000_000])
    r = subprocess.run([str(PIPELINE), "data", "check", str(mat)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and r.stderr == ""
    problems = [line for line in r.stdout.splitlines() if line.startswith(str(mat) + ": ") and "layout" not in line]
    assert len(problems) == 1, r.stdout
    assert problems[0].startswith(f"{mat}: truncated HDF5 file: 1000000 bytes on disk, its header says ")
    assert r.stdout.splitlines()[-1] == "1 problem(s)"
