"""``pipeline train|run detection`` end to end on the real KITTI sample frames, and its bad-input errors."""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
import torch

from detection.export import read_shard
from detection.model import FPointNetV1
from detection.train import TrainConfig, save_checkpoint, training_settings
from pipeline.cli import main
from pipeline.completion.pseudo_depth import pseudo_depth
from pipeline.config import ExperimentConfig, load_config
from pipeline.eval.detection import evaluate_detection_dirs
from pipeline.kitti.calib import read_object_calib
from pipeline.kitti.files import read_depth_png, read_labels, read_png_info, read_rgb_detections, read_velodyne
from pipeline.kitti.geometry import project_velo, sparse_depth_from_scan
from pipeline.runs.detection import TRAIN_KEYS, train_config
from pipeline.torchutil import load_checkpoint

TINY = ["--set", "detection.width=0.125", "--set", "detection.n_points=64", "--set", "detection.m_points=32",
        "--set", "detection.seeds=[0]", "--set", "detection.holdout_frames=0", "--set", "detection.patience=0",
        "--set", "detection.epochs=1", "--set", "detection.batch_size=4", "--set", "detection.device=cpu",
        "--set", "completion.device=cpu"]
VAL_IDS = ["000001", "000002", "000004", "000005"]


@pytest.fixture(autouse=True)
def _one_thread_and_clean_log(one_thread_clean_log):
    """One torch thread and a clean run log for every test here (the shared fixture)."""


def error_lines(capsys) -> list[str]:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return [line for line in err.splitlines() if line.startswith("error:")]


def expected_sparse_frustums(tree, min_height=25.0, min_points=5) -> int:
    """Detection rows of the present val frames that F-PointNet keeps: class known, >= 25 px, >= 5 scan points."""
    dets = read_rgb_detections(tree / "rgb_detections" / "rgb_detection_val.txt")
    n = 0
    for fid in VAL_IDS:
        calib = read_object_calib(tree / "training" / "calib" / f"{fid}.txt")
        info = read_png_info(tree / "training" / "image_2" / f"{fid}.png")
        vu, _, _ = project_velo(read_velodyne(tree / "training" / "velodyne" / f"{fid}.bin"), calib,
                                (info.height, info.width))
        for box, cls in zip(dets.boxes[dets.frame_ids == int(fid)], dets.classes[dets.frame_ids == int(fid)]):
            x1, y1, x2, y2 = box
            inside = (vu[:, 1] >= x1) & (vu[:, 1] < x2) & (vu[:, 0] >= y1) & (vu[:, 0] < y2)
            n += cls in ("Car", "Pedestrian", "Cyclist") and y2 - y1 >= min_height and inside.sum() >= min_points
    return n


