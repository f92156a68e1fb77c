"""``data.extra_train_worlds``: the ``trainworld`` preset, the config key, the train frames of several worlds in
one training (unique names, the held-out frames unchanged, another training), a user's tree dropping the key, and
``run detection --worlds`` refusing the worlds a checkpoint trained on."""

from __future__ import annotations

import dataclasses
import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from detection.train import read_checkpoint
from pipeline.cli import main
from pipeline.completion.train import KittiFrames, join_frames, split_holdout, train_completion, training_settings
from pipeline.config import ExperimentConfig, load_config
from pipeline.config.completion import CompletionConfig
from pipeline.errors import ConfigError, DataError
from pipeline.kitti.layouts import DepthCompletionLayout, DepthFrame, ObjectLayout
from pipeline.runs import common
from pipeline.runs import detection as rdet
from pipeline.runs.common import DataSource, World, refuse_seen_worlds, resolve_training_data, trained_worlds
from pipeline.runs.completion import world_train_frames
from pipeline.synth import presets
from pipeline.synth.presets import drive_name, embedded_root, get_preset, on_demand_sequences
from pipeline.synth.writers import object_id, plan_jobs, split_of
from pipeline.torchutil import load_checkpoint, training_hash

REPO = Path(__file__).resolve().parents[3]
LABEL0 = "synthetic world (preset default, seed 0)"


@pytest.fixture(autouse=True)
def _one_thread_and_clean_log(one_thread_clean_log):
    """One torch thread and a clean run log for every test here (the shared fixture)."""

# ----------------------------------------------------------------------------------------- the preset
def test_trainworld_preset_is_six_train_drives_and_the_one_val_drive():
    p = get_preset("trainworld")
    jobs = plan_jobs(p)
    assert all(j.kind == "drive" and j.frames == 50 for j in jobs) and p.odometry_sequences == 0
    assert sorted(j.index for j in jobs) == list(range(7)) and on_demand_sequences(p) == {}
    assert [split_of(p, d) for d in range(7)] == ["train"] * 6 + ["val"]
    # object ids 000000-000299 train, 000300-000349 val, as the default world's numbering
    assert (object_id(p, 5, p.gt_window + 49), object_id(p, 6, p.gt_window)) == ("000299", "000300")
    assert embedded_root("trainworld", 100).name == "trainworld-seed100"
    # the presets beside it keep their shape (their rendered bytes: test_on_demand.py's digest of the tiny world)
    shapes = {n: (q.train_drives, q.val_drives, q.frames_per_drive, q.odometry_sequences, q.gt_window)
              for n, q in presets.PRESETS.items() if n != "trainworld"}
    assert shapes == {"tiny": (2, 1, 4, 2, 3), "default": (6, 2, 50, 2, 3), "valworld": (1, 2, 50, 0, 3),
                      "large": (40, 10, 80, 2, 3)}


# ----------------------------------------------------------------------------------------- the config key
def test_extra_train_worlds_default_empty_and_validated(tmp_path):
    assert load_config(ExperimentConfig).data.extra_train_worlds == ()
    # the shipped units' recipes train on two more streets (the configs' comments say why)
    for name in ("completion_default", "detection_default", "detection_n1024"):
        cfg = load_config(ExperimentConfig, REPO / "configs" / f"{name}.yaml")
        assert cfg.data.extra_train_worlds == (100, 101)
        assert name == "completion_default" or cfg.detection.augment_per_box == 2
    cfg = load_config(ExperimentConfig, None, ["data.extra_train_worlds=[100, 101]"])
    assert cfg.data.extra_train_worlds == (100, 101)
    bad = {"[100, 100]": "twice", "[0]": "own seed 0", "[-1]": ">= 0", "[1.5]": "integer", "7": "list"}
    for value, msg in bad.items():
        with pytest.raises(ConfigError, match=msg) as e:
            load_config(ExperimentConfig, None, [f"data.extra_train_worlds={value}"])
        assert "data.extra_train_worlds" in str(e.value)
    # another embedded seed: its own seed is refused, 0 is not
    cfg = load_config(ExperimentConfig, None, ["data.synth_seed=5", "data.extra_train_worlds=[0]"])
    assert cfg.data.extra_train_worlds == (0,)
    with pytest.raises(ConfigError, match="own seed 5"):
        load_config(ExperimentConfig, None, ["data.synth_seed=5", "data.extra_train_worlds=[5]"])


