"""The ``tiny`` synthetic world, rendered once per test session (2 worker processes)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from pipeline.synth import render_world

TINY_SEED = 3


@pytest.fixture(scope="session")
def tiny_world(tmp_path_factory) -> tuple[Path, float]:
    """(root of the tiny world, seconds it took to render)."""
    root = tmp_path_factory.mktemp("synth") / "tiny"
    t0 = time.perf_counter()
    render_world(root, preset="tiny", seed=TINY_SEED, workers=2, progress=False)
    return root, time.perf_counter() - t0


@pytest.fixture(scope="session")
def tiny_root(tiny_world) -> Path:
    return tiny_world[0]


@pytest.fixture(scope="session")
def tiny_seed() -> int:
    return TINY_SEED


def pytest_collection_modifyitems(items):
    """Every test that needs the rendered ``tiny`` world is ``slow``: its render (once a session) took 93-147 s
    on 2 shared cores, so ``pytest -m "not slow"`` must not start it."""
    for item in items:
        if "tiny_world" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.slow)
