"""``pipeline bench run``: writes the figures fresh and prints them with the device each ran on."""

from __future__ import annotations

import json
import sys
import types

from pipeline.cli import main


def test_bench_run_replaces_the_file_and_prints_the_figures(tmp_path, monkeypatch, capsys):
    out = tmp_path / "bench.json"
    out.write_text(json.dumps({"stale_figure_hz": 5.0, "machine": "elsewhere"}))
    fake = types.ModuleType("pipeline.bench.eval")
    fake.measure = lambda: {"eval_depth_s_1000_frames": 2.0, "eval_detection_s_3769_frames": 4.0}
    monkeypatch.setitem(sys.modules, "pipeline.bench.eval", fake)
    assert main(["bench", "run", "--out", str(out), "--only", "eval"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["figures"]["eval_depth_s_1000_frames"]["value"] == 2.0
    assert printed["figures"]["eval_depth_s_1000_frames"]["device"] == printed["machine"]["cpu_model"]
    assert printed["written"] == [str(out), str(tmp_path / "bench_history.jsonl")]
    doc = json.loads(out.read_text())
    assert sorted(doc) == ["eval_depth_s_1000_frames", "eval_detection_s_3769_frames"]
    assert doc["eval_detection_s_3769_frames"]["machine"] == printed["machine"]
    assert len((tmp_path / "bench_history.jsonl").read_text().splitlines()) == 1