@pytest.mark.slow
def test_train_and_run_detection_end_to_end(tree, zero_residual, tmp_path, capsys):
    out = tmp_path / "out"
    args = ["--data", str(tree), "--out", str(out), *TINY, "--set", f"completion.weights={zero_residual}"]
    for name in ("sparse", "dense_pp"):
        assert main(["train", "detection", "--input", name, *args]) == 0
        assert (out / "detection" / "weights" / name / "seed0.pt").is_file()
    # the training frustums: 2 train frames (000000, 000003), one box each, 5 jittered copies per box
    train_fs = read_shard(out / "detection" / "frustums" / "train" / "sparse" / "train_sparse.npz")
    assert train_fs.has_labels and set(train_fs.frame_ids.tolist()) <= {0, 3} and 6 <= len(train_fs) <= 10
    assert set(train_fs.types.tolist()) == {"Car", "Pedestrian"}

    weights = out / "detection" / "weights"
    assert main(["run", "detection", "--split", "val", "--inputs", "sparse,dense_pp", "--weights", str(weights),
                 *args]) == 0
    run_dir = out / "detection" / "val"
    summary = json.loads((run_dir / "summary.json").read_text())
    assert list(summary) == ["data", "split", "recall_points", "inputs", "seeds", "frames", "frustums", "cross",
                             "deltas", "claims", "checks", "fill", "objects", "detector_2d", "valid_gt", "bootstrap"]
    assert summary["split"] == "val" and summary["recall_points"] == 40 and summary["frames"] == 4
    assert summary["seeds"] == 1 and summary["bootstrap"]["resamples"] == 1000
    # the protocol's parts: the cross matrix's diagonal is the inputs' own AP, a delta and its interval per class,
    # the two dense_pp-vs-sparse claims, the fill of the depth input, the per-object view
    for name in ("sparse", "dense_pp"):
        assert summary["cross"][name][name] == summary["inputs"][name]
    d = summary["deltas"]["dense_pp"]["Pedestrian"]
    assert len(d["delta"]) == 3 and all(lo <= v <= hi for v, (lo, hi) in zip(d["delta"], d["ci95"]))
    assert [(c["input"], c["class"]) for c in summary["claims"]] == [("dense_pp", "Pedestrian"), ("dense_pp", "Cyclist")]
    assert {c["verdict"] for c in summary["claims"]} <= {"holds", "refuted", "inconclusive"}
    assert summary["fill"]["sparse"]["Car"]["received_share"] == 0.0  # the scan alone has no depth-map points
    # where the points lie against the real cars (frustums from detections on them): the scan's on the car, no
    # filled point to place
    car = summary["fill"]["sparse"]["Car"]
    assert car["matched_frustums"] >= 1 and 0.5 < car["scan_in_box"] <= 1 and car["fill_in_box"] is None
    assert summary["valid_gt"]["Car"] == [0, 2, 2] and summary["objects"]["sparse"]["Pedestrian"]["objects"] >= 1
    assert list(summary["inputs"]) == ["sparse", "dense_pp"]
    # frustums from the real detection file, counted here independently of the frustum code
    assert summary["frustums"]["sparse"] == expected_sparse_frustums(tree)
    # sparse_fill never has fewer candidate points than the scan alone, so it keeps at least as many boxes
    assert summary["frustums"]["dense_pp"] >= summary["frustums"]["sparse"]
    for name in ("sparse", "dense_pp"):
        data = run_dir / name / "seed0" / "data"
        assert sorted(p.stem for p in data.glob("*.txt")) == VAL_IDS  # empty files for frames without boxes
        lines = [ln for fid in VAL_IDS for ln in (data / f"{fid}.txt").read_text().splitlines()]
        assert len(lines) == summary["frustums"][name] and all(len(ln.split()) == 16 for ln in lines)
        for fid in VAL_IDS:
            d = read_labels(data / f"{fid}.txt")
            assert len(d) == 0 or (d.score is not None and np.all((d.score >= 0) & (d.score <= 1)))
        # the project's evaluator scores the written files to exactly the summary's numbers
        ids = tmp_path / "ids.txt"
        ids.write_text("\n".join(VAL_IDS) + "\n")
        res = evaluate_detection_dirs(tree / "training" / "label_2", data, ids)
        for c in ("Car", "Pedestrian", "Cyclist"):
            for k in ("3d", "bev", "2d"):
                for got, want, n_gt in zip(summary["inputs"][name][c][k], res.ap_r40[c][k], res.num_gt[c]):
                    assert got is None if n_gt == 0 else got == pytest.approx(want)
        # the real val frames hold two moderate Cars (both under 40 px: no easy one) and no valid Cyclist (the one
        # there is occluded 3): n/a, not 0, where nothing can be found
        assert list(res.num_gt["Car"]) == [0, 2, 2] and list(res.num_gt["Cyclist"]) == [0, 0, 0]
        car = summary["inputs"][name]["Car"]["3d"]
        assert car[0] is None and car[1] is not None and summary["inputs"][name]["Cyclist"]["3d"] == [None] * 3
    # the cached depth map: with a zero residual and a prediction equal to the pseudo depth, PP keeps it all
    calib = read_object_calib(tree / "training" / "calib" / "000001.txt")
    info = read_png_info(tree / "training" / "image_2" / "000001.png")
    sparse = sparse_depth_from_scan(read_velodyne(tree / "training" / "velodyne" / "000001.bin"), calib,
                                    (info.height, info.width))
    cached = read_depth_png(out / "detection" / "depth" / "completion" / "dense_pp" / "000001.png")
    np.testing.assert_allclose(cached, pseudo_depth(sparse), atol=1 / 256 + 1e-3)
    md = (run_dir / "summary.md").read_text()
    assert "| Sparse LiDAR (`sparse`) |" in md and "paper, KITTI: DenseLiDAR (w PP) | 85.52 | 72.33" in md
    assert "KITTI-layout data at" in md and "SYNTHETIC" not in md
    assert (run_dir / "figures" / "bev_000001_sparse.png").is_file()
    # a rerun reuses the frustum stages and rewrites identical results
    before = (run_dir / "sparse" / "seed0" / "data" / "000004.txt").read_text()
    shard = out / "detection" / "frustums" / "val" / "sparse" / "val_sparse.npz"
    stamp = shard.stat().st_mtime_ns
    assert main(["run", "detection", "--inputs", "sparse", "--weights", str(weights), *args]) == 0
    assert shard.stat().st_mtime_ns == stamp
    assert (run_dir / "sparse" / "seed0" / "data" / "000004.txt").read_text() == before


