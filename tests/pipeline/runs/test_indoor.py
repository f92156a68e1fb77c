"""``pipeline run indoor`` through the real CLI, on NYUv2-layout files made here (both layouts, a few frames)."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from pipeline.cli import main
from pipeline.completion.infer import Completer
from pipeline.completion.rectify import rectify
from pipeline.eval.indoor_depth import indoor_depth_metrics
from pipeline.nyu.layouts import LABELLED_NAME
from pipeline.nyu.protocol import sample_points
from pipeline.runs.indoor_report import PAPER_TABLE7

from ..nyu.nyu_writers import write_labelled, write_ma

TINY = ["--set", "completion.width=0.05", "--set", "completion.epochs=1", "--set", "completion.crop_h=32",
        "--set", "completion.crop_w=64", "--set", "completion.batch_size=2", "--set", "completion.bn_recompute_batches=1",
        "--set", "completion.holdout_eval_frames=1", "--set", "indoor.holdout_frames=1",
        "--set", "indoor.holdout_samples=100", "--set", "completion.device=cpu"]
SAMPLES = ["--samples", "100,1000"]
REPO = Path(__file__).resolve().parents[3]


def scene(k: int) -> tuple[np.ndarray, np.ndarray]:
    """RGB (480, 640, 3) uint8 and depth (480, 640) float32 m of frame ``k``: a ramp 2-6 m and a nearer box."""
    rows = np.arange(480, dtype=np.float32)[:, None].repeat(640, 1)
    depth = (6.0 - 4.0 * rows / 479.0).astype(np.float32)
    c = 100 + 40 * k
    depth[120:260, c : c + 150] = 1.2 + 0.1 * k
    rng = np.random.default_rng(k)
    rgb = np.clip(depth[..., None] * 35 + rng.integers(0, 40, (480, 640, 3)), 0, 255).astype(np.uint8)
    return rgb, depth


def make_ma(root, layout=None):
    """Ma's tree: train/{a: 2 frames, b: 1 frame}, val/{c: 2 frames}."""
    layout = layout or {"train": {"a": 2, "b": 1}, "val": {"c": 2}}
    k = 0
    for split, scenes in layout.items():
        for name, n in scenes.items():
            for i in range(n):
                rgb, depth = scene(k)
                write_ma(root / split / name / f"{i + 1:05d}.h5", rgb.transpose(2, 0, 1).copy(), depth)
                k += 1
    return root


def make_labelled(path, n: int = 6):
    """A labelled .mat of ``n`` frames, in MATLAB's column-major storage order (4 train, 2 test for 6)."""
    images = np.zeros((n, 3, 640, 480), np.uint8)
    depths = np.zeros((n, 640, 480), np.float32)
    for k in range(n):
        rgb, depth = scene(k)
        images[k], depths[k] = rgb.transpose(2, 1, 0), depth.T
    return write_labelled(path, images, depths)


@pytest.fixture
def ma_tree(tmp_path):
    return make_ma(tmp_path / "nyudepthv2")


def run(*args) -> int:
    torch.set_num_threads(1)
    return main(["run", "indoor", *map(str, args)])


def error_lines(capsys) -> list[str]:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return [line for line in err.splitlines() if line.startswith("error:")]


def test_train_and_evaluate_on_ma_layout(ma_tree, tmp_path, capsys):
    out = tmp_path / "out"
    assert run("--train", "--data", ma_tree, "--out", out, *SAMPLES, *TINY) == 0
    s = json.loads((out / "indoor" / "summary.json").read_text())
    assert s["protocol"] == "paper" and s["split"] == "val" and s["frames"] == 2 and s["samples"] == [100, 1000]
    assert s["data"].startswith("NYUv2 (Ma's h5 layout)") and not s["synthetic"]
    assert set(s["methods"]) == {"denselidar", "dcu"}
    for m in ("denselidar", "dcu"):
        assert set(s["methods"][m]) == {"100", "1000"}
        for n in ("100", "1000"):
            v = s["methods"][m][n]
            assert 0 < v["rmse_m"] < 6 and 0 < v["rel"] < 2 and 0 <= v["delta1"] <= 1
    assert s["pseudo"]["1000"]["rmse_m"] < s["pseudo"]["100"]["rmse_m"]
    assert s["paper"]["DenseLiDAR"]["100"] == 0.298 and s["paper"]["DeepLiDAR"]["10000"] == 0.149
    md = (out / "indoor" / "summary.md").read_text()
    assert "paper's Table 7 (NYUv2)" in md and "0.298" in md and "stand-in for DeepLiDAR" in md
    assert "not NYUv2" not in md  # these frames are in the NYUv2 layout and not the project's synthetic world
    assert (out / "indoor" / "figures" / "rmse_vs_samples.png").stat().st_size > 5000
    for m in ("denselidar", "dcu"):  # the trained models, each with its learning curve on the held-out scene b
        rows = list(csv.DictReader((out / "indoor" / "train" / "paper" / m / "loss.csv").open()))
        assert len(rows) == 1 and float(rows[0]["holdout_rmse_m"]) > 0


