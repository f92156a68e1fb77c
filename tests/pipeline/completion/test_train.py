"""Training: the paper's schedule, checkpoints with resume, loss curves."""

from __future__ import annotations

import csv

import pytest
import torch

from pipeline.completion.train import lr_at_epoch, train_completion
from pipeline.config.completion import CompletionConfig
from pipeline.kitti.layouts import DepthCompletionLayout
from pipeline.torchutil import load_checkpoint


def test_paper_schedule():
    cfg = CompletionConfig()
    assert [lr_at_epoch(cfg, e) for e in (0, 9, 10, 14, 15, 19, 20, 24)] == [
        1e-3, 1e-3, 5e-4, 5e-4, 2.5e-4, 2.5e-4, 1.25e-4, 1.25e-4]


def tiny_cfg(**kw):
    base = dict(width=0.05, crop_h=32, crop_w=64, top_crop=8, batch_size=2, epochs=2, lr=1e-3)
    base.update(kw)
    return CompletionConfig(**base)


def test_train_resume_and_outputs(depth_tree, tmp_path):
    torch.set_num_threads(1)
    frames = DepthCompletionLayout(depth_tree).frames("train")
    out = tmp_path / "run"
    res = train_completion(frames, tiny_cfg(), out, seed=3, data_label="hand-made")
    assert res.weights == out / "model.pt" and res.epochs == 2
    rows = list(csv.DictReader((out / "loss.csv").open()))
    assert [int(r["epoch"]) for r in rows] == [0, 1]
    assert all(float(r["loss"]) > 0 for r in rows) and (out / "loss.png").stat().st_size > 1000
    meta = load_checkpoint(out / "model.pt")["meta"]
    assert meta["width"] == 0.05 and meta["residual"] and meta["seed"] == 3 and meta["data"] == "hand-made"
    # resume: only the missing epoch runs
    train_completion(frames, tiny_cfg(epochs=3), out, seed=3)
    rows = list(csv.DictReader((out / "loss.csv").open()))
    assert [int(r["epoch"]) for r in rows] == [0, 1, 2]


def test_structural_switch_changes_the_loss(depth_tree, tmp_path):
    torch.set_num_threads(1)
    frames = DepthCompletionLayout(depth_tree).frames("train")
    train_completion(frames, tiny_cfg(epochs=1), tmp_path / "a", seed=1)
    train_completion(frames, tiny_cfg(epochs=1, structural_loss=False), tmp_path / "b", seed=1)
    a = next(csv.DictReader((tmp_path / "a" / "loss.csv").open()))
    b = next(csv.DictReader((tmp_path / "b" / "loss.csv").open()))
    # same data and seed, same first-epoch depth term; the total includes the structural terms only in a
    assert float(a["loss"]) == pytest.approx(float(a["l_depth"]) + float(a["l_grad"]) + float(a["l_ssim"]), rel=1e-4)
    assert float(b["loss"]) == pytest.approx(float(b["l_depth"]), rel=1e-6)
