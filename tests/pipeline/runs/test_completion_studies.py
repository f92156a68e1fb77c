"""The completion studies (paper Tables 2-5) end to end on a hand-made tree."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from pipeline.cli import main
from pipeline.runs.completion_studies import postprocess_sweep_frame, rectification_quality_frame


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
    assert main(["run", "postprocess-sweep", *common, "--weights", str(tmp_path / "none.pt")]) == 2
    assert main(["run", "completion", *common, "--weights", str(zero_residual)]) == 0
    pred = sorted((out / "completion" / "val" / "pred" / "dense").rglob("*.png"))
    stamps = [p.stat().st_mtime_ns for p in pred]
    assert main(["run", "postprocess-sweep", *common, "--weights", str(zero_residual)]) == 0
    assert [p.stat().st_mtime_ns for p in pred] == stamps  # the same weights: run completion's predictions reused
    summary = json.loads((out / "completion" / "postprocess-sweep" / "summary.json").read_text())
    sw = summary["thresholds"]
    assert sw["none"]["kept_gt_pct"] == pytest.approx(100.0) and summary["weights"] == str(zero_residual)
    # --weights is read: the shipped weights predict anew, and the sweep's numbers change with them
    assert main(["run", "postprocess-sweep", *common]) == 0
    shipped = json.loads((out / "completion" / "postprocess-sweep" / "summary.json").read_text())["thresholds"]
    assert shipped["none"]["rmse_mm"] != pytest.approx(sw["none"]["rmse_mm"], rel=1e-4)
    assert main(["run", "sparsity", *common, "--weights", str(zero_residual)]) == 0
    sp = json.loads((out / "completion" / "sparsity" / "summary.json").read_text())["rmse_mm"]
    assert set(sp) == {"64", "32", "16"}
    assert main(["run", "ablation", *common, "--set", "completion.width=0.05", "--set", "completion.epochs=1",
                 "--set", "completion.crop_h=32", "--set", "completion.crop_w=64", "--set", "completion.top_crop=8",
                 "--set", "completion.batch_size=2", "--set", "completion.max_train_frames=3"]) == 0
    summary = json.loads((out / "completion" / "ablation" / "summary.json").read_text())
    ab = summary["variants"]
    assert list(ab) == ["baseline", "+rectification", "+structural", "+residual"]
    assert all(np.isfinite(v["rmse_mm"]) for v in ab.values())
    # --variants: only the single-DCU baseline (the dcu input's unit), its finished training reused as it is
    base = out / "completion" / "ablation" / "baseline"
    stamp = (base / "manifest.json").stat().st_mtime_ns
    assert main(["run", "ablation", *common, "--variants", "baseline", "--set", "completion.width=0.05",
                 "--set", "completion.epochs=1", "--set", "completion.crop_h=32", "--set", "completion.crop_w=64",
                 "--set", "completion.top_crop=8", "--set", "completion.batch_size=2",
                 "--set", "completion.max_train_frames=3"]) == 0
    only = json.loads((out / "completion" / "ablation" / "summary.json").read_text())["variants"]
    assert only == {"baseline": ab["baseline"]} and (base / "manifest.json").stat().st_mtime_ns == stamp
    meta = torch.load(base / "model.pt", weights_only=True)["meta"]
    # the budget counts the frames trained on (3 of the tree's 4 train frames), not the train split's
    assert len(list((depth_tree / "train").rglob("groundtruth/image_02/*.png"))) == 4
    assert summary["budget"]["train_frames"] == meta["train_settings"]["frames"] == 3
    assert (meta["residual"], meta["rectification"], meta["depth_input"]) == (False, False, "sparse_mask")


def test_ablation_variants_parse_and_refuse_unknown_names(capsys):
    from pipeline.runs.completion_studies import ablation_variants

    assert ablation_variants("+residual, baseline") == ("baseline", "+residual")  # the table's order
    assert ablation_variants("structural") == ("+structural",)
    with pytest.raises(SystemExit) as e:
        main(["run", "ablation", "--variants", "baseline,dcu"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--variants" in err and "dcu" in err and "Traceback" not in err


def test_sparsity_reads_the_configured_weights(depth_tree, tmp_path, capsys):
    """``completion.weights`` is the default of ``--weights`` (it used to be ignored for the shipped file)."""
    missing = tmp_path / "configured.pt"
    assert main(["run", "sparsity", "--data", str(depth_tree), "--out", str(tmp_path / "o"),
                 "--set", f"completion.weights={missing}"]) == 2
    err = capsys.readouterr().err
    assert str(missing) in err and "Traceback" not in err
