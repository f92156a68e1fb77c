"""Checkpoints load with weights_only and fail with one DataError naming the file; autocast on CPU is a no-op;
the device, global-batch and resume rules."""

from __future__ import annotations

import logging
import pickle

import pytest
import torch

from pipeline.errors import DataError
from pipeline.torchutil import (
    DistEnv,
    SetupError,
    autocast,
    device_for,
    dist_env,
    init_distributed,
    load_checkpoint,
    load_state_strict,
    per_rank_batch,
    rank_device,
    resume_state,
    save_checkpoint,
    training_hash,
)


def test_round_trip_and_meta(tmp_path):
    m = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(m.parameters())
    save_checkpoint(tmp_path / "c.pt", m, {"width": 0.25, "epoch": 3, "names": ["a"]}, opt)
    state = load_checkpoint(tmp_path / "c.pt")
    assert state["meta"] == {"width": 0.25, "epoch": 3, "names": ["a"]} and "optimizer" in state
    m2 = torch.nn.Linear(3, 2)
    load_state_strict(m2, state, tmp_path / "c.pt")
    assert torch.equal(m2.weight, m.weight)


def test_other_width_is_a_data_error(tmp_path):
    save_checkpoint(tmp_path / "c.pt", torch.nn.Linear(3, 2), {})
    with pytest.raises(DataError, match="does not fit") as e:
        load_state_strict(torch.nn.Linear(4, 2), load_checkpoint(tmp_path / "c.pt"), tmp_path / "c.pt")
    assert e.value.path == str(tmp_path / "c.pt")


class Evil:
    def __reduce__(self):
        return (print, ("pwned",))


def test_pickled_objects_are_refused(tmp_path):
    p = tmp_path / "evil.pt"
    torch.save({"model": {}, "meta": Evil()}, p)
    with pytest.raises(DataError, match="cannot load checkpoint"):
        load_checkpoint(p)
    (tmp_path / "junk.pt").write_bytes(pickle.dumps([1, 2]) + b"garbage")
    with pytest.raises(DataError):
        load_checkpoint(tmp_path / "junk.pt")
    with pytest.raises(DataError, match="not found"):
        load_checkpoint(tmp_path / "none.pt")


def test_cpu_defaults():
    assert device_for("cpu").type == "cpu"
    with autocast(torch.device("cpu")):
        y = torch.nn.Linear(2, 2)(torch.ones(1, 2))
    assert y.dtype == torch.float32
    env = dist_env()
    assert env.world_size >= 1 and env.is_main == (env.rank == 0)


# ----------------------------------------------------------------------------------------- devices
@pytest.fixture
def two_gpus(monkeypatch):
    """Pretend two CUDA devices exist; record set_device calls; plain run unless a test sets torchrun's vars."""
    calls = []
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    monkeypatch.setattr(torch.cuda, "set_device", lambda d: calls.append(torch.device(d)))
    for k in ("RANK", "WORLD_SIZE", "LOCAL_RANK"):
        monkeypatch.delenv(k, raising=False)
    return calls


def _torchrun(monkeypatch, rank: int, world: int) -> None:
    monkeypatch.setenv("RANK", str(rank))
    monkeypatch.setenv("WORLD_SIZE", str(world))
    monkeypatch.setenv("LOCAL_RANK", str(rank))
    monkeypatch.setattr(torch.distributed, "is_initialized", lambda: True)  # no process group is started


def test_explicit_cuda_index_is_kept_in_a_plain_run(two_gpus):
    assert device_for("cuda:1") == torch.device("cuda", 1)
    env, dev = init_distributed("cuda:1")
    assert (dev.type, dev.index) == ("cuda", 1) and not env.distributed
    assert two_gpus == [torch.device("cuda", 1)]  # the current device is the asked one, not cuda:0
    _, dev = init_distributed("cuda")
    assert dev.index == 0
    with pytest.raises(SetupError, match="2 CUDA device"):
        device_for("cuda:2")


def test_torchrun_maps_cuda_to_the_local_rank(two_gpus, monkeypatch):
    _torchrun(monkeypatch, rank=1, world=2)
    for name in ("cuda", "auto"):
        env, dev = init_distributed(name)
        assert env.distributed and (dev.type, dev.index) == ("cuda", 1)
    with pytest.raises(SetupError, match="2-rank job") as e:
        init_distributed("cuda:0")
    assert isinstance(e.value, ValueError) and isinstance(e.value, DataError)
    env, dev = init_distributed("cpu")
    assert dev == torch.device("cpu")


def test_rank_device_rule():
    cuda = torch.device("cuda")
    assert rank_device(torch.device("cuda", 1), DistEnv(), 2).index == 1
    assert rank_device(cuda, DistEnv(3, 4, 1), 2).index == 1
    with pytest.raises(SetupError, match="local rank 2"):
        rank_device(cuda, DistEnv(2, 4, 2), 2)  # two ranks on one GPU would make NCCL fail later
    assert rank_device(torch.device("cpu"), DistEnv(1, 2, 1), 0).type == "cpu"


