"""The completion studies (paper Tables 2-5) end to end on a hand-made tree."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from pipeline.cli import main
from pipeline.completion.model import DCU
from pipeline.runs.completion_studies import postprocess_sweep_frame, rectification_quality_frame
from pipeline.torchutil import save_checkpoint


@pytest.fixture
def zero_residual(tmp_path):
    m = DCU(width=0.05)
    save_checkpoint(tmp_path / "z.pt", m, {**m.hparams, "rectification": True, "rectify_threshold_m": 1.0})
    return tmp_path / "z.pt"


def test_rectification_quality_frame_planted():
    truth = np.full((20, 20), 10.0, np.float32)
    truth[:, :10] = 5.0  # a near object on the left
    sparse = np.zeros_like(truth)
    sparse[::2, ::2] = truth[::2, ::2]
    sparse[4, 4] = 10.0  # a far point seen through the near object: 5 m behind the truth
    res = rectification_quality_frame(sparse, truth * (np.arange(20) % 3 == 0)[None, :], truth, 1.0)
    assert res["sparse"]["outliers_pct"] > 0 and res["rectified"]["outliers_pct"] == 0
    assert res["rectified"]["rmse_mm"] < res["sparse"]["rmse_mm"]
    assert res["rectified"]["density_pct"] < res["sparse"]["density_pct"]


def test_sweep_frame_monotone(rng):
    gt = rng.uniform(8, 60, (30, 40)).astype(np.float32)
    pseudo = gt + rng.normal(0, 0.5, gt.shape).astype(np.float32)
    pred = gt + rng.normal(0, 2.0, gt.shape).astype(np.float32)
    res = postprocess_sweep_frame(pred, pseudo, gt)
    kept = [res[n][0] for n in ("none", "10m", "5m", "3m", "1m")]
    rmse = [np.sqrt(res[n][2] / res[n][0]) for n in ("none", "10m", "5m", "3m", "1m")]
    assert kept == sorted(kept, reverse=True) and rmse == sorted(rmse, reverse=True)
    assert res["none"][0] == gt.size


def test_studies_end_to_end(depth_tree, zero_residual, tmp_path):
    torch.set_num_threads(1)
    out = tmp_path / "out"
    common = ["--data", str(depth_tree), "--out", str(out)]
    assert main(["run", "rectification-quality", *common]) == 0
    t2 = json.loads((out / "completion" / "rectification-quality" / "summary.json").read_text())
    assert set(t2["maps"]) == {"sparse", "rectified", "GT", "GT+"}
    assert t2["maps"]["GT+"]["density_pct"] >= t2["maps"]["GT"]["density_pct"]
    assert main(["run", "postprocess-sweep", *common]) == 2  # needs predictions first
    assert main(["run", "completion", *common, "--weights", str(zero_residual)]) == 0
    assert main(["run", "postprocess-sweep", *common]) == 0
    sw = json.loads((out / "completion" / "postprocess-sweep" / "summary.json").read_text())["thresholds"]
    assert sw["none"]["kept_gt_pct"] == pytest.approx(100.0)
    assert main(["run", "sparsity", *common, "--weights", str(zero_residual)]) == 0
    sp = json.loads((out / "completion" / "sparsity" / "summary.json").read_text())["rmse_mm"]
    assert set(sp) == {"64", "32", "16"}
    assert main(["run", "ablation", *common, "--set", "completion.width=0.05", "--set", "completion.epochs=1",
                 "--set", "completion.crop_h=32", "--set", "completion.crop_w=64", "--set", "completion.top_crop=8",
                 "--set", "completion.batch_size=2"]) == 0
    ab = json.loads((out / "completion" / "ablation" / "summary.json").read_text())["variants"]
    assert list(ab) == ["baseline", "+rectification", "+structural", "+residual"]
    assert all(np.isfinite(v["rmse_mm"]) for v in ab.values())
