"""``completion_fps_cpu_light_onnxruntime`` without the onnx extra: None with the reason, not a crash."""

from __future__ import annotations

import sys
from types import SimpleNamespace

from pipeline.bench.completion_core import LIGHT_WIDTH, _onnxruntime_light_figure


def test_without_onnxruntime_the_figure_is_none_with_the_reason(monkeypatch):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # `import onnxruntime` now raises ImportError
    light = SimpleNamespace(warmup=1, runs=3, threads=1)  # the torch figure's timing (not run here)
    fig = _onnxruntime_light_figure(light)
    assert fig.value is None
    assert "onnxruntime" in fig.details["reason"] and "pip install" in fig.details["reason"]
    assert fig.details["width"] == LIGHT_WIDTH and fig.details["runtime"] == "onnxruntime"
