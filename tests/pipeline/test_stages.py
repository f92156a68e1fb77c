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


# ----------------------------------------------------------------------------------------- per-frame stages
@dataclass(frozen=True)
class _Job:
    """A toy per-frame job: out = 2 * the number in the item's input file (+ an offset setting)."""

    src: str
    dst: str
    offset: int = 0

    def key(self, i: int) -> str:
        return f"f{i:02d}"

    def inputs(self, i: int) -> list[Path]:
        return [Path(self.src) / f"{i}.txt"]

    def outputs(self, i: int) -> list[Path]:
        return [Path(self.dst) / f"{i}.out"]

    def __call__(self, i: int) -> int:
        v = 2 * int((Path(self.src) / f"{i}.txt").read_text()) + self.offset
        write_text_atomic(Path(self.dst) / f"{i}.out", str(v))
        return v


def _frame_setup(tmp_path, n=4):
    src = tmp_path / "src"
    src.mkdir()
    for i in range(n):
        (src / f"{i}.txt").write_text(str(i + 1))
    return src, tmp_path / "stage"


def _run(job, stage, items, **kw):
    return stage.run(job, items, key=job.key, inputs=job.inputs, outputs=job.outputs, progress=False, **kw)


def test_frame_stage_resumes_and_recomputes_changed_frames(tmp_path):
    from pipeline.stages import FrameStage

    src, out = _frame_setup(tmp_path)
    job, stage = _Job(str(src), str(out)), FrameStage("toy", out, data_root=src)
    res = _run(job, stage, list(range(4)), shard=Shard(0, 2))
    assert not res.complete and res.records == {"f00": 2, "f02": 6} and res.missing == 2
    assert not (out / "manifest.json").exists()
    res = _run(job, stage, list(range(4)))
    assert res.complete and res.records == {"f00": 2, "f01": 4, "f02": 6, "f03": 8}
    assert (out / "manifest.json").is_file() and (out / "stage.json").is_file()
    stamp = (out / "0.out").stat().st_mtime_ns
    (src / "3.txt").write_text("10")  # one input replaced: that frame alone is recomputed
    res = _run(job, stage, list(range(4)))
    assert res.records["f03"] == 20 and (out / "3.out").read_text() == "20"
    assert (out / "0.out").stat().st_mtime_ns == stamp
    (out / "1.out").unlink()  # an output gone: recomputed
    assert _run(job, stage, list(range(4))).complete and (out / "1.out").read_text() == "4"


def test_frame_stage_identity_change_never_reuses(tmp_path):
    from pipeline.stages import FrameStage

    src, out = _frame_setup(tmp_path)
    _run(_Job(str(src), str(out)), FrameStage("toy", out, settings={"offset": 0}), [0, 1])
    (out / "left-over.txt").write_text("from the old identity")
    res = _run(_Job(str(src), str(out), 100), FrameStage("toy", out, settings={"offset": 100}), [0, 1])
    assert res.records == {"f00": 102, "f01": 104} and not (out / "left-over.txt").exists()
    with pytest.raises(DataError, match="settings"):
        FrameStage("toy", out, settings={"offset": 5}, on_change="refuse").open()
    # another data tree with the same file names
    src2 = tmp_path / "src2"
    src2.mkdir()
    for i in range(2):
        (src2 / f"{i}.txt").write_text("7")
    res = _run(_Job(str(src2), str(out), 100), FrameStage("toy", out, data_root=src2, settings={"offset": 100}), [0, 1])
    assert res.records == {"f00": 114, "f01": 114}


def test_frame_stage_identity_holds_weights_hash_and_code(tmp_path, monkeypatch):
    from pipeline import stages
    from pipeline.stages import FrameStage

    w = tmp_path / "w.pt"
    w.write_bytes(b"abc")
    ident = FrameStage("toy", tmp_path / "o", weights=[w]).identity()
    import hashlib

    assert ident["weights_sha256"] == [hashlib.sha256(b"abc").hexdigest()]
    assert ident["code"].startswith(stages.__version__ + "+src.")
    w.write_bytes(b"abd")
    assert FrameStage("toy", tmp_path / "o", weights=[w]).identity()["weights_sha256"] != ident["weights_sha256"]
    monkeypatch.setattr(stages, "code_version", lambda: "9.9+src.other")
    assert FrameStage("toy", tmp_path / "o", weights=[w]).identity()["code"] == "9.9+src.other"


def test_frame_stage_unknown_folder_and_stale_temporaries(tmp_path):
    from pipeline.fsutil import HOST_TAG
    from pipeline.stages import FrameStage

    src, out = _frame_setup(tmp_path)
    out.mkdir()
    (out / "identity.json").write_text("{}")  # a cache of the old code: no stage.json
    (out / "0.out").write_text("stale")
    res = _run(_Job(str(src), str(out)), FrameStage("toy", out), [0])
    assert res.records == {"f00": 2} and (out / "0.out").read_text() == "2" and not (out / "identity.json").exists()
    dead = out / f".1.{HOST_TAG}-999999999.abcdefgh.tmp.out"  # a writer that no longer runs
    dead.write_text("half")
    _run(_Job(str(src), str(out)), FrameStage("toy", out), [0, 1])
    assert not dead.exists()


def test_frame_stage_sha256_fingerprint_ignores_touch(tmp_path):
    import os

    from pipeline.stages import FrameStage, files_fingerprint

    src, out = _frame_setup(tmp_path, 1)
    f = src / "0.txt"
    a, h = files_fingerprint([f], "stat"), files_fingerprint([f], "sha256")
    os.utime(f, ns=(1, 1))
    assert files_fingerprint([f], "stat") != a and files_fingerprint([f], "sha256") == h
    with pytest.raises(DataError, match="not found"):
        files_fingerprint([src / "missing.txt"])
    with pytest.raises(ValueError):
        FrameStage("toy", out, fingerprint="md5")


def test_stage_identity_holds_code_version(tmp_path, monkeypatch):
    from pipeline import stages

    st = Stage("demo", tmp_path / "out", Cfg())
    run_stage(st, lambda out: None)
    assert is_finished(st)
    monkeypatch.setattr(stages, "code_version", lambda: "0.0+src.fixed")
    assert not is_finished(st)