# the shipped street units and the switches of their recipes, named by hand: DenseLiDAR with its three designs on
# (the config as it is), the single-DCU baseline with all three off (`run ablation --variants baseline`)
SHIPPED_STREET_UNITS = {"completion_default.pt": {},
                        "completion_dcu.pt": dict(rectification=False, structural_loss=False, residual=False)}


@pytest.mark.parametrize("name", sorted(SHIPPED_STREET_UNITS))
def test_the_shipped_completion_units_are_their_configs(name):
    """configs/completion_default.yaml's settings (with the unit's switches) on the default world's train frames
    and those of its extra worlds (all named by hand from the presets, in the order world_train_frames gives them)
    are those the shipped checkpoint recorded, as are the worlds it trained on: the command in
    pipeline/weights/README.md reproduces the shipped file."""
    cfg = load_config(ExperimentConfig, REPO / "configs" / "completion_default.yaml")
    p, tw = get_preset(cfg.data.synth_preset), get_preset("trainworld")
    frames = [DepthFrame(f"{drive_name(d)}/{k:010d}", Path("s"), None, Path("r")) for d in range(p.train_drives)
              for k in range(p.gt_window, p.gt_window + p.frames_per_drive)]
    extra = [DepthFrame(f"trainworld-seed{s}/{drive_name(d)}/{k:010d}", Path("s"), None, Path("r"))
             for s in cfg.data.extra_train_worlds for d in range(tw.train_drives)
             for k in range(tw.gt_window, tw.gt_window + tw.frames_per_drive)]
    assert len(extra) == 600
    ccfg = dataclasses.replace(cfg.completion, **SHIPPED_STREET_UNITS[name])
    train, _ = KittiFrames().split(frames, ccfg)
    settings = training_settings(ccfg, cfg.run.seed, [f.name for f in join_frames(train, extra)])
    meta = load_checkpoint(REPO / "pipeline" / "weights" / name)["meta"]
    assert settings == meta["train_settings"] and training_hash(settings) == meta["train_hash"]
    assert meta["train_worlds"] == [{"preset": "default", "seed": 0}, {"preset": "trainworld", "seed": 100},
                                    {"preset": "trainworld", "seed": 101}]


# ----------------------------------------------------------------------------------------- joining frames
def _frames(drives: int, per_drive: int, prefix: str = "") -> list[DepthFrame]:
    return [DepthFrame(f"{prefix}{drive_name(d)}/{k:010d}", Path(f"{d}_{k}.png"), None, Path("rgb.png"))
            for d in range(drives) for k in range(3, 3 + per_drive)]


def test_frames_of_two_worlds_join_with_unique_names_and_the_holdout_unchanged():
    cfg = CompletionConfig(holdout_drives=1, holdout_eval_frames=8)
    own = _frames(3, 2)  # the embedded world's train frames: drives 0001-0003
    world = [dataclasses.replace(f, name=f"trainworld-seed100/{f.name}") for f in _frames(2, 2)]
    train, held = KittiFrames().split(own, cfg)
    assert [f.name for f in held] == [f"{drive_name(2)}/0000000003", f"{drive_name(2)}/0000000004"]
    joined = join_frames(train, world)
    assert [f.name for f in joined] == [f.name for f in train] + [f.name for f in world]
    assert len({f.name for f in joined}) == 8
    # the held-out frames are the embedded world's last drive whether the world joins or not
    assert split_holdout(own, 1)[1] == held
    # a synthetic world's frames share their drive and frame names with the embedded world's: unprefixed they clash
    with pytest.raises(DataError, match="occurs twice"):
        join_frames(train, _frames(2, 2))
    # the settings (hence train_hash) change with the list, and with its order
    names = [f.name for f in train]
    s0 = training_settings(cfg, 0, names)
    s1 = training_settings(cfg, 0, [f.name for f in joined])
    other = [dataclasses.replace(f, name=f.name.replace("seed100", "seed101")) for f in world]
    s2 = training_settings(cfg, 0, [f.name for f in join_frames(train, other)])
    assert (s0["frames"], s1["frames"]) == (4, 8)
    assert len({training_hash(s) for s in (s0, s1, s2)}) == 3