def test_detection_file_naming_a_missing_frame(tree, tmp_path, capsys):
    weights = tmp_path / "w"
    _tiny_checkpoint(weights / "sparse.pt")
    bad = tmp_path / "dets.txt"
    bad.write_text((tree / "rgb_detections" / "rgb_detection_val.txt").read_text().splitlines()[0] + "\n"
                   "dataset/KITTI/object/training/image_2/999999.png 2 0.9 100 150 200 250\n")
    assert main(["run", "detection", "--inputs", "sparse", "--data", str(tree), "--out", str(tmp_path / "o"),
                 "--weights", str(weights), "--detections", str(bad), *TINY]) == 2
    err = error_lines(capsys)
    assert len(err) == 1 and str(bad) in err[0] and "999999" in err[0]


def test_weights_missing_a_class_or_an_input(tree, tmp_path, capsys):
    weights = tmp_path / "w"
    _tiny_checkpoint(weights / "sparse.pt", classes=("Car",))
    common = ["--data", str(tree), "--out", str(tmp_path / "o"), "--weights", str(weights), *TINY]
    assert main(["run", "detection", "--inputs", "sparse", *common]) == 2
    err = error_lines(capsys)
    assert len(err) == 1 and str(weights / "sparse.pt") in err[0] and "Pedestrian" in err[0]
    _tiny_checkpoint(weights / "sparse.pt")
    assert main(["run", "detection", "--inputs", "sparse,dense", *common]) == 2
    err = error_lines(capsys)
    assert len(err) == 1 and str(weights / "dense.pt") in err[0] and "--input dense" in err[0]
    assert not (tmp_path / "o" / "detection" / "val" / "summary.json").exists()


def _tiny_checkpoint(path, classes=("Car", "Pedestrian", "Cyclist"), n_points=64, seed=0):
    torch.manual_seed(seed)
    model = FPointNetV1(width=0.125, n_points=n_points, n_object_points=32, n_classes=len(classes))
    save_checkpoint(path, model, None, 0, TrainConfig(width=0.125, n_points=n_points, n_object_points=32,
                                                      classes=tuple(classes), seed=seed), [])


def test_seeds_and_the_n_study_in_the_summary(tree, tmp_path):
    weights, study = tmp_path / "w", tmp_path / "n96"
    for k in (0, 1):
        _tiny_checkpoint(weights / "sparse" / f"seed{k}.pt", seed=k)
    _tiny_checkpoint(study / "sparse" / "seed5.pt", n_points=96, seed=15)  # the study's own seeds, not the run's
    out = tmp_path / "o"
    assert main(["run", "detection", "--inputs", "sparse", "--data", str(tree), "--out", str(out), "--weights",
                 str(weights), *TINY, "--set", "detection.seeds=[0,1]", "--set",
                 f"detection.n_study_weights={study}"]) == 0
    s = json.loads((out / "detection" / "val" / "summary.json").read_text())
    assert s["seeds"] == 2
    for k in (0, 1):  # one result folder per detector
        assert sorted(p.stem for p in (out / "detection" / "val" / "sparse" / f"seed{k}" / "data").glob("*.txt")) == VAL_IDS
    # the N study: the N = 96 detectors on their own N = 96 frustums (a cache beside the N = 64 one)
    assert list(s["n_study"]["inputs"]["sparse"]) == ["64", "96"]
    assert s["n_study"]["deltas"]["sparse"]["n_points"] == [64, 96]
    assert s["n_study"]["seeds"]["sparse"] == {"64": 2, "96": 1}
    assert s["n_study"]["inputs"]["sparse"]["96"]["Car"]["3d_std"][1:] == [0.0, 0.0]  # one seed: no spread
    assert (out / "detection" / "frustums" / "val" / "sparse_n96" / "val_sparse.npz").is_file()
    assert (out / "detection" / "frustums" / "val" / "sparse" / "val_sparse.npz").is_file()
    md = (out / "detection" / "val" / "summary.md").read_text()
    assert "## N study" in md and "Detectors per input (training seeds): 2" in md
    assert "| 2 / 1 |" in md  # the seeds each N has
    # a seed the folder lacks: one line naming the file
    with pytest.raises(Exception) as e:
        from pipeline.config.detection import DetectionConfig
        from pipeline.runs.detection import detector_files

        detector_files("sparse", weights, DetectionConfig(seeds=(0, 1, 2)))
    assert "seed2.pt" in str(getattr(e.value, "path", "")) and "--seed 2" in str(e.value)


