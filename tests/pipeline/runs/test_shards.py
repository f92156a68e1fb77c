"""``--shard i/N`` then the merge (the same command unsharded) leave the bytes of one unsharded run.

The stage is ``pipeline run completion`` (predictions, per-frame records, summary, tables, figures) on five
val frames with a unit whose residual head is random (its predictions depend on the network). Compared: every
file below ``<out>/completion/val`` except ``run.log`` and the prediction stage's ``manifest.json`` (both hold
timestamps). The speed figures are timings, so these runs take ``--speed-runs 0`` and summary.json / summary.md
are compared whole.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from pipeline.cli import main
from pipeline.completion.model import DCU
from pipeline.kitti import files
from pipeline.torchutil import save_checkpoint

SKIP = ("run.log", "manifest.json")
DRIVE = "2011_09_26_drive_0001_sync"


@pytest.fixture
def five_frames(depth_tree):
    """The fixture's two val frames and three more of other content (scaled depths, shifted RGB)."""
    drive = depth_tree / "val" / DRIVE
    for k, scale in enumerate((0.7, 1.3, 0.9)):
        src, dst = f"{k % 2:010d}.png", f"{k + 2:010d}.png"
        for sub in ("proj_depth/velodyne_raw/image_02", "proj_depth/groundtruth/image_02"):
            files.write_depth_png(drive / sub / dst, scale * files.read_depth_png(drive / sub / src))
        rgb = files.read_image(drive / "image_02" / "data" / src)
        files.write_image(drive / "image_02" / "data" / dst, np.roll(rgb, 7 * (k + 1), axis=1))
    return depth_tree


@pytest.fixture
def random_unit(tmp_path):
    torch.manual_seed(3)
    m = DCU(width=0.05)
    torch.nn.init.normal_(m.head.weight, std=0.05)  # a residual that is not zero: the network shapes the output
    p = tmp_path / "random.pt"
    save_checkpoint(p, m, {**m.hparams, "rectification": True, "rectify_threshold_m": 1.0})
    return p


def output_hashes(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and p.name not in SKIP}


def test_three_shards_then_the_merge_equal_one_unsharded_run(five_frames, random_unit, tmp_path, capsys,
                                                              one_torch_thread):
    argv = ["run", "completion", "--split", "val", "--data", str(five_frames), "--weights", str(random_unit),
            "--speed-runs", "0"]
    sharded, whole = tmp_path / "sharded", tmp_path / "whole"
    records = sharded / "completion" / "val" / "pred" / ".frames"
    done = []
    for i in range(3):
        assert main([*argv, "--out", str(sharded), "--shard", f"{i}/3"]) == 0
        done.append(len(list(records.glob("*.json"))))
        if i < 2:
            assert not (sharded / "completion" / "val" / "summary.json").exists()
    assert done == [2, 4, 5]  # frames 0,3 | 1,4 | 2: each shard computed only its own
    assert "frames of other shards still to predict" in capsys.readouterr().out
    pred = sharded / "completion" / "val" / "pred"
    before = {p: p.stat().st_mtime_ns for p in pred.rglob("*.png")}
    assert main([*argv, "--out", str(sharded)]) == 0  # the merge: every frame cached, only the summary is written
    assert {p: p.stat().st_mtime_ns for p in pred.rglob("*.png")} == before  # nothing predicted again
    assert main([*argv, "--out", str(whole)]) == 0
    a, b = output_hashes(sharded / "completion" / "val"), output_hashes(whole / "completion" / "val")
    pngs = [k for k in a if k.startswith("pred/dense/") and k.endswith(".png")]
    assert len(pngs) == 5 and len(set(a[k] for k in pngs)) == 5  # five different predictions
    assert {"summary.json", "summary.md", "pred/stage.json", "figures/depth_maps.png"} <= set(a)
    assert len([k for k in a if k.startswith("pred/.frames/")]) == 5
    assert a == b
    summary = json.loads((sharded / "completion" / "val" / "summary.json").read_text())
    assert summary["frames"] == 5 and summary["speed"]["figures"] == {}