def _copy_drive(tree: Path, split: str, new: str) -> None:
    src = next((tree / split).iterdir())
    shutil.copytree(src, tree / split / new)


def test_a_world_added_is_another_training_never_resumed(depth_tree, tmp_path, caplog):
    _copy_drive(depth_tree, "train", "2011_09_26_drive_0002_sync")  # two drives: the second is held out
    frames = DepthCompletionLayout(depth_tree).frames("train")
    world_root = tmp_path / "world"
    shutil.copytree(depth_tree, world_root)
    world = [dataclasses.replace(f, name=f"trainworld-seed7/{f.name}")
             for f in DepthCompletionLayout(world_root).frames("train")]
    cfg = CompletionConfig(width=0.05, crop_h=32, crop_w=64, top_crop=8, batch_size=4, epochs=1, holdout_drives=1,
                           holdout_eval_frames=2, bn_recompute_batches=1)
    out = tmp_path / "run"
    first = train_completion(frames, cfg, out, seed=0, data_label="A")
    with caplog.at_level(logging.INFO, logger="pipeline"):
        second = train_completion(frames, cfg, out, seed=0, data_label="A + trainworlds 7", extra_frames=world,
                                  data_worlds=[{"preset": "default", "seed": 0}, {"preset": "trainworld", "seed": 7}])
    assert second.train_hash != first.train_hash
    assert any("starting over" in r.getMessage() for r in caplog.records)
    meta = load_checkpoint(out / "model.pt")["meta"]
    assert meta["train_settings"]["frames"] == 4 + 8 and meta["data"] == "A + trainworlds 7"
    assert [w.name for w in trained_worlds(meta)] == ["default-seed0", "trainworld-seed7"]
    held = json.loads((out / "holdout_pseudo.json").read_text())["frames"]
    assert held and all(n.startswith("2011_09_26_drive_0002_sync/") for n in held)


# ----------------------------------------------------------------------------------------- data resolution
SMALL_TRAINWORLD = dataclasses.replace(get_preset("trainworld"), train_drives=2, frames_per_drive=1, gt_window=0)


def test_trainworld_rendered_on_first_use_and_named_by_world(depth_tree, tmp_path, monkeypatch):
    """A trainworld (a 3-frame version of the preset: about 8 s) is rendered into embedded_root("trainworld", k) on
    first use; its frames are prefixed by their world; the object layout of the same tree is reused."""
    monkeypatch.setenv("DENSELIDAR_DATA_DIR", str(tmp_path / "synth"))
    monkeypatch.setitem(presets.PRESETS, "trainworld", SMALL_TRAINWORLD)
    own = DataSource(depth_tree, LABEL0, World("default", 0, depth_tree))
    monkeypatch.setattr(common, "resolve_data", lambda *a, **k: own)
    src = resolve_training_data(None, "depth_completion", extra_train_worlds=[100], workers=1)
    (w,) = src.train_worlds
    assert w.root.resolve() == (tmp_path / "synth" / "trainworld-seed100" / "depth_completion").resolve()
    assert src.train_label == f"{LABEL0} + trainworlds 100" and src.label == LABEL0
    assert src.trained_worlds_json() == [{"preset": "default", "seed": 0}, {"preset": "trainworld", "seed": 100}]
    names = [f.name for f in world_train_frames(src)]
    assert names == [f"trainworld-seed100/{drive_name(d)}/0000000000" for d in (0, 1)]
    assert len(set(names + [f.name for f in DepthCompletionLayout(depth_tree).frames("train")])) == 2 + 4
    man = json.loads((tmp_path / "synth" / "trainworld-seed100" / "synth_manifest.json").read_text())
    assert man["parts"] == ["object"] and (man["counts"]["object_train"], man["counts"]["object_val"]) == (2, 1)
    osrc = resolve_training_data(None, "object", extra_train_worlds=[100])  # the same tree, nothing rendered
    assert [f.frame_id for f in ObjectLayout(osrc.train_worlds[0].root).frames("train")] == ["000000", "000001"]