# ----------------------------------------------------------------------------------------- batches
def test_per_rank_batch_splits_the_global_batch():
    assert per_rank_batch(12, 1) == 12
    assert per_rank_batch(12, 2) == 6
    assert per_rank_batch(12, 5) == 2  # remainder dropped: 10 samples per step, never 15
    assert per_rank_batch(7, 7) == 1
    with pytest.raises(ValueError, match="batch_size 1 is the global batch: over 2 ranks"):
        per_rank_batch(1, 2)
    with pytest.raises(SetupError, match="at least 6"):
        per_rank_batch(5, 3, min_per_rank=2)


# ----------------------------------------------------------------------------------------- resume rule
def test_training_hash_is_canonical():
    a = training_hash({"lr": 0.001, "width": 0.25, "classes": ("Car", "Ped")})
    assert a == training_hash({"classes": ["Car", "Ped"], "width": 0.25, "lr": 0.001})  # order, tuple vs list
    assert len(a) == 64 and int(a, 16) >= 0
    assert a != training_hash({"lr": 0.002, "width": 0.25, "classes": ("Car", "Ped")})
    assert training_hash({"lr": 1.0}) != training_hash({"lr": 1})  # 1 and 1.0 are not the same setting text
    with pytest.raises(TypeError):
        training_hash({"path": object()})


def test_resume_state_accepts_only_the_same_settings(tmp_path):
    m = torch.nn.Linear(2, 1)
    old = {"lr": 0.001, "seed": 0, "batch_size": 4}
    p = save_checkpoint(tmp_path / "last.pt", m, {"epoch": 2, "train_hash": training_hash(old),
                                                  "train_settings": old})
    lines: list[str] = []
    state = resume_state(p, training_hash(old), log=lines.append, values=old, epochs=5)
    assert state is not None and state["meta"]["epoch"] == 2 and lines == []
    new = {**old, "lr": 0.002}
    assert resume_state(p, training_hash(new), log=lines.append, values=new) is None
    assert lines == [f"training state {p} was made with other training settings (lr 0.001 -> 0.002): starting over"]
    assert p.is_file()  # ignored, left to be overwritten by the new run's first epoch
    assert resume_state(p, training_hash(old), log=lines.append, epochs=2) is None  # trained past 2 epochs
    assert "has trained 3 epochs, more than the 2 asked" in lines[-1]
    assert resume_state(tmp_path / "none.pt", "x", log=lines.append) is None and len(lines) == 2


def test_resume_state_logs_to_the_pipeline_logger(tmp_path, caplog):
    p = save_checkpoint(tmp_path / "last.pt", torch.nn.Linear(2, 1), {"epoch": 0})  # a state without a hash
    (tmp_path / "junk.pt").write_bytes(b"junk")
    with caplog.at_level(logging.INFO, logger="pipeline"):
        assert resume_state(p, training_hash({"lr": 0.1}), values={"lr": 0.1}) is None
        assert resume_state(tmp_path / "junk.pt", "h") is None
    msgs = [r.getMessage() for r in caplog.records if r.name == "pipeline"]
    assert msgs[0].endswith("(the file records no training settings): starting over")
    assert msgs[1].startswith(f"training state {tmp_path / 'junk.pt'} cannot be resumed")


def test_recompute_bn_statistics_averages_the_batches_and_leaves_the_rest():
    from pipeline.torchutil import recompute_bn_statistics

    torch.manual_seed(0)
    model = torch.nn.Sequential(torch.nn.Linear(3, 3), torch.nn.Dropout(0.9), torch.nn.BatchNorm1d(3))
    bn = model[2]
    bn.running_mean.fill_(100.0)  # stale statistics
    weights = {k: v.clone() for k, v in model.state_dict().items() if "running" not in k and "num_batches" not in k}
    data = [torch.randn(8, 3) * (i + 1) + i for i in range(4)]
    model.train()
    n = recompute_bn_statistics(model, iter(data), lambda x: model(x))
    assert n == 4 and model.training and bn.momentum == 0.1  # mode and momentum restored
    feats = [model[0](x) for x in data]  # dropout was off: the BN saw the linear layer's output itself
    torch.testing.assert_close(bn.running_mean, torch.stack([f.mean(0) for f in feats]).mean(0))
    torch.testing.assert_close(bn.running_var, torch.stack([f.var(0, unbiased=True) for f in feats]).mean(0))
    for k, v in weights.items():  # no parameter moved
        torch.testing.assert_close(model.state_dict()[k], v)
    before = bn.running_mean.clone()
    assert recompute_bn_statistics(model, iter([]), lambda x: model(x)) == 0
    torch.testing.assert_close(bn.running_mean, before)  # nothing to average: left as it was