def test_summary_equals_a_direct_recomputation_on_one_frame(ma_tree, tmp_path, capsys):
    out = tmp_path / "out"
    assert run("--train", "--data", ma_tree, "--out", out, "--samples", "300", "--max-frames", "1", *TINY) == 0
    s = json.loads((out / "indoor" / "summary.json").read_text())
    assert s["frames"] == 1
    rgb, depth = scene(3)  # the first val frame (c/00001) is the fourth written
    sparse = sample_points(depth, 300, _seed(0, 300))
    from pipeline.completion.indoor import indoor_pseudo_depth

    pseudo = indoor_pseudo_depth(sparse)
    err = pseudo.astype(np.float64) - depth
    assert s["pseudo"]["300"]["rmse_m"] == pytest.approx(float(np.sqrt(np.mean(err ** 2))), rel=1e-9)
    assert s["pseudo"]["300"]["rel"] == pytest.approx(float(np.mean(np.abs(err) / depth)), rel=1e-9)
    for m in ("denselidar", "dcu"):
        comp = Completer.from_checkpoint(out / "indoor" / "train" / "paper" / m / "model.pt", device="cpu")
        sparse_in = rectify(sparse, pseudo, 1.0) if m == "denselidar" else sparse
        from pipeline.completion.dataset import FrameInputs

        pred, _ = comp.predict(FrameInputs(rgb, sparse, sparse_in, pseudo))
        direct = indoor_depth_metrics(np.minimum(pred, 10.0), depth)
        for k in ("rmse_m", "rel", "delta1"):
            assert s["methods"][m]["300"][k] == pytest.approx(direct[k], rel=1e-6), (m, k)
        assert s["methods"][m]["300"]["points_in"] == np.count_nonzero(sparse_in)


def _seed(index, n):
    from pipeline.completion.indoor import eval_seed

    return eval_seed(index, n)


def test_the_same_pixels_at_every_evaluation(ma_tree, tmp_path, capsys):
    out = tmp_path / "out"
    assert run("--train", "--data", ma_tree, "--out", out, "--samples", "100", *TINY) == 0
    first = json.loads((out / "indoor" / "summary.json").read_text())
    shutil.rmtree(out / "indoor" / "eval")  # scored again from scratch, with the same weights
    assert run("--train", "--data", ma_tree, "--out", out, "--samples", "100", *TINY) == 0
    again = json.loads((out / "indoor" / "summary.json").read_text())
    assert again["methods"] == first["methods"] and again["pseudo"] == first["pseudo"]
    # and a rerun with nothing changed scores nothing: the per-frame records are reused
    rec = next((out / "indoor" / "eval" / "paper" / ".frames").iterdir())
    before = rec.stat().st_mtime_ns
    assert run("--train", "--data", ma_tree, "--out", out, "--samples", "100", *TINY) == 0
    assert rec.stat().st_mtime_ns == before


