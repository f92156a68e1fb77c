"""Fixtures of the run-command tests: a completion unit that predicts the pseudo depth, the real object frames,
the start of a two-process torchrun command."""

from __future__ import annotations

import logging
import shutil
import socket
import sys

import pytest
import torch

from pipeline.completion.model import DCU
from pipeline.torchutil import save_checkpoint


@pytest.fixture
def zero_residual(tmp_path):
    """A completion checkpoint whose residual head is zero: it predicts the pseudo depth exactly."""
    m = DCU(width=0.05)
    p = tmp_path / "zero.pt"
    save_checkpoint(p, m, {**m.hparams, "rectification": True, "rectify_threshold_m": 1.0})
    return p


@pytest.fixture
def tree(kitti_samples, tmp_path):
    """A temporary object tree holding the 6 real frames, the real split files and the real 2D detections."""
    src = kitti_samples / "object"
    root = tmp_path / "object"
    for d in ("calib", "image_2", "label_2", "velodyne"):
        shutil.copytree(src / "training" / d, root / "training" / d)
    shutil.copytree(src / "ImageSets", root / "ImageSets")
    shutil.copytree(src / "rgb_detections", root / "rgb_detections")
    return root


@pytest.fixture
def torchrun_two() -> list[str]:
    """``python -m torch.distributed.run`` with two processes on a free local port, running ``pipeline.cli``."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    return [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_addr", "127.0.0.1",
            "--master_port", str(port), "-m", "pipeline.cli"]


@pytest.fixture
def one_thread_clean_log():
    """One torch thread; the run-log handlers a command adds (bound to this test's stderr) are removed after."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    logger = logging.getLogger("pipeline")
    handlers = list(logger.handlers)
    yield
    torch.set_num_threads(n)
    for h in logger.handlers[:]:
        if h not in handlers:
            logger.removeHandler(h)
            h.close()
