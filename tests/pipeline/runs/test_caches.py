"""Caches that never lie: another tree into the same ``--out``, a tree rewritten in place, and kill -9 in the
middle of every per-frame stage (completion predictions, detection depth maps, frustums, the synthetic render).

A killed run is resumed and its outputs are compared byte for byte with a clean run's. Each kill happens in a
child process whose per-frame function is slowed down (``_SLOW``), so that it is killed with some frames done
and others not; the test checks that it was (no ``manifest.json``, some but not all frame records).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from pipeline.cli import main
from pipeline.completion.model import DCU
from pipeline.kitti.files import read_velodyne, write_velodyne
from pipeline.torchutil import save_checkpoint

pytestmark = pytest.mark.slow

# a sitecustomize that wraps one attribute (module:Class.method or module:function) to sleep first, in every
# Python process started with it on PYTHONPATH: the command and the worker processes it spawns
_SLOW = """
import importlib, os, time
target, delay = os.environ["SLOW_TARGET"], float(os.environ["SLOW_DELAY"])
mod_name, attr = target.split(":")
obj = importlib.import_module(mod_name)
*path, name = attr.split(".")
for p in path:
    obj = getattr(obj, p)
orig = getattr(obj, name)
def slow(*a, **k):
    time.sleep(delay)
    return orig(*a, **k)
setattr(obj, name, slow)
"""


@pytest.fixture(autouse=True)
def _one_thread(one_torch_thread):
    """Torch on one thread (the shared fixture), for every test here."""


def _without_fps(summary: dict) -> dict:
    """The summary less what is measured, not cached: frame rates and the speed block (timings)."""
    methods = {m: {k: v for k, v in vals.items() if k != "fps"} for m, vals in summary["methods"].items()}
    return {**{k: v for k, v in summary.items() if k not in ("methods", "data", "speed")}, "methods": methods}


def test_tree_a_then_tree_b_into_one_out_equals_a_fresh_run_on_b(depth_tree, zero_residual, tmp_path):
    tree_b = tmp_path / "tree_b"
    shutil.copytree(depth_tree, tree_b)
    for gt in (tree_b / "val").rglob("groundtruth/image_02/*.png"):  # same names, GT x 1.5
        import cv2

        raw = cv2.imread(str(gt), cv2.IMREAD_UNCHANGED).astype(np.float64)
        cv2.imwrite(str(gt), np.clip(raw * 1.5, 0, 65535).astype(np.uint16))
    shared, fresh = tmp_path / "shared", tmp_path / "fresh"
    w = ["--weights", str(zero_residual)]
    assert main(["run", "completion", "--data", str(depth_tree), "--out", str(shared), *w]) == 0
    a = json.loads((shared / "completion" / "val" / "summary.json").read_text())
    assert main(["run", "completion", "--data", str(tree_b), "--out", str(shared), *w]) == 0
    b_shared = json.loads((shared / "completion" / "val" / "summary.json").read_text())
    assert main(["run", "completion", "--data", str(tree_b), "--out", str(fresh), *w]) == 0
    b_fresh = json.loads((fresh / "completion" / "val" / "summary.json").read_text())
    assert _without_fps(b_shared) == _without_fps(b_fresh)
    assert b_shared["methods"]["pseudo"]["rmse_mm"] != pytest.approx(a["methods"]["pseudo"]["rmse_mm"], rel=0.05)


def test_new_weights_and_pp_settings_predict_anew(depth_tree, zero_residual, tmp_path):
    out = tmp_path / "out"
    args = ["run", "completion", "--data", str(depth_tree), "--out", str(out)]
    assert main([*args, "--weights", str(zero_residual)]) == 0
    dense = sorted((out / "completion" / "val" / "pred" / "dense").rglob("*.png"))
    pred_pp = sorted((out / "completion" / "val" / "pred" / "dense_pp").rglob("*.png"))
    old = [p.read_bytes() for p in dense]
    shifted = DCU(width=0.05)  # the same unit with its last bias at 0.5 m: a residual of about 0.5 m
    torch.nn.init.constant_(list(shifted.parameters())[-1], 0.5)
    w2 = tmp_path / "shifted.pt"
    save_checkpoint(w2, shifted, {**shifted.hparams, "rectification": True, "rectify_threshold_m": 1.0})
    assert main([*args, "--weights", str(w2)]) == 0
    assert [p.read_bytes() for p in dense] != old
    dynamic = [p.read_bytes() for p in pred_pp]
    assert main([*args, "--weights", str(w2), "--set", "completion.pp_mode=global",
                 "--set", "completion.pp_threshold_m=10"]) == 0
    assert [p.read_bytes() for p in pred_pp] != dynamic  # 10 m keeps what the dynamic rule drops


def _scale_scans(root: Path, factor: float) -> None:
    for p in (root / "training" / "velodyne").glob("*.bin"):
        pts = read_velodyne(p)
        pts[:, :3] *= factor
        write_velodyne(p, pts)


def test_a_tree_rewritten_in_place_makes_new_depth_maps(tree, zero_residual, tmp_path):
    out = tmp_path / "out"
    args = ["run", "detection", "--inputs", "sparse,dense_pp", "--data", str(tree), "--out", str(out),
            "--weights", str(_detectors(tmp_path)), *_TINY, "--set", f"completion.weights={zero_residual}"]
    assert main(args) == 0
    maps = sorted((out / "detection" / "depth").rglob("*.png"))
    assert maps and all(p.relative_to(out).parts[2] in ("completion",) for p in maps)
    before = {p: p.read_bytes() for p in maps}
    shard = out / "detection" / "frustums" / "val" / "dense_pp" / "val_dense_pp+fill.npz"
    frustums_before = shard.read_bytes()
    _scale_scans(tree, 0.8)  # the same file names, other content (a world re-rendered in place)
    assert main(args) == 0
    assert all(p.read_bytes() != b for p, b in before.items())
    assert shard.read_bytes() != frustums_before


# ----------------------------------------------------------------------------------------- kill -9
def _hashes(root: Path, skip=("manifest.json", "run.log")) -> dict[str, str]:
    """sha256 of every output below ``root``; the stages' frame records are left out (they hold the input files'
    modification times and the frames' timings, which differ from run to run by nature)."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and p.name not in skip and ".frames" not in p.parts}