def test_a_user_tree_drops_the_key_with_one_warning(depth_tree, tmp_path, caplog, monkeypatch):
    monkeypatch.setenv("DENSELIDAR_DATA_DIR", str(tmp_path / "synth"))
    with caplog.at_level(logging.WARNING, logger="pipeline"):
        src = resolve_training_data(str(depth_tree), "depth_completion", extra_train_worlds=[100, 101])
    assert src.train_worlds == () and src.world is None and "trainworlds" not in src.train_label
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "extra_train_worlds [100, 101] dropped" in warnings[0].getMessage()
    assert not (tmp_path / "synth").exists()  # nothing rendered


def test_train_completion_on_a_user_tree_trains_as_without_the_key(depth_tree, tmp_path, capsys, monkeypatch):
    _copy_drive(depth_tree, "train", "2011_09_26_drive_0002_sync")
    monkeypatch.setenv("DENSELIDAR_DATA_DIR", str(tmp_path / "synth"))
    sets = ["completion.width=0.05", "completion.crop_h=32", "completion.crop_w=64", "completion.top_crop=8",
            "completion.batch_size=4", "completion.epochs=1", "completion.holdout_drives=1", "completion.device=cpu",
            "completion.bn_recompute_batches=1", "completion.holdout_eval_frames=1", "data.extra_train_worlds=[100]"]
    args = ["train", "completion", "--data", str(depth_tree), "--out", str(tmp_path / "o"), "--name", "u"]
    assert main([*args, *(x for s in sets for x in ("--set", s))]) == 0
    err = capsys.readouterr().err
    assert sum("extra_train_worlds [100] dropped" in line for line in err.splitlines()) == 1
    meta = load_checkpoint(tmp_path / "o" / "completion" / "train" / "u" / "model.pt")["meta"]
    cfg = load_config(ExperimentConfig, None, sets[:-1])
    train, _ = KittiFrames().split(DepthCompletionLayout(depth_tree).frames("train"), cfg.completion)
    assert meta["train_settings"] == training_settings(cfg.completion, 0, [f.name for f in train])
    assert "trainworlds" not in meta["data"] and "train_worlds" not in meta
    assert not (tmp_path / "synth").exists()


# ----------------------------------------------------------------------------------------- detection
DET_SETS = ["detection.width=0.125", "detection.n_points=64", "detection.m_points=32", "detection.seeds=[0]",
            "detection.holdout_frames=1", "detection.patience=0", "detection.epochs=1", "detection.batch_size=4",
            "detection.device=cpu", "detection.n_study=false"]


def test_detection_training_joins_a_world_and_records_it(tree, tmp_path):
    cfg = load_config(ExperimentConfig, None, DET_SETS)
    world_root = tmp_path / "world" / "object"
    shutil.copytree(tree, world_root)
    plain = DataSource(tree, LABEL0, World("default", 0, tree))
    joined = dataclasses.replace(plain, train_worlds=(World("trainworld", 5, world_root),))
    a = rdet.train_input("sparse", cfg, plain, tmp_path / "a", seed=0)
    b = rdet.train_input("sparse", cfg, joined, tmp_path / "b", seed=0)
    ma, mb = read_checkpoint(a.weights)["meta"], read_checkpoint(b.weights)["meta"]
    # the embedded world trains on 000000 and holds 000003 out; the world's train frames (its copies of both) join
    held = ma["extra"]["holdout_frustums"]
    assert (a.frames, b.frames) == (1, 3) and a.frustums > 0 and held > 0
    assert b.frustums == a.frustums + (a.frustums + held) and mb["extra"]["holdout_frustums"] == held
    assert mb["extra"]["data"] == f"{LABEL0} + trainworlds 5" and ma["extra"]["data"] == LABEL0
    assert mb["extra"]["extra_train_worlds"] == [5] and "extra_train_worlds" not in ma["extra"]
    assert [w.name for w in trained_worlds(mb)] == ["default-seed0", "trainworld-seed5"]
    assert mb["train_hash"] != ma["train_hash"]
    world_shard = tmp_path / "b" / "detection" / "trainworlds" / "trainworld-seed5" / "detection" / "frustums"
    assert (world_shard / "train" / "sparse" / "train_sparse.npz").is_file()
    np.testing.assert_array_equal(rdet.world_frame_ids(np.array([0, 3, 999_999]), 5),
                                  [6_000_000, 6_000_003, 6_999_999])
    with pytest.raises(DataError):
        rdet.world_frame_ids(np.array([1_000_000]), 5)
    # the refusal reads these metas: seed 5 and the embedded seed 0 are seen, seed 1 is not
    refuse_seen_worlds((1,), [(b.weights, mb)])
    for seen in (5, 0):
        with pytest.raises(DataError, match=f"seed{seen}") as e:
            refuse_seen_worlds((1, seen), [(a.weights, ma), (b.weights, mb)])
        assert e.value.path is not None and Path(e.value.path) == (b.weights if seen == 5 else a.weights)


