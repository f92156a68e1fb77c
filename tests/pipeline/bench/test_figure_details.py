"""Bench figures say how they were measured; GPU figures without CUDA are null with the reason, never invented."""

from __future__ import annotations

import dataclasses
import json
from unittest import mock

import pytest
import torch

from pipeline.bench import Machine, Measured, figure_records, write_figures

CPU_BOX = Machine(platform="Linux", python="3.11.7", cpu_model="Test CPU", cpu_cores=2, cpus_usable=2,
                  torch="2.13.0+cpu", cuda_device=None)
GPU_BOX = dataclasses.replace(CPU_BOX, cuda_device="NVIDIA H100 80GB HBM3")


def test_details_are_written_and_plain_figures_keep_their_shape(tmp_path):
    values = {"completion_fps_cpu_paper": Measured(2.5, {"threads": 2, "method": "perf_counter"}),
              "completion_fps_gpu_paper_bf16": Measured.missing("no CUDA device", precision="bf16"),
              "eval_depth_s_1000_frames": 1.5}
    write_figures(tmp_path / "b.json", figure_records(values, GPU_BOX))
    doc = json.loads((tmp_path / "b.json").read_text())
    assert doc["completion_fps_cpu_paper"]["value"] == 2.5
    assert doc["completion_fps_cpu_paper"]["details"] == {"threads": 2, "method": "perf_counter"}
    assert doc["completion_fps_cpu_paper"]["device"] == "Test CPU"
    gpu = doc["completion_fps_gpu_paper_bf16"]
    assert gpu["value"] is None and gpu["details"] == {"reason": "no CUDA device", "precision": "bf16"}
    assert gpu["device"] == "NVIDIA H100 80GB HBM3"
    assert "details" not in doc["eval_depth_s_1000_frames"]


def test_a_measured_value_is_checked_like_a_plain_one():
    with pytest.raises(ValueError, match="not finite"):
        figure_records({"x_hz": Measured(float("inf"))}, CPU_BOX)


def test_completion_gpu_figures_without_cuda_are_null_with_the_reason():
    from pipeline.bench import completion_core

    with mock.patch.object(torch.cuda, "is_available", return_value=False):
        figs = completion_core._gpu_figures()
    assert set(figs) == {"completion_fps_gpu_paper_fp32", "completion_fps_gpu_paper_bf16",
                         "completion_fps_gpu_paper_fp32_end_to_end", "completion_fps_gpu_paper_bf16_end_to_end"}
    for name, f in figs.items():
        assert isinstance(f, Measured) and f.value is None and "no CUDA" in f.details["reason"]
        assert f.details["precision"] == ("bf16" if "bf16" in name else "fp32")
        assert f.details["includes_cpu_stages"] is name.endswith("_end_to_end")
    recs = figure_records(figs, CPU_BOX)
    assert all(r.value is None and r.device is None for r in recs.values())


def test_detection_gpu_figure_without_cuda_is_null_with_the_reason():
    from pipeline.bench import detection

    with mock.patch.object(torch.cuda, "is_available", return_value=False):
        f = detection.train_steps_per_s_gpu()
    assert f.value is None and "no CUDA" in f.details["reason"]


def test_bf16_is_never_timed_on_the_cpu_under_its_name():
    from pipeline.bench import completion_core

    with pytest.raises(ValueError, match="CUDA only"):
        completion_core.forward_timing(0.05, "cpu", "bf16")
