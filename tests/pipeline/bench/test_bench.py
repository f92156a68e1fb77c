"""``results/bench.json`` is written fresh, each figure with its machine, and the history grows a line a run."""

from __future__ import annotations

import dataclasses
import json
import sys
import types
from datetime import datetime, timezone

import pytest

from pipeline.bench import (
    Machine,
    figure_records,
    history_path,
    is_gpu_figure,
    run_benchmarks,
    this_machine,
    write_bench,
)

CPU_BOX = Machine(platform="Linux-6.8.0-x86_64-with-glibc2.39", python="3.11.7", cpu_model="Test CPU @ 2.00GHz",
                  cpu_cores=16, cpus_usable=2, torch="2.13.0+cpu", cuda_device=None)
GPU_BOX = dataclasses.replace(CPU_BOX, cpu_model="Other CPU", cuda_device="NVIDIA H100 80GB HBM3")
#: What an older run on another machine left: a figure today's modules no longer produce, and its machine.
OLD = {"stale_figure_hz": {"value": 1.0, "device": "Old CPU", "machine": {"cpu_model": "Old CPU"}},
       "eval_depth_s_1000_frames": {"value": 99.0, "device": "Old CPU", "machine": {"cpu_model": "Old CPU"}},
       "machine": "x86_64 old-host python 3.10"}


def test_gpu_figures_are_named_by_the_word_gpu():
    assert is_gpu_figure("completion_fps_gpu_paper_bf16") and is_gpu_figure("fpointnet_train_steps_per_s_gpu_b32")
    assert not is_gpu_figure("completion_fps_cpu_paper") and not is_gpu_figure("gpus_seen_count")


def test_figures_carry_the_device_they_ran_on():
    values = {"completion_fps_cpu_paper": 2.5, "completion_fps_gpu_paper_bf16": 40.0}
    on_gpu = figure_records(values, GPU_BOX)
    assert on_gpu["completion_fps_cpu_paper"].device == "Other CPU"
    assert on_gpu["completion_fps_gpu_paper_bf16"].device == "NVIDIA H100 80GB HBM3"
    on_cpu = figure_records({"completion_fps_gpu_paper_bf16": None}, CPU_BOX)
    assert on_cpu["completion_fps_gpu_paper_bf16"].value is None
    assert on_cpu["completion_fps_gpu_paper_bf16"].device is None
    with pytest.raises(ValueError, match="eval_x"):
        figure_records({"eval_x": float("nan")}, CPU_BOX)


def test_write_bench_replaces_the_old_file_and_grows_the_history(tmp_path):
    out = tmp_path / "results" / "bench.json"
    out.parent.mkdir()
    out.write_text(json.dumps(OLD))
    assert history_path(out) == tmp_path / "results" / "bench_history.jsonl"

    values = {"eval_depth_s_1000_frames": 1.25, "fpointnet_train_steps_per_s_gpu_b32": None}
    write_bench(out, values, CPU_BOX, utc=datetime(2030, 1, 2, 3, 4, 5, tzinfo=timezone.utc))
    doc = json.loads(out.read_text())
    assert sorted(doc) == ["eval_depth_s_1000_frames", "fpointnet_train_steps_per_s_gpu_b32"]  # nothing old kept
    machine = dataclasses.asdict(CPU_BOX)
    assert doc["eval_depth_s_1000_frames"] == {"value": 1.25, "device": "Test CPU @ 2.00GHz", "machine": machine}
    assert doc["fpointnet_train_steps_per_s_gpu_b32"] == {"value": None, "device": None, "machine": machine}

    write_bench(out, {"eval_depth_s_1000_frames": 1.5}, GPU_BOX)
    lines = history_path(out).read_text().splitlines()
    assert len(lines) == 2
    first, second = (json.loads(line) for line in lines)
    assert first["utc"] == "2030-01-02T03:04:05+00:00"
    assert first["figures"]["eval_depth_s_1000_frames"]["value"] == 1.25
    assert second["figures"] == json.loads(out.read_text())  # the line is the file this run wrote
    assert second["figures"]["eval_depth_s_1000_frames"]["machine"]["cuda_device"] == "NVIDIA H100 80GB HBM3"


def test_run_benchmarks_does_not_merge_into_an_old_file(tmp_path, monkeypatch):
    out = tmp_path / "bench.json"
    out.write_text(json.dumps(OLD))
    fake = types.ModuleType("pipeline.bench.eval")
    fake.measure = lambda: {"eval_detection_s_3769_frames": 3.0, "eval_depth_s_1000_frames": 2.0}
    monkeypatch.setitem(sys.modules, "pipeline.bench.eval", fake)
    records = run_benchmarks(out, ["eval"], machine=CPU_BOX)
    doc = json.loads(out.read_text())
    assert sorted(doc) == sorted(records) == ["eval_depth_s_1000_frames", "eval_detection_s_3769_frames"]
    assert doc["eval_depth_s_1000_frames"]["value"] == 2.0
    assert doc["eval_depth_s_1000_frames"]["machine"]["cpu_model"] == "Test CPU @ 2.00GHz"
    assert len(history_path(out).read_text().splitlines()) == 1


def test_this_machine_names_no_host():
    import platform

    import torch

    m = this_machine()
    assert m.torch == torch.__version__ and m.cpu_cores >= m.cpus_usable >= 1 and m.cpu_model
    assert platform.node() not in dataclasses.asdict(m).values()  # no host name: figures compare across hosts
    assert (m.cuda_device is None) == (not torch.cuda.is_available())
