"""``pipeline train completion`` under torchrun: two CPU processes with Gloo give one set of weights."""

from __future__ import annotations

import csv
import os
import subprocess

import pytest

from pipeline.torchutil import load_checkpoint


@pytest.mark.slow
def test_two_process_gloo_training(depth_tree, tmp_path, torchrun_two):
    out = tmp_path / "out"
    cmd = [*torchrun_two, "train", "completion", "--data", str(depth_tree),
           "--out", str(out), "--name", "ddp", "--set", "completion.width=0.05", "--set", "completion.epochs=2",
           "--set", "completion.crop_h=32", "--set", "completion.crop_w=64", "--set", "completion.top_crop=8",
           "--set", "completion.batch_size=4", "--set", "completion.device=cpu"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    run = out / "completion" / "train" / "ddp"
    state = load_checkpoint(run / "model.pt")
    assert state["meta"]["epoch"] == 1 and state["meta"]["width"] == 0.05
    rows = list(csv.DictReader((run / "loss.csv").open()))
    assert [int(x["epoch"]) for x in rows] == [0, 1]  # written once, by rank 0
    assert (run / "manifest.json").is_file()