def test_worlds_needs_the_embedded_default_and_world_seeds(tree, tmp_path, capsys):
    common = ["run", "detection", "--out", str(tmp_path / "o"), *TINY]
    assert main([*common, "--data", str(tree), "--worlds", "1,2"]) == 2
    err = error_lines(capsys)
    assert len(err) == 1 and "--worlds" in err[0] and "without --data" in err[0]
    for bad in ("1,x", "1,1", "-3"):
        assert main([*common, "--worlds", bad]) == 2
        err = error_lines(capsys)
        assert len(err) == 1 and "--worlds must list" in err[0]


def test_the_detection_section_reaches_the_trainer():
    """train_config passes the section's training values on (fill dropout with the extraction's min_points), and
    every one of them is a stage key, so that changing it retrains."""
    dc = load_config(ExperimentConfig, None, ["detection.fill_dropout=0.25", "detection.min_points=7",
                                              "detection.class_balance=0.3", "detection.m_points=64"]).detection
    tc = train_config(dc, seed=4)
    assert (tc.fill_dropout, tc.fill_dropout_min_points, tc.class_balance, tc.n_object_points, tc.seed) == \
        (0.25, 7, 0.3, 64, 4)
    assert {"fill_dropout", "min_points"} <= set(TRAIN_KEYS) <= {f.name for f in fields(dc)}


# what each shipped input's detectors were trained with beyond configs/detection_default.yaml, named by hand
# (pipeline/weights/README.md): the dcu detectors predate fill dropout (and its keys); the sparse ones predate its
# keys, which do nothing to frustums of the scan alone
SHIPPED_DETECTOR_SETS = {"sparse": [], "dense": [], "dense_pp": [], "dcu": ["detection.fill_dropout=0"]}


# the N study's shipped detectors (pipeline/weights/detection_n1024): every seed trained so far, of configs/detection_n1024.yaml
SHIPPED_N_STUDY_INPUTS = ("sparse", "dense_pp")


@pytest.mark.parametrize("folder,config,name", [("detection", "detection_default.yaml", n)
                                                for n in sorted(SHIPPED_DETECTOR_SETS)]
                         + [("detection_n1024", "detection_n1024.yaml", n) for n in SHIPPED_N_STUDY_INPUTS])
def test_the_shipped_detectors_are_their_config(folder, config, name):
    repo = Path(__file__).resolve().parents[3]
    dc = load_config(ExperimentConfig, repo / "configs" / config, SHIPPED_DETECTOR_SETS[name]).detection
    files = sorted((repo / "pipeline" / "weights" / folder / name).glob("seed*.pt"))
    seeds = [int(p.stem[4:]) for p in files]
    if folder == "detection":  # the comparison's detectors: exactly the config's seeds
        assert seeds == list(dc.seeds)
    else:  # the N study's: some of them (it reads every seed present), the first first
        assert seeds and seeds == list(dc.seeds[:len(seeds)])
    for seed, path in zip(seeds, files):
        got = load_checkpoint(path)["meta"]["train_settings"]
        want = training_settings(train_config(dc, seed))
        if "fill_dropout" not in got:  # trained before the key existed: without it, or on the scan alone
            assert name == "sparse" or want["fill_dropout"] == 0.0
            want = {k: v for k, v in want.items() if not k.startswith("fill_dropout")}
        assert {k: v for k, v in got.items() if k != "frustums_sha256"} == want, path.name
