"""Training: the paper's schedule, checkpoints with resume (only under the same settings), loss curves,
the global batch."""

from __future__ import annotations

import csv
import logging
import math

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
    # a kill after epoch 3 was logged but before its last.pt was saved: the resumed run trains epoch 3 again and
    # logs it once, and the training seconds count it once
    logged = (out / "loss.csv").read_text()
    (out / "loss.csv").write_text(logged + "3,0.001,9,9,9,9,1000.00,9999.0" + ",9" * (len(rows[0]) - 8) + "\n")
    res = train_completion(frames, tiny_cfg(epochs=4), out, seed=3)
    rows = list(csv.DictReader((out / "loss.csv").open()))
    assert [int(r["epoch"]) for r in rows] == [0, 1, 2, 3] and float(rows[3]["seconds"]) < 1000
    assert res.seconds == pytest.approx(sum(float(r["seconds"]) for r in rows), abs=0.1)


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


def _loss_epochs(out):
    return [int(r["epoch"]) for r in csv.DictReader((out / "loss.csv").open())]


def _weights(path):
    return load_checkpoint(path)["model"]


def test_resume_only_under_the_same_training_settings(depth_tree, tmp_path, caplog):
    torch.set_num_threads(1)
    frames = DepthCompletionLayout(depth_tree).frames("train")[:2]
    out = tmp_path / "run"
    first = train_completion(frames, tiny_cfg(epochs=1), out, seed=3)
    w1 = _weights(out / "model.pt")
    meta = load_checkpoint(out / "last.pt")["meta"]
    assert meta["train_hash"] == first.train_hash == load_checkpoint(out / "model.pt")["meta"]["train_hash"]
    assert meta["train_settings"]["lr"] == 1e-3 and meta["train_settings"]["seed"] == 3
    assert meta["train_settings"]["frames"] == 2 and "epochs" not in meta["train_settings"]
    assert "device" not in meta["train_settings"] and "pp_mode" not in meta["train_settings"]

    # another lr, same folder, the old run finished: train again from epoch 0, new weights in model.pt
    with caplog.at_level(logging.INFO, logger="pipeline"):
        second = train_completion(frames, tiny_cfg(epochs=1, lr=5e-3), out, seed=3)
    assert _loss_epochs(out) == [0] and math.isfinite(second.final_loss) and second.train_hash != first.train_hash
    w2 = _weights(out / "model.pt")
    assert any(not torch.equal(w1[k], w2[k]) for k in w1)
    assert load_checkpoint(out / "model.pt")["meta"]["train_settings"]["lr"] == 5e-3
    assert any("other training settings (lr 0.001 -> 0.005): starting over" in r.getMessage()
               for r in caplog.records)

    # same settings, more epochs: resumes at saved epoch + 1 (only epoch 1 runs)
    train_completion(frames, tiny_cfg(epochs=2, lr=5e-3), out, seed=3)
    assert _loss_epochs(out) == [0, 1]
    # only the device and post-processing differ: resumes, nothing left to train, weights unchanged
    w3 = _weights(out / "model.pt")
    res = train_completion(frames, tiny_cfg(epochs=2, lr=5e-3, device="cpu", pp_mode="none", loader_workers=0),
                           out, seed=3)
    logged = list(csv.DictReader((out / "loss.csv").open()))
    assert _loss_epochs(out) == [0, 1] and res.final_loss == float(logged[-1]["loss"])  # the run's, not NaN
    assert res.seconds == pytest.approx(sum(float(r["seconds"]) for r in logged))  # its training time, not ~0
    assert all(torch.equal(w3[k], v) for k, v in _weights(out / "model.pt").items())
    # structural_loss switched: starts over although the old run got further
    train_completion(frames, tiny_cfg(epochs=2, lr=5e-3, structural_loss=False), out, seed=3)
    rows = list(csv.DictReader((out / "loss.csv").open()))
    assert [int(r["epoch"]) for r in rows] == [0, 1]
    assert all(float(r["loss"]) == pytest.approx(float(r["l_depth"]), rel=1e-6) for r in rows)  # no L_grad, L_SSIM


def test_fewer_epochs_than_trained_start_over(depth_tree, tmp_path):
    torch.set_num_threads(1)
    frames = DepthCompletionLayout(depth_tree).frames("train")[:2]
    out = tmp_path / "run"
    train_completion(frames, tiny_cfg(epochs=2), out, seed=0)
    train_completion(frames, tiny_cfg(epochs=1), out, seed=0)
    assert _loss_epochs(out) == [0]  # a 2-epoch state is not the 1-epoch model asked for
    assert load_checkpoint(out / "model.pt")["meta"]["epoch"] == 0


def test_batch_size_is_the_global_batch(depth_tree, tmp_path, monkeypatch):
    import pipeline.completion.train as train_mod
    from pipeline.torchutil import DistEnv

    torch.set_num_threads(1)
    seen = []

    def fake_init(device_name):
        return DistEnv(0, 5, 0), torch.device("cpu")

    monkeypatch.setattr(train_mod, "init_distributed", fake_init)

    class Stop(Exception):
        pass

    def fake_loader(data, batch_size, **kw):
        seen.append(batch_size)
        raise Stop

    monkeypatch.setattr(train_mod, "DataLoader", fake_loader)
    monkeypatch.setattr(train_mod, "DistributedSampler", lambda *a, **k: None)
    monkeypatch.setattr(torch.nn.parallel, "DistributedDataParallel", lambda m, **k: m)
    frames = DepthCompletionLayout(depth_tree).frames("train")
    with pytest.raises(Stop):
        train_completion(frames, tiny_cfg(batch_size=12), tmp_path / "a")
    assert seen == [2]  # 12 over 5 ranks: 2 per rank (remainder dropped)
    with pytest.raises(ValueError, match="global batch"):
        train_completion(frames, tiny_cfg(batch_size=4), tmp_path / "b")


