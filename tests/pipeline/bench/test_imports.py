"""The benchmarks depend on the library, never on the CLI's run modules (``pipeline.runs``)."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pipeline.bench

BENCH_DIR = Path(pipeline.bench.__file__).parent


def _imported_modules(path: Path) -> set[str]:
    """Every module an ``import`` anywhere in ``path`` names (function-level imports included)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def test_no_bench_module_imports_pipeline_runs():
    files = sorted(BENCH_DIR.glob("*.py"))
    assert {p.stem for p in files} >= {"__init__", "completion_core", "detection", "eval", "slam", "synth"}
    offenders = {p.name: sorted(m for m in _imported_modules(p) if m == "pipeline.runs" or m.startswith("pipeline.runs."))
                 for p in files}
    assert {k: v for k, v in offenders.items() if v} == {}


def test_bench_modules_load_no_run_module(tmp_path):
    code = ("import sys\n"
            "import pipeline.bench.completion_core, pipeline.bench.detection, pipeline.bench.eval\n"
            "import pipeline.bench.slam, pipeline.bench.synth\n"
            "assert pipeline.bench.slam.synth_sequence() is None\n"  # resolves the embedded world's folder
            "bad = sorted(m for m in sys.modules if m.startswith('pipeline.runs'))\n"
            "assert not bad, bad\n")
    env = dict(os.environ, DENSELIDAR_DATA_DIR=str(tmp_path), OMP_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       cwd=BENCH_DIR.parents[1])
    assert r.returncode == 0, r.stderr