def test_labelled_layout_and_shipped_weights_dir(tmp_path, capsys):
    mat = make_labelled(tmp_path / "nyu" / LABELLED_NAME)
    out = tmp_path / "out"
    assert run("--train", "--data", mat.parent, "--out", out, "--samples", "100", "--max-frames", "1", *TINY) == 0
    s = json.loads((out / "indoor" / "summary.json").read_text())
    assert s["split"] == "test" and s["frames"] == 1 and s["data"].startswith("NYUv2 (labelled file)")
    # the trained files, copied as the shipped names, load through --weights-dir
    wdir = tmp_path / "w"
    wdir.mkdir()
    for m in ("denselidar", "dcu"):
        shutil.copy(out / "indoor" / "train" / "paper" / m / "model.pt", wdir / f"indoor_{m}.pt")
    assert run("--data", mat, "--out", tmp_path / "o2", "--weights-dir", wdir, "--samples", "100",
               "--max-frames", "1", *TINY) == 0
    s2 = json.loads((tmp_path / "o2" / "indoor" / "summary.json").read_text())
    assert s2["methods"] == s["methods"]
    # the wrong unit under a method's name, or another protocol: one line naming the file
    shutil.copy(wdir / "indoor_dcu.pt", wdir / "indoor_denselidar.pt")
    capsys.readouterr()
    assert run("--data", mat, "--out", tmp_path / "o3", "--weights-dir", wdir, *SAMPLES) == 2
    err = error_lines(capsys)
    assert len(err) == 1 and str(wdir / "indoor_denselidar.pt") in err[0] and "holds the dcu unit" in err[0]
    shutil.copy(out / "indoor" / "train" / "paper" / "denselidar" / "model.pt", wdir / "indoor_denselidar.pt")
    assert run("--data", mat, "--out", tmp_path / "o3", "--weights-dir", wdir, "--protocol", "ma", *SAMPLES) == 2
    err = error_lines(capsys)
    assert len(err) == 1 and "protocol 'paper'" in err[0]


def test_missing_weights_say_how_to_get_them(ma_tree, tmp_path, capsys):
    assert run("--data", ma_tree, "--out", tmp_path / "o", "--weights-dir", tmp_path / "none", *SAMPLES) == 2
    err = error_lines(capsys)
    assert len(err) == 1 and str(tmp_path / "none" / "indoor_denselidar.pt") in err[0]
    assert "--train" in err[0] and "--weights-dir" in err[0]


def _truncate(path):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    return path


def _mislabel_ma(path):
    with h5py.File(path, "r") as f:
        rgb, depth = f["rgb"][()], f["depth"][()]
    with h5py.File(path, "w") as f:
        f.create_dataset("rgb", data=rgb)
        f.create_dataset("depths", data=depth)  # the labelled file's key in one of Ma's files
    return path


@pytest.mark.parametrize("damage, problem", [(_truncate, "truncated HDF5 file"),
                                             (_mislabel_ma, "dataset 'depth' missing")], ids=["truncated", "mislabelled"])
@pytest.mark.parametrize("split", ["train", "val"])
def test_a_bad_ma_file_is_one_line_naming_it(ma_tree, tmp_path, capsys, damage, problem, split):
    bad = damage(ma_tree / split / ("a" if split == "train" else "c") / "00002.h5")
    assert run("--train", "--data", ma_tree, "--out", tmp_path / "o", *SAMPLES, *TINY) == 2
    err = error_lines(capsys)
    assert len(err) == 1 and str(bad) in err[0] and problem in err[0]
    assert not (tmp_path / "o" / "indoor" / "train" / "paper" / "denselidar" / "last.pt").exists()  # before training


def test_a_bad_labelled_file_is_one_line_naming_it(tmp_path, capsys):
    mat = make_labelled(tmp_path / LABELLED_NAME, 3)
    _truncate(mat)
    assert run("--data", mat, "--out", tmp_path / "o", *SAMPLES) == 2
    err = error_lines(capsys)
    assert len(err) == 1 and str(mat) in err[0] and "truncated HDF5 file" in err[0]
    images = np.zeros((3, 3, 480, 640), np.uint8)  # rows and columns swapped: not MATLAB's storage order
    mat2 = write_labelled(tmp_path / "b" / LABELLED_NAME, images, np.zeros((3, 640, 480), np.float32))
    assert run("--data", mat2, "--out", tmp_path / "o", *SAMPLES) == 2
    err = error_lines(capsys)
    assert len(err) == 1 and str(mat2) in err[0] and "'images' has shape (3, 3, 480, 640)" in err[0]
    with h5py.File(tmp_path / "c.mat", "w") as f:  # Ma's keys in a labelled file
        f.create_dataset("images", data=np.zeros((3, 3, 640, 480), np.uint8))
        f.create_dataset("depth", data=np.zeros((3, 640, 480), np.float32))
    assert run("--data", tmp_path / "c.mat", "--out", tmp_path / "o", *SAMPLES) == 2
    err = error_lines(capsys)
    assert len(err) == 1 and str(tmp_path / "c.mat") in err[0] and "dataset 'depths' missing" in err[0]