def _kill_midway(site: Path, target: str, argv: list[str], records: Path, at_least: int, delay: float = 1.0,
                 timeout: float = 240.0) -> None:
    """Run ``python argv`` with ``target`` slowed down (in its worker processes too, through a sitecustomize in
    ``site``); SIGKILL its process group once ``records`` holds ``at_least`` frame records."""
    site.mkdir(parents=True, exist_ok=True)
    (site / "sitecustomize.py").write_text(_SLOW)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "SLOW_TARGET": target, "SLOW_DELAY": str(delay),
           "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, *argv], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    t0 = time.monotonic()
    try:
        while len(list(records.glob("*.json"))) < at_least:
            if proc.poll() is not None:
                raise AssertionError(f"the run ended before it was killed: {proc.stderr.read().decode()[-2000:]}")
            if time.monotonic() - t0 > timeout:
                raise AssertionError("no frame records appeared in time")
            time.sleep(0.02)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        proc.stderr.close()
        _wait_for_group_gone(proc.pid)


def _wait_for_group_gone(pgid: int, timeout: float = 60.0) -> None:
    """Wait until no process of group ``pgid`` is left (the killed run's worker processes too): on a busy machine a
    SIGKILLed worker can still be running for a moment, and a resume that starts then rightly keeps the temporary
    file of a writer it sees alive."""
    def alive() -> list[int]:  # members of the group that are not zombies (an orphan zombie may never be reaped)
        pids = []
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[-1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid and fields[0] not in ("Z", "X"):
                pids.append(int(stat.parent.name))
        return pids

    t0 = time.monotonic()
    while alive():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"processes {alive()} of the killed run still alive after {timeout:.0f} s")
        time.sleep(0.02)


def _assert_cut_off(stage_dir: Path, total: int) -> None:
    done = len(list((stage_dir / ".frames").glob("*.json")))
    assert not (stage_dir / "manifest.json").exists() and 0 < done < total, (done, total)


def test_kill_completion_predictions_then_resume(depth_tree, zero_residual, tmp_path):
    # four val frames: the two of the fixture and two copies under other frame numbers
    drive = depth_tree / "val" / "2011_09_26_drive_0001_sync"
    for sub in ("proj_depth/velodyne_raw/image_02", "proj_depth/groundtruth/image_02", "image_02/data"):
        for i, src in enumerate(sorted((drive / sub).glob("*.png"))):
            shutil.copyfile(src, drive / sub / f"{i + 10:010d}.png")
    argv = ["run", "completion", "--data", str(depth_tree), "--weights", str(zero_residual)]
    killed, clean = tmp_path / "killed", tmp_path / "clean"
    pred = killed / "completion" / "val" / "pred"
    _kill_midway(tmp_path / "site", "pipeline.runs.completion:predict_frame",
                 ["-m", "pipeline.cli", *argv, "--out", str(killed), "--workers", "2"], pred / ".frames", 1)
    _assert_cut_off(pred, 4)
    assert main([*argv, "--out", str(killed)]) == 0
    assert main([*argv, "--out", str(clean)]) == 0
    a, b = _hashes(pred), _hashes(clean / "completion" / "val" / "pred")
    assert len(a) == 9 and a == b  # 4 x (dense, dense_pp) + stage.json
    assert not list(pred.rglob(".*.tmp*"))


