"""Stage runner: skip when finished, rerun on change, no manifest after a crash, shards and resume."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pytest

from pipeline.errors import DataError
from pipeline.fsutil import write_text_atomic
from pipeline.stages import Shard, Stage, is_finished, map_frames, parse_shard, run_stage


@dataclass(frozen=True)
class Cfg:
    a: int = 1
    b: int = 2


def test_skip_rerun_and_invalidation(tmp_path):
    inp = tmp_path / "in.txt"
    inp.write_text("x")
    calls = []

    def work(out: Path):
        calls.append(1)
        write_text_atomic(out / "result.txt", "done")
        return {"value": 3}

    st = Stage("demo", tmp_path / "out", Cfg(), ["a"], [inp])
    m = run_stage(st, work)
    assert m["status"] == "complete" and m["results"] == {"value": 3} and "numpy" in m["versions"]
    assert (tmp_path / "out" / "config.yaml").is_file()
    run_stage(st, work)
    assert len(calls) == 1
    run_stage(Stage("demo", tmp_path / "out", Cfg(b=5), ["a"], [inp]), work)  # b is not a dependency
    assert len(calls) == 1
    run_stage(Stage("demo", tmp_path / "out", Cfg(a=5), ["a"], [inp]), work)
    assert len(calls) == 2
    inp.write_text("changed input")
    assert not is_finished(Stage("demo", tmp_path / "out", Cfg(a=5), ["a"], [inp]))


def test_killed_stage_leaves_no_manifest(tmp_path):
    st = Stage("demo", tmp_path / "out", Cfg())
    run_stage(st, lambda out: None)
    assert is_finished(st)

    def crash(out: Path):
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        run_stage(st, crash, force=True)
    assert not (tmp_path / "out" / "manifest.json").exists() and not is_finished(st)


def _square(x: int) -> int:
    return x * x


def test_map_frames_shard_resume_and_workers(tmp_path):
    items = list(range(10))
    got = map_frames(_square, items, shard=Shard(1, 3), progress=False)
    assert [i for i, _ in got] == [1, 4, 7] and [r for _, r in got] == [1, 16, 49]
    done = {0, 1, 2}
    got = map_frames(_square, items, done=lambda i: i in done, workers=2, progress=False)
    assert [i for i, _ in got] == list(range(3, 10)) and got[-1][1] == 81


def test_parse_shard():
    assert parse_shard("2/4") == Shard(2, 4)
    import argparse

    for bad in ("4/4", "x", "1/0"):
        with pytest.raises(argparse.ArgumentTypeError):
            parse_shard(bad)
    with pytest.raises(DataError):
        Shard(3, 2)


def test_manifest_is_json(tmp_path):
    st = Stage("demo", tmp_path / "o", Cfg(), inputs=[])
    run_stage(st, lambda out: {"n": 1})
    m = json.loads((tmp_path / "o" / "manifest.json").read_text())
    assert m["stage"] == "demo" and m["config_hash"] and m["started"] <= m["finished"]
