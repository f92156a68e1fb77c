"""Training: augmentation keeps points and box consistent, checkpoints load with weights_only, resume only under
the same settings, the global batch, the `train detection` arguments."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest
import torch

from detection.boxes import box_corners_torch, class_to_angle, class_to_size
from detection.frustum import FrustumSet
from detection.train import (
    FrustumDataset,
    TrainConfig,
    epoch_batches,
    load_model,
    read_checkpoint,
    save_checkpoint,
    train,
    training_settings,
)
from pipeline.errors import DataError
from pipeline.torchutil import DistEnv, training_hash


@pytest.fixture(autouse=True)
def _one_thread(one_torch_thread):
    """Torch on one thread (the shared fixture), for every test here."""


def _labelled_set(rng, f=24, n=64) -> FrustumSet:
    """Frustums straight ahead (rot_angle 0) with a box at 10-30 m and points: half on the box, half behind."""
    types = np.array(["Car", "Pedestrian", "Cyclist"] * (f // 3), "<U16")
    hwl = np.array([[1.5, 1.6, 3.9], [1.75, 0.66, 0.84], [1.74, 0.6, 1.76]])[np.arange(f) % 3]
    loc = np.stack([rng.uniform(-1, 1, f), np.full(f, 1.6), rng.uniform(10, 30, f)], axis=1)
    ry = rng.uniform(-np.pi, np.pi, f)
    pts = np.zeros((f, n, 4), np.float32)
    lab = np.zeros((f, n), np.uint8)
    for i in range(f):
        c = loc[i] - [0, hwl[i, 0] / 2, 0]
        pts[i, : n // 2, :3] = c + rng.uniform(-0.3, 0.3, (n // 2, 3))
        pts[i, n // 2:, :3] = c + [0, 0, 8] + rng.uniform(-2, 2, (n - n // 2, 3))
        lab[i, : n // 2] = 1
    box3d = np.concatenate([hwl, loc, ry[:, None]], axis=1)
    return FrustumSet(np.arange(f), types, np.tile([100.0, 100, 200, 200], (f, 1)), np.zeros(f), pts,
                      np.ones((f, n), bool), lab, np.ones(f), box3d, np.full(f, n))


def _corners(item):
    heading = class_to_angle(np.array([item["heading_class"]]), np.array([item["heading_residual"]]))
    size = class_to_size(np.array([item["size_class"]]), item["size_residual"][None])
    return box_corners_torch(torch.tensor(item["center"][None], dtype=torch.float64),
                             torch.tensor(heading), torch.tensor(size)).numpy()[0]


def test_flip_and_shift_keep_box_and_points_together(rng):
    fs = _labelled_set(rng)
    cfg = TrainConfig(n_points=64, flip=True, shift=True)
    plain = FrustumDataset(fs, augment=False, cfg=cfg)
    aug = FrustumDataset(fs, augment=True, cfg=cfg)
    flipped = 0
    for i in range(len(fs)):
        a, b = plain[i], aug[i]
        dz = b["center"][2] - a["center"][2]
        assert abs(dz) <= 0.2 * np.hypot(a["center"][0], a["center"][2]) + 1e-5
        sign = np.sign(b["center"][0] * a["center"][0]) if abs(a["center"][0]) > 1e-3 else 1.0
        mirror = np.array([sign, 1, 1])
        flipped += sign < 0
        np.testing.assert_allclose(b["points"][:, :3], a["points"][:, :3] * mirror + [0, 0, dz], atol=1e-4)
        # the augmented box is the mirrored / shifted box: same corner set
        want = _corners(a) * mirror + [0, 0, dz]
        got = _corners(b)
        d = np.linalg.norm(got[:, None, :] - want[None, :, :], axis=2).min(axis=1)
        assert np.all(d < 1e-4)
    assert 0 < flipped < len(fs)


def test_fill_dropout_shows_filled_frustums_as_the_scan_alone(rng):
    """fill_dropout 1: every frustum with depth-map points and >= fill_dropout_min_points scan points becomes its
    scan points (each at least once, drawn up to N) with their own seg labels; the rest are untouched."""
    fs = _labelled_set(rng, f=24, n=64)
    n = fs.n_points
    scan_counts = np.array([64, 3, 10, 40] * 6)  # all scan, too few to stand alone, few, most
    from_sparse = np.arange(n)[None, :] < scan_counts[:, None]
    pts = fs.points_rect.copy()
    pts[..., 3] = np.arange(n) / n  # the intensity channel carries each point's index
    seg = (np.arange(n)[None, :] % 3 == 0).astype(np.uint8).repeat(len(fs), 0)
    fs = dataclasses.replace(fs, points_rect=pts, from_sparse=from_sparse, seg_label=seg)
    cfg = TrainConfig(n_points=n, flip=False, shift=False, fill_dropout=1.0, fill_dropout_min_points=5)
    plain = FrustumDataset(fs, augment=False, cfg=cfg)
    aug = FrustumDataset(fs, augment=True, cfg=cfg)
    b = aug.batch(np.arange(len(fs)))
    ref = plain.batch(np.arange(len(fs)))
    for i, s in enumerate(scan_counts):
        ids = np.rint(b["points"][i, :, 3].numpy() * n).astype(int)
        if s in (64, 3):
            assert torch.equal(b["points"][i], ref["points"][i]) and torch.equal(b["mask_label"][i], ref["mask_label"][i])
            continue
        assert ids.max() < s and set(ids) == set(range(s))  # scan points only, every one of them
        np.testing.assert_array_equal(b["mask_label"][i].numpy(), (ids % 3 == 0).astype(int))
        # each point keeps its coordinates: the row is a gather of the plain row
        np.testing.assert_array_equal(b["points"][i].numpy(), ref["points"][i].numpy()[ids])
    # a share p of the eligible frustums, drawn anew each epoch
    half = FrustumDataset(fs, augment=True, cfg=dataclasses.replace(cfg, fill_dropout=0.5))
    shown = []
    for epoch in range(20):
        half.set_epoch(epoch)
        out = half.batch(np.arange(len(fs)))
        shown.append([bool((out["points"][i, :, 3] < s / n - 1e-6).all()) for i, s in enumerate(scan_counts)
                      if s in (10, 40)])
    shown = np.array(shown)
    assert 0.4 < shown.mean() < 0.6 and not (shown == shown[0]).all()
    # the scan's own frustums (every point from the scan): fill dropout changes nothing
    scan_only = FrustumDataset(_labelled_set(np.random.default_rng(3)), augment=True, cfg=cfg)
    base = FrustumDataset(_labelled_set(np.random.default_rng(3)), augment=True, cfg=dataclasses.replace(cfg, fill_dropout=0.0))
    for key, value in scan_only.batch(np.arange(24)).items():
        assert torch.equal(value, base.batch(np.arange(24))[key]), key


def test_training_checkpoints_and_resume(tmp_path, rng):
    fs = _labelled_set(rng)
    cfg = TrainConfig(width=0.25, n_points=64, n_object_points=32, epochs=2, batch_size=8, decay_every=1)
    r = train(fs, cfg, tmp_path)
    assert r.epochs_run == 2 and [h["epoch"] for h in r.history] == [0, 1]
    assert r.history[1]["lr"] == pytest.approx(5e-4)
    meta = read_checkpoint(tmp_path / "last.pt")["meta"]  # torch.load(weights_only=True) inside
    assert meta["epoch"] == 1 and meta["classes"] == ["Car", "Pedestrian", "Cyclist"]
    assert meta["model_config"]["width"] == 0.25
    # the returned model is the moving average of the weights (epochs/001.pt), last.pt the trained weights
    model, _ = load_model(tmp_path / "epochs" / "001.pt")
    assert not model.training
    for k, v in model.state_dict().items():
        torch.testing.assert_close(v, r.model.state_dict()[k])
    live = read_checkpoint(tmp_path / "last.pt")["model"]
    assert any(not torch.equal(live[k], v) for k, v in model.state_dict().items() if v.is_floating_point())
    from pipeline.torchutil import load_checkpoint

    assert load_checkpoint(tmp_path / "ema.pt")["meta"] == {"epoch": 1, "steps": 6}  # 24 frustums / 8, 2 epochs
    r2 = train(fs, TrainConfig(width=0.25, n_points=64, n_object_points=32, epochs=3, batch_size=8,
                               decay_every=1), tmp_path)
    assert r2.epochs_run == 1 and [h["epoch"] for h in r2.history] == [0, 1, 2]
    assert r2.history[0] == r.history[0]
    # the average resumed with the training (its step count goes on), not started again from the live weights
    assert load_checkpoint(tmp_path / "ema.pt")["meta"] == {"epoch": 2, "steps": 9}


def test_bad_checkpoints_and_inputs(tmp_path, rng):
    with pytest.raises(DataError, match="not found"):
        read_checkpoint(tmp_path / "none.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"garbage")
    with pytest.raises(DataError) as e:
        read_checkpoint(junk)
    assert e.value.path == str(junk)
    other = tmp_path / "other.pt"
    torch.save({"model": {}, "meta": {"kind": "dcu"}}, other)
    with pytest.raises(DataError, match="F-PointNet"):
        read_checkpoint(other)
    fs = _labelled_set(rng, f=6)
    cars = fs.select(fs.types == "Car")
    cfg = TrainConfig(width=0.25, n_points=64, n_object_points=32, epochs=1, batch_size=2, classes=("Car",))
    train(cars, cfg, tmp_path / "car")
    with pytest.raises(DataError, match="Pedestrian"):
        load_model(tmp_path / "car" / "last.pt")  # a checkpoint lacking classes
    with pytest.raises(DataError, match="points"):
        train(fs, TrainConfig(n_points=1024, epochs=1))
    with pytest.raises(DataError):
        train(fs.select(np.zeros(6, bool)), TrainConfig(n_points=64, epochs=1))


def _tiny(**kw) -> TrainConfig:
    base = dict(width=0.25, n_points=64, n_object_points=32, epochs=1, batch_size=8, device="cpu")
    base.update(kw)
    return TrainConfig(**base)


def _differs(a: dict, b: dict) -> bool:
    return any(not torch.equal(a[k], b[k]) for k in a)


def test_resume_only_under_the_same_training_settings(tmp_path, rng, caplog):
    fs = _labelled_set(rng, f=12)
    r1 = train(fs, _tiny(), tmp_path)
    w1 = {k: v.clone() for k, v in r1.model.state_dict().items()}
    meta = read_checkpoint(tmp_path / "last.pt")["meta"]
    assert meta["train_settings"]["lr"] == 1e-3 and meta["train_settings"]["frustums_sha256"] == r1.data
    assert "epochs" not in meta["train_settings"] and "device" not in meta["train_settings"]
    # another lr in the same folder after a finished run: trains again from epoch 0
    with caplog.at_level(logging.INFO, logger="pipeline"):
        r2 = train(fs, _tiny(lr=5e-3), tmp_path)
    assert r2.epochs_run == 1 and [h["epoch"] for h in r2.history] == [0]
    assert _differs(w1, read_checkpoint(tmp_path / "last.pt")["model"])
    assert any("(lr 0.001 -> 0.005): starting over" in r.getMessage() for r in caplog.records)
    # same settings, more epochs: resumes at the saved epoch + 1
    r3 = train(fs, _tiny(lr=5e-3, epochs=2), tmp_path)
    assert r3.epochs_run == 1 and [h["epoch"] for h in r3.history] == [0, 1] and r3.history[0] == r2.history[0]
    # only device (and loader workers) differ: resumes with nothing left to do, same weights
    w3 = {k: v.clone() for k, v in r3.model.state_dict().items()}
    r4 = train(fs, _tiny(lr=5e-3, epochs=2, device="auto", num_workers=0), tmp_path)
    assert r4.epochs_run == 0 and not _differs(w3, r4.model.state_dict())
    # other frustums (e.g. another jitter), same settings: starts over
    r5 = train(_labelled_set(np.random.default_rng(7), f=12), _tiny(lr=5e-3, epochs=2), tmp_path)
    assert r5.epochs_run == 2 and r5.data != r1.data


def test_exported_weights_record_the_training_hash(tmp_path, rng):
    fs = _labelled_set(rng, f=6)
    r = train(fs, _tiny(batch_size=3), tmp_path)
    save_checkpoint(tmp_path / "model.pt", r.model, None, 0, _tiny(batch_size=3), r.history, data=r.data)
    a, b = (read_checkpoint(tmp_path / n)["meta"] for n in ("last.pt", "model.pt"))
    assert a["train_hash"] == b["train_hash"] == training_hash(training_settings(_tiny(batch_size=3), r.data))
    assert training_hash(training_settings(_tiny(batch_size=3, epochs=9, device="cuda"), r.data)) == a["train_hash"]


def test_batch_size_is_the_global_batch(rng):
    ds = FrustumDataset(_labelled_set(rng, f=24), cfg=_tiny())
    two = [epoch_batches(ds, _tiny(batch_size=12), DistEnv(r, 2, r), epoch=0) for r in (0, 1)]
    assert [len(i) for i, _ in two[0]] == [6, 6]  # 24 frustums, 12 per rank, 6 per step
    pos = np.concatenate([q for b in two for _, q in b])
    assert sorted(pos.tolist()) == list(range(24))  # the ranks split the epoch's positions
    one = epoch_batches(ds, _tiny(batch_size=12), DistEnv(), epoch=0)
    assert [len(i) for i, _ in one] == [12, 12]
    assert sorted(np.concatenate([i for i, _ in one]).tolist()) == list(range(24))  # a permutation
    with pytest.raises(ValueError, match="below the 2 needed"):
        epoch_batches(ds, _tiny(batch_size=3), DistEnv(0, 2, 0), epoch=0)  # 1 per rank: BatchNorm cannot train


def test_train_detection_offers_no_shard(capsys):
    from pipeline.cli import main

    with pytest.raises(SystemExit) as e:
        main(["train", "detection", "--input", "sparse", "--shard", "0/2"])
    assert e.value.code == 2 and "unrecognized arguments: --shard 0/2" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["train", "detection", "--help"])
    help_text = capsys.readouterr().out
    assert e.value.code == 0 and "--workers" in help_text and "--shard" not in help_text


def test_every_train_config_field_is_a_training_key_or_excluded_on_purpose():
    from dataclasses import fields

    from detection.train import TRAIN_KEYS

    excluded = {"epochs", "device", "num_workers", "patience", "min_delta", "min_epochs", "smooth", "stop_on"}
    assert {f.name for f in fields(TrainConfig)} == set(TRAIN_KEYS) | excluded


def test_holdout_stops_on_a_plateau_and_keeps_the_best_epoch(tmp_path, rng):
    fs = _labelled_set(rng, f=24)
    held = _labelled_set(np.random.default_rng(5), f=9)
    # min_delta 0.9: only a tenfold drop counts as an improvement, so epoch 0 improves and the next two do not
    cfg = _tiny(epochs=8, patience=2, min_delta=0.9, class_balance=1.0, stop_on="loss")
    r = train(fs, cfg, tmp_path, holdout_set=held)
    assert r.epochs_run == 3 and "has not improved" in r.stop_reason
    losses = [h["holdout_loss"] for h in r.history]
    assert all(np.isfinite(losses)) and r.best_epoch == int(np.argmin(losses))
    assert sorted(p.name for p in (tmp_path / "epochs").glob("*.pt")) == ["000.pt", "001.pt", "002.pt"]
    best = read_checkpoint(tmp_path / "epochs" / f"{r.best_epoch:03d}.pt")
    assert best["meta"]["epoch"] == r.best_epoch
    for k, v in r.model.state_dict().items():  # the returned model holds the best epoch's weights
        torch.testing.assert_close(v, best["model"][k])
    # the held-out loss is the mean of the per-class mean losses, in eval mode
    from detection.train import evaluate_loss

    model, _ = load_model(tmp_path / "epochs" / f"{r.best_epoch:03d}.pt")
    per_class = [evaluate_loss(model, held.select(held.types == c), cfg) for c in ("Car", "Pedestrian", "Cyclist")]
    assert evaluate_loss(model, held, cfg) == pytest.approx(np.mean(per_class), rel=1e-5)
    assert r.history[r.best_epoch]["holdout_loss"] == pytest.approx(np.mean(per_class), rel=1e-5)
    assert [r.history[r.best_epoch][f"holdout_{c}"] for c in ("Car", "Pedestrian", "Cyclist")] == pytest.approx(
        per_class, rel=1e-5)
    assert all(0.0 <= h["holdout_box_error"] <= 1.0 for h in r.history)
    # a rerun finds the stopped run and trains nothing more, keeping the same best weights
    r2 = train(fs, cfg, tmp_path, holdout_set=held)
    assert r2.epochs_run == 0 and r2.best_epoch == r.best_epoch
    for k, v in r2.model.state_dict().items():
        torch.testing.assert_close(v, best["model"][k])


def test_the_same_command_trains_the_same_detector(tmp_path, rng):
    fs = _labelled_set(rng, f=24)
    cfg = _tiny(epochs=2, class_balance=0.5)
    a, b = train(fs, cfg).model.state_dict(), train(fs, cfg).model.state_dict()
    c = train(fs, _tiny(epochs=2, class_balance=0.5, seed=1)).model.state_dict()
    assert not _differs(a, b) and _differs(a, c)


def test_box_accuracy_counts_boxes_at_the_kitti_iou(rng):
    from detection.model import FPointNetV1
    from detection.train import BOX_IOU, box_accuracy

    fs = _labelled_set(rng, f=12)
    model = FPointNetV1(0.25, 64, 32)
    acc = box_accuracy(model, fs, _tiny())
    assert set(acc) == {"Car", "Pedestrian", "Cyclist"} and all(0.0 <= v <= 1.0 for v in acc.values())
    # an untrained network finds (almost) no box at IoU 0.7 / 0.5
    assert acc["Car"] <= 0.25 and BOX_IOU == {"Car": 0.7, "Pedestrian": 0.5, "Cyclist": 0.5}


def test_resumed_epochs_get_the_stopping_measure_from_their_weights(tmp_path, rng):
    fs, held = _labelled_set(rng, f=24), _labelled_set(np.random.default_rng(5), f=9)
    r = train(fs, _tiny(epochs=2, stop_on="loss"), tmp_path, holdout_set=held)
    # pretend the records were written before the box error existed
    import torch as _t

    state = _t.load(tmp_path / "last.pt", weights_only=True)
    for h in state["meta"]["history"]:
        for k in [k for k in h if k.startswith("holdout_box")]:
            del h[k]
    _t.save(state, tmp_path / "last.pt")
    r2 = train(fs, _tiny(epochs=3), tmp_path, holdout_set=held)
    assert r2.epochs_run == 1 and all("holdout_box_error" in h for h in r2.history)
    assert [h["holdout_box_error"] for h in r2.history[:2]] == pytest.approx(
        [h["holdout_box_error"] for h in r.history])
