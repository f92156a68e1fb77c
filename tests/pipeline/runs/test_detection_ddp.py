"""``pipeline train detection`` under torchrun: two CPU processes with Gloo, held-out stopping, one set of weights."""

from __future__ import annotations

import os
import subprocess

import pytest

from detection.train import read_checkpoint
from pipeline.runs.detection import detector_name


@pytest.mark.slow
def test_two_process_gloo_training_with_a_held_out_frame(tree, tmp_path, torchrun_two):
    out = tmp_path / "out"
    # the sample tree's train split is frames 000000 and 000003: 000003 is held out
    sets = {"width": 0.125, "n_points": 64, "m_points": 32, "seeds": "[0]", "holdout_frames": 1, "epochs": 3,
            "patience": 1, "min_epochs": 1, "batch_size": 4, "device": "cpu"}
    cmd = [*torchrun_two, "train", "detection", "--input", "sparse", "--data", str(tree), "--out", str(out)]
    for k, v in sets.items():
        cmd += ["--set", f"detection.{k}={v}"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    weights = out / "detection" / "weights" / "sparse" / f"{detector_name(0)}.pt"
    meta = read_checkpoint(weights)["meta"]
    history = meta["history"]
    assert 1 <= len(history) <= 3 and all("holdout_loss" in h for h in history)
    assert meta["extra"]["holdout_frames"] == 1 and meta["extra"]["frames"] == 1
    assert meta["epoch"] == meta["extra"]["best_epoch"]
    # each epoch's weights were written once (rank 0), and the exported weights are the kept epoch's
    epochs = sorted((out / "detection" / "train" / "sparse" / "seed0" / "epochs").glob("*.pt"))
    assert len(epochs) == len(history)
    kept = read_checkpoint(epochs[meta["epoch"]])["model"]
    exported = read_checkpoint(weights)["model"]
    assert all((kept[k] == exported[k]).all() for k in kept)
