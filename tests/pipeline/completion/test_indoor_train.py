"""The indoor frame source of the completion trainer: its learning curve, checkpoints and resume rule."""

from __future__ import annotations

import csv
import json
import logging

import numpy as np
import pytest
import torch

from pipeline.completion.indoor import protocol_frame, score_indoor_frame
from pipeline.completion.indoor_train import IndoorFrames
from pipeline.completion.train import LOSS_BASE_COLUMNS, train_completion
from pipeline.config.completion import CompletionConfig
from pipeline.config.indoor import IndoorConfig
from pipeline.torchutil import load_checkpoint

from .test_indoor_dataset import frame


def tiny(**kw) -> CompletionConfig:
    base = dict(width=0.05, crop_h=32, crop_w=64, top_crop=0, batch_size=2, epochs=1, holdout_eval_frames=2,
                bn_recompute_batches=1, min_depth_m=0.1, device="cpu")
    base.update(kw)
    return CompletionConfig(**base)


@pytest.fixture
def frames():
    return [frame(f"{s}/{k}", 0.3 * i) for i, (s, k) in enumerate([("a", 1), ("a", 2), ("b", 1), ("c", 1)])]


def test_learning_curve_on_held_out_scenes(frames, tmp_path, one_torch_thread):
    indoor = IndoorConfig(holdout_frames=1, holdout_samples=200)
    out = tmp_path / "run"
    res = train_completion(frames, tiny(epochs=2), out, seed=1, data_label="arrays",
                           source=IndoorFrames(indoor, "denselidar"))
    rows = list(csv.DictReader((out / "loss.csv").open()))
    assert list(rows[0]) == [*LOSS_BASE_COLUMNS, "holdout_rmse_m", "holdout_rel", "holdout_delta1"]
    assert [int(r["epoch"]) for r in rows] == [0, 1] and all(0 < float(r["holdout_rmse_m"]) < 5 for r in rows)
    meta = load_checkpoint(res.weights)["meta"]
    assert meta["method"] == "denselidar" and meta["indoor"]["protocol"] == "paper"
    assert meta["indoor"]["train_samples_max"] == 10000 and meta["min_depth_m"] == 0.1
    assert meta["train_settings"]["frames"] == 3  # scene c is held out
    # the bar of the curve: the pseudo depth on the held-out frame at 200 points, recomputed here
    ref = json.loads((out / "holdout_pseudo.json").read_text())
    assert ref["frames"] == ["c/1"]
    rgb, depth = protocol_frame(*frames[3].read(), "paper")
    direct = score_indoor_frame(rgb, depth, 0, (200,), {})["pseudo"]["200"]
    assert ref["rmse_m"] == pytest.approx(direct["rmse_m"], rel=1e-12) and ref["delta1"] == direct["delta1"]
    assert (out / "loss.png").stat().st_size > 1000


def test_the_baseline_trains_on_depth_alone(frames, tmp_path, one_torch_thread):
    cfg = tiny(rectification=False, structural_loss=False, residual=False)
    train_completion(frames, cfg, tmp_path / "dcu", seed=1, source=IndoorFrames(IndoorConfig(holdout_frames=1), "dcu"))
    row = next(csv.DictReader((tmp_path / "dcu" / "loss.csv").open()))
    assert float(row["loss"]) == pytest.approx(float(row["l_depth"]), rel=1e-6)
    meta = load_checkpoint(tmp_path / "dcu" / "model.pt")["meta"]
    assert meta["method"] == "dcu" and not meta["residual"] and meta["depth_input"] == "sparse_mask"


def test_resume_only_under_the_same_indoor_settings(frames, tmp_path, caplog, one_torch_thread):
    out = tmp_path / "run"
    src = IndoorFrames(IndoorConfig(holdout_frames=1))
    train_completion(frames, tiny(), out, seed=0, source=src)
    first = (out / "loss.csv").read_text().splitlines()
    train_completion(frames, tiny(epochs=2), out, seed=0, source=src)  # same settings: only epoch 1 runs
    again = (out / "loss.csv").read_text().splitlines()
    assert again[:2] == first and [r.split(",")[0] for r in again[1:]] == ["0", "1"]
    with caplog.at_level(logging.INFO, logger="pipeline"):  # another sample range: starts over
        train_completion(frames, tiny(epochs=2), out, seed=0,
                         source=IndoorFrames(IndoorConfig(holdout_frames=1, train_samples_max=5000)))
    assert any("starting over" in r.getMessage() and "indoor" in r.getMessage() for r in caplog.records)
    assert load_checkpoint(out / "model.pt")["meta"]["indoor"]["train_samples_max"] == 5000
    # the protocol is a training setting too
    src_ma = IndoorFrames(IndoorConfig(holdout_frames=1), protocol="ma")
    assert src_ma.settings(tiny(), 0, frames)["indoor"]["protocol"] == "ma"
    assert src_ma.settings(tiny(), 0, frames) != src.settings(tiny(), 0, frames)


def test_no_held_out_frames(frames, tmp_path, one_torch_thread):
    train_completion(frames, tiny(), tmp_path / "r", seed=0, source=IndoorFrames(IndoorConfig(holdout_frames=0)))
    row = next(csv.DictReader((tmp_path / "r" / "loss.csv").open()))
    assert row["holdout_rmse_m"] == "nan" and not (tmp_path / "r" / "holdout_pseudo.json").exists()
    assert np.isfinite(float(row["loss"])) and torch.get_num_threads() == 1
