"""Shared fixtures: the real KITTI samples beside the checkout, fixed seeds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
KITTI_SAMPLES = (REPO / ".." / "shared" / "kitti-samples").resolve()


@pytest.fixture(scope="session")
def kitti_samples() -> Path:
    """``../shared/kitti-samples`` (real KITTI files); tests that need it are skipped when it is absent."""
    if not KITTI_SAMPLES.is_dir():
        pytest.skip(f"real KITTI samples not found at {KITTI_SAMPLES}")
    return KITTI_SAMPLES


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)