def test_trained_worlds_of_either_checkpoint_kind_and_of_old_ones():
    recorded = [{"preset": "default", "seed": 0}, {"preset": "trainworld", "seed": 100}]
    assert [w.seed for w in trained_worlds({"train_worlds": recorded})] == [0, 100]  # completion
    assert [w.seed for w in trained_worlds({"extra": {"train_worlds": recorded}})] == [0, 100]  # detector
    assert trained_worlds({"data": "synthetic world (preset valworld, seed 12)"}) == [World("valworld", 12)]
    assert trained_worlds({"extra": {"data": LABEL0}}) == [World("default", 0)]
    assert trained_worlds({"data": "KITTI-layout data at /x"}) == [] == trained_worlds({})


def _no_render(*a, **k):
    raise AssertionError("the refusal must come before any data is resolved or rendered")


def test_run_detection_worlds_refuses_seen_worlds_before_rendering(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(rdet, "resolve_data", _no_render)
    monkeypatch.setattr(rdet, "resolve_training_data", _no_render)
    common_args = ["run", "detection", "--out", str(tmp_path / "o"), "--set", "detection.device=cpu"]
    # the shipped detectors and completion unit trained on the default world, seed 0 (recorded in their label)
    assert main([*common_args, "--worlds", "1,0"]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert len(err) == 1 and "default-seed0" in err[0] and "pipeline/weights" in err[0]
    # --train with extra worlds: the detectors to be trained will have seen trainworld-seed7
    assert main([*common_args, "--train", "--inputs", "sparse", "--set", "data.extra_train_worlds=[7]",
                 "--worlds", "2,7"]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert len(err) == 1 and "trainworld-seed7" in err[0]
    # the completion unit counts when an input needs it: a unit trained with trainworld 9, sparse-only detectors
    meta = load_checkpoint(REPO / "pipeline" / "weights" / "completion_default.pt")
    unit = tmp_path / "unit.pt"
    torch.save({**meta, "meta": {**meta["meta"], "train_worlds": [{"preset": "trainworld", "seed": 9}]}}, unit)
    used = rdet.used_checkpoints(load_config(ExperimentConfig, None, [f"completion.weights={unit}"]),
                                 ["sparse", "dense"], None, False, tmp_path)
    with pytest.raises(DataError, match="trainworld-seed9"):
        refuse_seen_worlds((9,), used)
    refuse_seen_worlds((9,), rdet.used_checkpoints(load_config(ExperimentConfig, None, [f"completion.weights={unit}"]),
                                                   ["sparse"], None, False, tmp_path))
    # the single-DCU baseline counts for the dcu input, and only for it
    dcu_cfg = load_config(ExperimentConfig, None, [f"completion.dcu_weights={unit}"])
    with pytest.raises(DataError, match="trainworld-seed9"):
        refuse_seen_worlds((9,), rdet.used_checkpoints(dcu_cfg, ["dcu"], None, True, tmp_path))
    refuse_seen_worlds((9,), rdet.used_checkpoints(dcu_cfg, ["dense"], None, True, tmp_path))
