"""Imports point down a floor: the report and figure modules of a run never import its orchestration."""

from __future__ import annotations

import ast
import importlib
import inspect

import pytest


def imported_modules(module) -> set[str]:
    """Every module name that ``module``'s source imports (top level and inside functions)."""
    tree = ast.parse(inspect.getsource(module))
    names = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    return names | {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}


@pytest.mark.parametrize("run", ["detection", "slam", "indoor"])
@pytest.mark.parametrize("part", ["report", "figures"])
def test_report_and_figures_do_not_import_the_orchestration(run, part):
    module = importlib.import_module(f"pipeline.runs.{run}_{part}")
    assert f"pipeline.runs.{run}" not in imported_modules(module)
