"""pipeline.runs.depth_maps: each kind comes from the network it names (the DenseLiDAR unit for dense / dense_pp,
the single-DCU baseline for dcu), on a real KITTI object frame."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline.completion.model import BASELINE_SWITCHES, DCU
from pipeline.completion.pseudo_depth import pseudo_depth
from pipeline.config.completion import CompletionConfig
from pipeline.errors import DataError
from pipeline.kitti.files import read_depth_png
from pipeline.runs.depth_maps import (
    SHIPPED_DCU_WEIGHTS,
    DepthItem,
    dcu_weights,
    ensure_depth_maps,
    network_weights,
    sparse_depth,
)
from pipeline.torchutil import save_checkpoint

CONSTANT_M = 7.25  # a multiple of 1/256 m, so that the 16-bit PNG holds it exactly


@pytest.fixture
def constant_baseline(tmp_path):
    """A single-DCU baseline checkpoint (designs off) whose output head is the constant 7.25 m."""
    m = DCU(width=0.05, residual=BASELINE_SWITCHES.residual, depth_input=BASELINE_SWITCHES.depth_input)
    torch.nn.init.zeros_(m.head.weight)
    torch.nn.init.constant_(m.head.bias, CONSTANT_M)
    p = tmp_path / "dcu.pt"
    save_checkpoint(p, m, {**m.hparams, "rectification": False, "rectify_threshold_m": 1.0})
    return p


def _item(kitti_samples, frame="000005") -> DepthItem:
    t = kitti_samples / "object" / "training"
    return DepthItem(frame, str(t / "image_2" / f"{frame}.png"), str(t / "velodyne" / f"{frame}.bin"),
                     str(t / "calib" / f"{frame}.txt"), "object")


def test_dcu_maps_come_from_the_baseline_and_dense_from_the_unit(kitti_samples, zero_residual, constant_baseline,
                                                                  tmp_path, one_torch_thread):
    item = _item(kitti_samples)
    cfg = CompletionConfig(weights=str(zero_residual), dcu_weights=str(constant_baseline), device="cpu")
    maps = ensure_depth_maps([item], ("dense", "dcu"), tmp_path / "maps", kitti_samples, cfg)
    assert maps.complete
    dcu = read_depth_png(maps.path("dcu", item.key))
    dense = read_depth_png(maps.path("dense", item.key))
    assert dcu.shape == dense.shape == (375, 1242)
    assert np.all(dcu == CONSTANT_M)  # the baseline's constant, no post-processing hole anywhere
    pseudo = pseudo_depth(sparse_depth(item))
    has = pseudo > cfg.min_depth_m
    # the zero-residual unit predicts the pseudo depth (to the PNG's 1/256 m) wherever that is above the floor
    assert np.abs(dense[has] - pseudo[has]).max() <= 1 / 256
    assert maps.folder("dcu") == tmp_path / "maps" / "dcu" / "dcu"
    assert set(maps.density) == {"dense", "dense_pp", "dcu"} and maps.density["dcu"] == 1.0


def test_network_weights_names_the_checkpoint_of_each_kind(zero_residual, constant_baseline, tmp_path):
    cfg = CompletionConfig(weights=str(zero_residual), dcu_weights=str(constant_baseline))
    assert network_weights("dense", cfg) == network_weights("dense_pp", cfg) == zero_residual
    assert network_weights("dense", cfg, tmp_path / "x.pt", must_exist=False) == tmp_path / "x.pt"
    assert network_weights("dcu", cfg, tmp_path / "x.pt") == constant_baseline  # --weights is the unit's only
    assert dcu_weights(CompletionConfig(), must_exist=False) == SHIPPED_DCU_WEIGHTS
    with pytest.raises(ValueError, match="pseudo"):
        network_weights("pseudo", cfg)
    missing = tmp_path / "none.pt"
    with pytest.raises(DataError, match="ablation --variants baseline") as e:
        network_weights("dcu", CompletionConfig(dcu_weights=str(missing)))
    assert str(missing) in str(e.value)