def test_resume_after_a_kill(ma_tree, tmp_path, capsys, monkeypatch):
    import pipeline.completion.train as train

    real = train.save_checkpoint
    saved = []

    def killed_after_first_epoch(path, *a, **kw):
        real(path, *a, **kw)
        saved.append(path.name)
        if path.name == "last.pt" and saved.count("last.pt") == 1:
            raise KeyboardInterrupt  # what a kill leaves: last.pt and loss.csv of epoch 0, no model.pt

    monkeypatch.setattr(train, "save_checkpoint", killed_after_first_epoch)
    out = tmp_path / "out"
    args = ["--train", "--data", ma_tree, "--out", out, "--samples", "100", *TINY, "--set", "completion.epochs=2"]
    assert run(*args) == 130
    folder = out / "indoor" / "train" / "paper" / "denselidar"
    before = (folder / "loss.csv").read_text().splitlines()
    assert len(before) == 2 and not (folder / "model.pt").exists()
    monkeypatch.setattr(train, "save_checkpoint", real)
    assert run(*args) == 0
    after = (folder / "loss.csv").read_text().splitlines()
    assert after[:2] == before and [r.split(",")[0] for r in after[1:]] == ["0", "1"]  # epoch 0 not trained again
    assert json.loads((out / "indoor" / "summary.json").read_text())["frames"] == 2


def test_cli_arguments(tmp_path, capsys):
    with pytest.raises(SystemExit):
        run("--samples", "100,x")
    with pytest.raises(SystemExit):
        run("--train", "--weights-dir", tmp_path)
    assert run("--data", tmp_path, "--out", tmp_path / "o") == 2  # an empty folder: no NYUv2 layout
    assert "no NYUv2 layout recognised" in error_lines(capsys)[0]
    assert set(PAPER_TABLE7["DenseLiDAR"]) == {100, 300, 500, 1000, 3000, 5000, 10000}


@pytest.mark.parametrize("method", ["denselidar", "dcu"])
def test_the_shipped_indoor_units_are_their_configs(method):
    """pipeline/weights/indoor_<method>.pt passes the run's own check for its method, and records the settings of
    configs/indoor_default.yaml with that method's switches, the indoor keys and the embedded indoor world's train
    frames less the held-out rooms (963 - 2 rooms of 9 = 945): `pipeline run indoor --train` reproduces it."""
    from pipeline.completion.indoor_train import IndoorFrames
    from pipeline.completion.train import training_hash, training_settings
    from pipeline.config import ExperimentConfig, load_config
    from pipeline.runs.indoor import check_weights, method_config, shipped_weights
    from pipeline.synth.presets import get_indoor_preset
    from pipeline.torchutil import load_checkpoint

    cfg = load_config(ExperimentConfig, REPO / "configs" / "indoor_default.yaml")
    path = shipped_weights(method, None)
    check_weights(path, method, cfg.indoor.protocol, cfg.indoor.max_depth_m)
    meta = load_checkpoint(path)["meta"]
    preset = get_indoor_preset(cfg.data.synth_preset)
    held = -(-cfg.indoor.holdout_frames // preset.frames_per_room) * preset.frames_per_room
    assert preset.train_frames - held == 945
    want = {**training_settings(method_config(cfg.completion, method), cfg.run.seed, []),
            "frames": preset.train_frames - held, "indoor": IndoorFrames(cfg.indoor, method, None).settings_indoor}
    got = meta["train_settings"]
    assert {k: v for k, v in got.items() if k != "frames_sha256"} == {k: v for k, v in want.items()
                                                                      if k != "frames_sha256"}
    assert training_hash(got) == meta["train_hash"] and meta["method"] == method