_TINY = ["--set", "detection.width=0.125", "--set", "detection.n_points=64", "--set", "detection.m_points=32",
         "--set", "detection.seeds=[0]", "--set", "detection.holdout_frames=0", "--set", "detection.patience=0",
         "--set", "detection.device=cpu", "--set", "completion.device=cpu"]


def _detectors(tmp_path: Path) -> Path:
    from detection.model import FPointNetV1
    from detection.train import TrainConfig
    from detection.train import save_checkpoint as save_detector

    d = tmp_path / "detectors"
    torch.manual_seed(0)
    for name in ("sparse", "dense_pp"):
        model = FPointNetV1(width=0.125, n_points=64, n_object_points=32, n_classes=3)
        save_detector(d / f"{name}.pt", model, None, 0, TrainConfig(width=0.125, n_points=64, n_object_points=32),
                      [])
    return d


@pytest.mark.parametrize("target,stage", [
    ("pipeline.runs.depth_maps:DepthMapJob.__call__", "depth/completion"),
    ("pipeline.runs.detection:frustum_frame", "frustums/val/dense_pp"),
])
def test_kill_detection_stages_then_resume(tree, zero_residual, tmp_path, target, stage):
    argv = ["run", "detection", "--inputs", "dense_pp", "--data", str(tree), "--weights", str(_detectors(tmp_path)),
            *_TINY, "--set", f"completion.weights={zero_residual}"]
    killed, clean = tmp_path / "killed", tmp_path / "clean"
    stage_dir = killed / "detection" / stage
    _kill_midway(tmp_path / "site", target, ["-m", "pipeline.cli", *argv, "--out", str(killed), "--workers", "2"],
                 stage_dir / ".frames", 1, delay=2.0)
    _assert_cut_off(stage_dir, 4)
    assert main([*argv, "--out", str(killed)]) == 0
    assert main([*argv, "--out", str(clean)]) == 0
    for sub in ("depth", "frustums", "val/dense_pp/data"):
        a, b = _hashes(killed / "detection" / sub), _hashes(clean / "detection" / sub)
        assert a and a == b, sub
    assert not list((killed / "detection").rglob(".*.tmp*"))


def test_kill_synthetic_render_then_resume(tmp_path):
    from pipeline.synth import render_world
    from pipeline.synth.presets import SynthPreset

    code = ("import sys; from pipeline.synth.presets import SynthPreset; from pipeline.synth import render_world\n"
            "p = SynthPreset('micro', train_drives=1, val_drives=1, frames_per_drive=1, odometry_sequences=1,"
            " odometry_frames=4, gt_window=1, chunk_frames=2)\n"
            "render_world(sys.argv[1], preset=p, seed=5, workers=2, progress=False)\n")
    killed = tmp_path / "killed"
    partial = tmp_path / "killed.partial"
    _kill_midway(tmp_path / "site", "pipeline.synth.writers:UnitTask.__call__",
                 ["-c", code.replace("sys.argv[1]", repr(str(killed)))], partial / ".frames", 1, delay=1.5)
    p = SynthPreset("micro", train_drives=1, val_drives=1, frames_per_drive=1, odometry_sequences=1,
                    odometry_frames=4, gt_window=1, chunk_frames=2)
    n_units = len(__import__("pipeline.synth.writers", fromlist=["plan_jobs"]).plan_jobs(p))
    done = len(list((partial / ".frames").glob("*.json")))
    assert not killed.exists() and 0 < done < n_units
    render_world(killed, preset=p, seed=5, workers=1, progress=False)
    render_world(tmp_path / "clean", preset=p, seed=5, workers=1, progress=False)
    skip = ("synth_manifest.json", "figure.png")  # the manifest and figure hold no timing; compared below
    a, b = _hashes(killed, skip), _hashes(tmp_path / "clean", skip)
    assert a and a == b and not partial.exists()
    ma, mb = (json.loads((d / "synth_manifest.json").read_text()) for d in (killed, tmp_path / "clean"))
    assert ma == mb
