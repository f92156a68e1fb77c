"""Light synth modules stay light (no open3d), and figure.py no longer needs writers.py (no import circle)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pipeline.synth.presets as presets

SYNTH_DIR = Path(presets.__file__).parent
REPO = SYNTH_DIR.parents[1]


def _fresh(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)


def test_trajectory_and_presets_do_not_load_open3d_or_the_writers():
    heavy = ["open3d", "pipeline.synth.raycast", "pipeline.synth.render", "pipeline.synth.writers"]
    r = _fresh("import sys, pipeline.synth.trajectory, pipeline.synth.presets\n"
               f"print([m for m in {heavy!r} if m in sys.modules])")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_figure_then_writers_import_in_a_fresh_interpreter():
    r = _fresh("import sys, pipeline.synth.figure\n"
               "assert 'pipeline.synth.writers' not in sys.modules, 'figure loaded writers'\n"
               "import pipeline.synth.writers as w, pipeline.synth.presets as p\n"
               "from pipeline.synth import render_world\n"
               "assert w.drive_name is p.drive_name and render_world is w.render_world\n")
    assert r.returncode == 0, r.stderr


def test_figure_imports_nothing_from_writers():
    tree = ast.parse((SYNTH_DIR / "figure.py").read_text())
    modules = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    modules |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert "pipeline.synth.writers" not in modules and "pipeline.synth.presets" in modules


def test_drive_name_and_embedded_root(monkeypatch, tmp_path):
    assert presets.drive_name(0) == "2000_01_01_drive_0001_sync"
    assert presets.drive_name(11) == "2000_01_01_drive_0012_sync"
    monkeypatch.setenv("DENSELIDAR_DATA_DIR", str(tmp_path))
    assert presets.embedded_root("tiny", 3) == tmp_path / "tiny-seed3"
    monkeypatch.delenv("DENSELIDAR_DATA_DIR")
    assert presets.embedded_root() == Path("data/synth/default-seed0")
    from pipeline.runs.common import embedded_root

    assert embedded_root is presets.embedded_root