def test_every_config_field_is_a_training_key_or_excluded_on_purpose():
    from dataclasses import fields, replace

    from pipeline.config import config_hash
    from pipeline.config.completion import COMPLETION_STAGE_KEYS, COMPLETION_TRAIN_KEYS

    excluded = {"epochs", "loader_workers", "device", "weights", "dcu_weights", "pp_mode", "pp_threshold_m",
                "min_depth_m", "holdout_eval_frames", "input_cache_gib"}
    assert {f.name for f in fields(CompletionConfig)} == set(COMPLETION_TRAIN_KEYS) | excluded
    assert not excluded & set(COMPLETION_TRAIN_KEYS)
    # the training stage of `train completion` / `run ablation`: device and PP reuse it, lr and epochs do not
    c = CompletionConfig()
    h = config_hash(c, COMPLETION_STAGE_KEYS)
    assert config_hash(replace(c, device="cpu", pp_mode="none", pp_threshold_m=3.0, weights="w.pt",
                               dcu_weights="d.pt"), COMPLETION_STAGE_KEYS) == h
    assert config_hash(replace(c, lr=2e-3), COMPLETION_STAGE_KEYS) != h
    assert config_hash(replace(c, epochs=3), COMPLETION_STAGE_KEYS) != h


def test_cached_crops_are_the_crops_read_from_disk(depth_tree):
    from pipeline.completion.dataset import CompletionCrops

    frames = DepthCompletionLayout(depth_tree).frames("train")
    kw = dict(crop_h=32, crop_w=64, top_crop=8, seed=4, crops_per_frame=3)
    disk, mem = CompletionCrops(frames, **kw), CompletionCrops(frames, **kw, cache_gib=1.0)
    assert mem.cached and not disk.cached and len(mem) == len(disk) == 3 * len(frames)
    for epoch in (0, 2):
        disk.set_epoch(epoch)
        mem.set_epoch(epoch)
        for i in range(len(mem)):
            a, b = disk[i], mem[i]
            assert set(a) == {"rgb", "sparse", "pseudo", "gt", "pseudo_gt"} and a["rgb"].dtype == torch.float32
            for k in a:
                torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)
    # a frame's three crops are three windows (or flips): not the same tensor
    mem.set_epoch(0)
    assert not all(torch.equal(mem[0]["gt"], mem[j]["gt"]) for j in (1, 2))
    # too little memory allowed: the same dataset without a cache
    assert not CompletionCrops(frames, **kw, cache_gib=1e-6).cached


def test_holdout_drive_gives_the_learning_curve(depth_tree, tmp_path):
    import json
    import shutil

    from pipeline.completion.dataset import load_frame, prepare_inputs
    from pipeline.completion.train import split_holdout
    from pipeline.eval.depth import depth_errors

    torch.set_num_threads(1)
    src = depth_tree / "train" / "2011_09_26_drive_0001_sync"
    shutil.copytree(src, depth_tree / "train" / "2011_09_26_drive_0002_sync")
    frames = DepthCompletionLayout(depth_tree).frames("train")
    train, held = split_holdout(frames, 1)
    assert len(train) == len(held) == 4 and all(f.name.startswith("2011_09_26_drive_0002_sync/") for f in held)
    out = tmp_path / "run"
    train_completion(frames, tiny_cfg(holdout_drives=1, holdout_eval_frames=2), out, seed=0)
    rows = list(csv.DictReader((out / "loss.csv").open()))
    assert len(rows) == 2 and all(math.isfinite(float(r["holdout_rmse_mm"])) for r in rows)
    assert float(rows[1]["wall_s"]) == pytest.approx(float(rows[0]["seconds"]) + float(rows[1]["seconds"]), abs=0.2)
    meta = load_checkpoint(out / "model.pt")["meta"]
    assert meta["train_settings"]["frames"] == 4 and meta["min_depth_m"] == 2.0  # the held-out drive is not trained on
    # the bar the curve is read against: the pseudo depth's devkit errors on the same two frames, by hand
    ref = json.loads((out / "holdout_pseudo.json").read_text())
    picked = [held[0], held[-1]]
    assert ref["frames"] == [f.name for f in picked]
    errs = []
    for f in picked:
        rgb, sparse, gt = load_frame(f)
        errs.append(depth_errors(prepare_inputs(rgb, sparse, gt).pseudo, gt, fill=True).as_report()["rmse_mm"])
    assert ref["rmse_mm"] == pytest.approx(sum(errs) / 2)
    from pipeline.errors import DataError

    with pytest.raises(DataError, match="leaves nothing to train on"):
        split_holdout(frames, 2)


def test_the_same_command_trains_the_same_weights(depth_tree, tmp_path):
    """Rerunning a training reproduces it: same seed, frames and settings give identical weights on the CPU."""
    torch.set_num_threads(1)
    frames = DepthCompletionLayout(depth_tree).frames("train")
    cfg = tiny_cfg(crops_per_frame=2, input_cache_gib=1.0)
    a = load_checkpoint(train_completion(frames, cfg, tmp_path / "a", seed=5).weights)["model"]
    b = load_checkpoint(train_completion(frames, cfg, tmp_path / "b", seed=5).weights)["model"]
    c = load_checkpoint(train_completion(frames, cfg, tmp_path / "c", seed=6).weights)["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)
