"""Speed figures of a completer: network only vs end to end, fp32 vs bf16, timed through the one helper."""

from __future__ import annotations

from unittest import mock

import numpy as np
import pytest
import torch

import pipeline.completion.dataset as dataset
from pipeline.completion import infer
from pipeline.completion.infer import Completer
from pipeline.completion.model import DCU
from pipeline.completion.speed import CPU_STAGES, completion_speed


@pytest.fixture
def comp(one_torch_thread):
    m = DCU(width=0.05)
    return Completer(m, {**m.hparams, "rectification": True, "rectify_threshold_m": 1.0}, device="cpu")


@pytest.fixture
def frame():
    rng = np.random.default_rng(0)
    d = (5 + 30 * rng.random((40, 72))).astype(np.float32)
    return rng.integers(0, 256, (40, 72, 3), dtype=np.uint8), np.where(rng.random(d.shape) < 0.1, d, 0)


def test_cpu_figures_state_threads_and_bf16_is_missing_with_a_reason(comp, frame):
    figs = {f.name: f for f in completion_speed(comp, *frame, warmup=1, runs=2)}
    assert set(figs) == {"network_fp32", "end_to_end_fp32", "network_bf16", "end_to_end_bf16"}
    for name in ("network_fp32", "end_to_end_fp32"):
        doc = figs[name].to_json()
        assert doc["fps"] > 0 and doc["threads"] == 1 and doc["method"] == "perf_counter"
        assert doc["runs"] == 2 and doc["warmup"] == 1 and doc["device"] == "cpu" and doc["device_name"]
    assert figs["end_to_end_fp32"].to_json()["cpu_stages"] == list(CPU_STAGES)
    assert not figs["network_fp32"].includes_cpu_stages and figs["end_to_end_fp32"].includes_cpu_stages
    for name in ("network_bf16", "end_to_end_bf16"):
        doc = figs[name].to_json()
        assert doc["fps"] is None and "CUDA only" in doc["reason"] and "median_s" not in doc
    assert comp.use_autocast is True  # restored


def test_only_the_end_to_end_figure_runs_the_cpu_stages(comp, frame):
    calls = []
    real = dataset.pseudo_depth

    def counted(sparse, *a, **k):
        calls.append(1)
        return real(sparse, *a, **k)

    with mock.patch.object(dataset, "pseudo_depth", side_effect=counted):
        completion_speed(comp, *frame, warmup=1, runs=3, precisions=("fp32",), scopes=("network",))
        network_calls = len(calls)
        completion_speed(comp, *frame, warmup=1, runs=3, precisions=("fp32",), scopes=("end_to_end",))
    assert network_calls == 1  # the inputs are prepared once, outside the timed calls
    assert len(calls) - network_calls == 1 + 4  # once to prepare, then in each of the 1 + 3 calls


def test_each_figure_goes_through_time_call_with_the_completers_device(comp, frame):
    from pipeline.timing import Timing

    fake = Timing(0.02, 0.02, 0.02, 3, 1, "cpu", "Test CPU", False, "perf_counter", 1)
    with mock.patch("pipeline.completion.speed.time_call", return_value=fake) as tc:
        figs = completion_speed(comp, *frame, warmup=1, runs=3, precisions=("fp32",))
    assert tc.call_count == 2 and all(c.args[1] == torch.device("cpu") and c.args[2:] == (1, 3)
                                      and c.kwargs == {"method": None} for c in tc.call_args_list)
    assert [f.fps for f in figs] == [pytest.approx(50.0)] * 2


def test_predict_times_between_two_synchronised_clock_reads(comp, frame):
    inputs = dataset.prepare_inputs(*frame)
    with mock.patch.object(infer, "synced_clock", side_effect=[1.0, 3.5]) as clock:
        _, seconds = comp.predict(inputs)
    assert seconds == pytest.approx(2.5)
    assert [c.args for c in clock.call_args_list] == [(comp.device,), (comp.device,)]
