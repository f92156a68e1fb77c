"""Checkpoints load with weights_only and fail with one DataError naming the file; autocast on CPU is a no-op."""

from __future__ import annotations

import pickle

import pytest
import torch

from pipeline.errors import DataError
from pipeline.torchutil import (
    autocast,
    device_for,
    dist_env,
    load_checkpoint,
    load_state_strict,
    save_checkpoint,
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
