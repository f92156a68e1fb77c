"""``pipeline compare runs``."""

from __future__ import annotations

import json

from pipeline.cli import main
from pipeline.runs.compare import flatten


def test_flatten_nested():
    assert flatten({"a": {"b": [1, 2.5]}, "c": "x", "d": True, "e": 3}) == {"a.b.0": 1.0, "a.b.1": 2.5, "e": 3.0}


def test_compare_two_runs(tmp_path, capsys):
    (tmp_path / "r1").mkdir()
    (tmp_path / "r1" / "summary.json").write_text(json.dumps({"methods": {"dense": {"rmse_mm": 800.0}}}))
    (tmp_path / "r2.json").write_text(json.dumps({"methods": {"dense": {"rmse_mm": 750.5}, "pseudo": {"rmse_mm": 1}}}))
    assert main(["compare", "runs", str(tmp_path / "r1"), str(tmp_path / "r2.json")]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[2] == "| methods.dense.rmse_mm | 800 | 750.5 |"
    assert out[3] == "| methods.pseudo.rmse_mm | - | 1 |"


def test_compare_missing(tmp_path, capsys):
    assert main(["compare", "runs", str(tmp_path)]) == 2
    assert "no summary.json" in capsys.readouterr().err
