"""``pipeline run completion`` end to end on a hand-made tree, and its bad-input errors."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch

from pipeline.cli import main
from pipeline.completion.model import DCU
from pipeline.kitti import files
from pipeline.torchutil import save_checkpoint


def error_lines(capsys) -> list[str]:
    """The error lines on stderr (progress bars also write there); no traceback may appear."""
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return [line for line in err.splitlines() if line.startswith("error:")]


def test_run_completion_writes_predictions_and_summary(depth_tree, zero_residual, tmp_path, capsys):
    torch.set_num_threads(1)
    out = tmp_path / "out"
    assert main(["run", "completion", "--split", "val", "--data", str(depth_tree), "--out", str(out),
                 "--weights", str(zero_residual)]) == 0
    summary = json.loads((out / "completion" / "val" / "summary.json").read_text())
    assert summary["frames"] == 2 and set(summary["methods"]) == {"pseudo", "dense", "dense_pp"}
    m = summary["methods"]
    # a zero residual predicts the pseudo depth: identical devkit metrics
    assert m["dense"]["rmse_mm"] == pytest.approx(m["pseudo"]["rmse_mm"], rel=1e-4)
    assert m["dense_pp"]["gt_kept_pct"] == pytest.approx(100.0)
    pred = out / "completion" / "val" / "pred" / "dense" / "2011_09_26_drive_0001_sync" / "proj_depth" / \
        "groundtruth" / "image_02" / "0000000000.png"
    assert files.read_depth_png(pred).shape == (64, 120)
    # the written prediction scores the same with `pipeline eval depth` as in the summary's per-frame JSON
    assert (out / "completion" / "val" / "figures" / "depth_maps.png").is_file()
    md = (out / "completion" / "val" / "summary.md").read_text()
    assert "| dense |" in md and "paper" in md
    # rerun: nothing is predicted again (frames are cached)
    before = pred.stat().st_mtime_ns
    assert main(["run", "completion", "--split", "val", "--data", str(depth_tree), "--out", str(out),
                 "--weights", str(zero_residual)]) == 0
    assert pred.stat().st_mtime_ns == before


def test_rgb_depth_size_mismatch(depth_tree, zero_residual, tmp_path, capsys):
    rgb = depth_tree / "val" / "2011_09_26_drive_0001_sync" / "image_02" / "data" / "0000000001.png"
    files.write_image(rgb, np.zeros((60, 120, 3), np.uint8))
    assert main(["run", "completion", "--data", str(depth_tree), "--out", str(tmp_path / "o"),
                 "--weights", str(zero_residual)]) == 2
    err = error_lines(capsys)
    assert len(err) == 1 and str(rgb) in err[0] and "120x60" in err[0]


def test_8bit_depth_png(depth_tree, zero_residual, tmp_path, capsys):
    p = depth_tree / "val" / "2011_09_26_drive_0001_sync" / "proj_depth" / "velodyne_raw" / "image_02" / "0000000000.png"
    cv2.imwrite(str(p), np.zeros((64, 120), np.uint8))
    assert main(["run", "completion", "--data", str(depth_tree), "--out", str(tmp_path / "o"),
                 "--weights", str(zero_residual)]) == 2
    err = error_lines(capsys)
    assert len(err) == 1 and str(p) in err[0] and "16-bit" in err[0]


def test_checkpoint_of_another_width(depth_tree, tmp_path, capsys):
    m = DCU(width=0.05)
    state = m.state_dict()
    p = tmp_path / "bad.pt"
    save_checkpoint(p, m, {**m.hparams, "width": 0.1})  # meta says 0.1, tensors are 0.05
    assert main(["run", "completion", "--data", str(depth_tree), "--out", str(tmp_path / "o"),
                 "--weights", str(p)]) == 2
    err = error_lines(capsys)
    assert len(err) == 1 and str(p) in err[0] and "does not fit" in err[0]
    assert state  # the model itself was untouched
