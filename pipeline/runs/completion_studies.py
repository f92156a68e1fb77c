"""The paper's completion studies as commands: Tables 2, 3, 4 and the post-processing sweep.

- ``pipeline run rectification-quality``: density, MAE, RMSE and KITTI outliers of sparse, rectified, GT and
  GT+ against the dense truth (the synthetic world's ``proj_depth/dense``; KITTI has none, the paper used
  KITTI 2015's stereo GT);
- ``pipeline run postprocess-sweep``: kept GT points and RMSE on kept pixels for no PP, 10, 5, 3, 1 m and the
  dynamic rule, on the predictions of ``pipeline run completion`` (run first);
- ``pipeline run sparsity``: 64, 32, 16 lines (range-view subsampling) through the same model;
- ``pipeline run ablation``: baseline, +rectification, +structural loss, +residual, each trained with the
  same budget and data as ``train completion`` (the config's ``completion`` section, the train split and
  ``data.extra_train_worlds``) and scored on the val split; ``--variants baseline`` trains and scores only the
  single-DCU baseline (its ``model.pt`` is the ``dcu`` input of ``run detection`` and ``run slam``).

Each writes ``<out>/completion/<study>/summary.json`` and ``summary.md`` (with the paper's KITTI numbers
beside, labelled as such).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from pipeline.errors import DataError
from pipeline.fsutil import write_text_atomic
from pipeline.report import markdown_table
from pipeline.runs.common import add_run_args
from pipeline.runs.completion import (
    PredictJob,
    completion_training,
    data_for,
    experiment_config,
    frame_items,
    prediction_stage,
    train_data_for,
)
from pipeline.runs.depth_maps import completion_weights
from pipeline.stages import positive_int

PAPER_TABLE2 = {"sparse": (3.99, 509, 2545, 2.12), "rectified": (3.54, 256, 644, 0.87),
                "GT": (14.43, 388, 938, 2.33), "GT+": (15.80, 372, 923, 2.21)}
PAPER_PP = {"none": (100.0, 802), "10m": (99.67, 672), "5m": (99.28, 605), "3m": (98.81, 552),
            "1m": (96.63, 426), "dynamic": (89.70, 324)}
PAPER_SPARSITY = {64: (795.97, 829.87), 32: (1780.55, 2031.23), 16: (1989.48, 2357.61)}
PAPER_ABLATION = {"baseline": (829.87, 1596.22, 2794.98), "+rectification": (822.10, 1572.31, 2367.21),
                  "+structural": (810.38, 1392.73, 2271.23), "+residual": (795.97, 1335.20, 2171.76)}
ABLATION = (("baseline", dict(rectification=False, structural_loss=False, residual=False)),
            ("+rectification", dict(rectification=True, structural_loss=False, residual=False)),
            ("+structural", dict(rectification=True, structural_loss=True, residual=False)),
            ("+residual", dict(rectification=True, structural_loss=True, residual=True)))


def register(groups) -> None:
    for name, fn, help_text in (
        ("rectification-quality", run_rectification_quality, "paper Table 2: sparse / rectified / GT / GT+ vs dense truth"),
        ("postprocess-sweep", run_postprocess_sweep, "paper Table 5 (PP): kept GT points and RMSE per threshold"),
        ("sparsity", run_sparsity, "paper Table 4: 64 / 32 / 16 LiDAR lines"),
        ("ablation", run_ablation, "paper Table 3: baseline, +rectification, +structural loss, +residual"),
    ):
        p = groups["run"].add_parser(name, help=help_text, description=help_text)
        add_run_args(p, per_frame=False)
        p.add_argument("--split", default="val", help="split (default val)")
        p.add_argument("--max-frames", type=positive_int, default=None, help="only the first N frames")
        if name == "ablation":
            p.add_argument("--variants", type=ablation_variants, default=tuple(n for n, _ in ABLATION),
                           metavar="LIST", help="comma-separated variants among baseline, +rectification, "
                           "+structural, +residual (the leading + may be left out; default: all four)")
            p.add_argument("--workers", type=positive_int, default=1,
                           help="worker processes rendering the embedded worlds the training needs (default 1)")
        if name in ("sparsity", "postprocess-sweep"):
            p.add_argument("--weights", type=Path, default=None,
                           help="checkpoint (default: completion.weights, else the shipped weights)")
        p.set_defaults(func=fn)


def _write(out: Path, summary: dict, md: str) -> None:
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    write_text_atomic(out / "summary.md", md)
    print(md)
    print(f"summary: {out / 'summary.json'}")


# ----------------------------------------------------------------------------------------- Table 2
def rectification_quality_frame(sparse: np.ndarray, gt: np.ndarray, dense_truth: np.ndarray,
                                threshold_m: float) -> dict[str, dict[str, float]]:
    """Density [%], MAE / RMSE [mm] and KITTI outliers [%] of sparse, rectified, GT and GT+ vs the dense truth."""
    from pipeline.completion import gt_plus, pseudo_depth, rectify
    from pipeline.eval.depth import density, kitti_outlier_ratio, valid_pixel_errors

    rect = rectify(sparse, pseudo_depth(sparse), threshold_m)
    maps = {"sparse": sparse, "rectified": rect, "GT": gt, "GT+": gt_plus(gt, rect)}
    out = {}
    for name, m in maps.items():
        mae, rmse, _ = valid_pixel_errors(m, dense_truth)
        out[name] = {"density_pct": 100 * density(m), "mae_mm": 1e3 * mae, "rmse_mm": 1e3 * rmse,
                     "outliers_pct": 100 * kitti_outlier_ratio(m, dense_truth)}
    return out


def run_rectification_quality(args: argparse.Namespace) -> int:
    from pipeline.completion.dataset import load_frame
    from pipeline.kitti.files import read_depth_png

    cfg = experiment_config(args)
    src = data_for(args, cfg)
    items = frame_items(src.root, args.split)[: args.max_frames]
    rows = []
    for _, f in items:
        if f.dense is None:
            raise DataError("this study needs a dense truth (proj_depth/dense/image_02, as the synthetic world "
                            "writes; KITTI has none)", f.sparse)
        _, sparse, gt = load_frame(f)
        rows.append(rectification_quality_frame(sparse, gt, read_depth_png(f.dense), cfg.completion.rectify_threshold_m))
    keys = ("density_pct", "mae_mm", "rmse_mm", "outliers_pct")
    summary = {"data": src.label, "split": args.split, "frames": len(rows),
               "rectify_threshold_m": cfg.completion.rectify_threshold_m,
               "maps": {m: {k: float(np.nanmean([r[m][k] for r in rows])) for k in keys} for m in rows[0]}}
    table = markdown_table(["map", "density %", "MAE mm", "RMSE mm", "KITTI outliers %", "paper (KITTI 2015)"],
                           [[m, *(f"{v[k]:.2f}" for k in keys), " / ".join(str(x) for x in PAPER_TABLE2[m])]
                            for m, v in summary["maps"].items()])
    md = (f"# Rectification quality (paper Table 2)\n\nData: {src.label}; reference: the dense truth; "
          f"threshold {cfg.completion.rectify_threshold_m} m.\nThe paper's column is its KITTI 2015 result "
          "(density / MAE / RMSE / outliers), not this data's.\n\n" + table + "\n")
    _write(args.out / "completion" / "rectification-quality", summary, md)
    return 0


# ----------------------------------------------------------------------------------------- PP sweep
SWEEP = (("none", None), ("10m", 10.0), ("5m", 5.0), ("3m", 3.0), ("1m", 1.0), ("dynamic", "dynamic"))


def postprocess_sweep_frame(pred: np.ndarray, pseudo: np.ndarray, gt: np.ndarray) -> dict[str, tuple[int, int, float]]:
    """Per threshold: (kept GT pixels, GT pixels with a prediction, summed squared error [m^2] on kept pixels)."""
    from pipeline.completion.postprocess import keep_mask

    has_gt = gt > 0
    base = int((has_gt & (pred > 0)).sum())
    out = {}
    for name, thr in SWEEP:
        keep = keep_mask(pred, pseudo, thr) & has_gt
        e = pred[keep].astype(np.float64) - gt[keep]
        out[name] = (int(keep.sum()), base, float(np.sum(e * e)))
    return out


def run_postprocess_sweep(args: argparse.Namespace) -> int:
    from pipeline.completion import pseudo_depth
    from pipeline.completion.dataset import load_frame
    from pipeline.kitti.files import read_depth_png

    cfg = experiment_config(args)
    src = data_for(args, cfg)
    weights = completion_weights(cfg.completion, args.weights)
    items = frame_items(src.root, args.split)[: args.max_frames]
    # the predictions of `pipeline run completion` for these weights and this tree: reused, or made now
    job = PredictJob(str(weights), cfg.completion.device, str(args.out / "completion" / args.split / "pred"),
                     str(src.root), False, cfg.completion.pp_mode, cfg.completion.pp_threshold_m)
    prediction_stage(job, src.root).run(job, items, key=job.key, inputs=job.inputs, outputs=job.outputs,
                                        desc=f"completion {args.split}")
    acc = {name: [0, 0, 0.0] for name, _ in SWEEP}
    for rel, f in items:
        p = Path(job.pred_root) / "dense" / rel
        _, sparse, gt = load_frame(f)
        for name, (kept, base, sse) in postprocess_sweep_frame(read_depth_png(p), pseudo_depth(sparse), gt).items():
            acc[name][0] += kept
            acc[name][1] += base
            acc[name][2] += sse
    res = {name: {"kept_gt_pct": 100.0 * k / max(b, 1), "rmse_mm": 1e3 * float(np.sqrt(s / max(k, 1)))}
           for name, (k, b, s) in acc.items()}
    summary = {"data": src.label, "split": args.split, "frames": len(items), "weights": str(weights),
               "thresholds": res,
               "note": "RMSE over all kept GT pixels of the split (pooled), predictions of pipeline run completion"}
    table = markdown_table(["threshold", "kept GT points %", "RMSE mm", "paper (KITTI): kept % / RMSE mm"],
                           [[n, f"{v['kept_gt_pct']:.2f}", f"{v['rmse_mm']:.1f}",
                             f"{PAPER_PP[n][0]} / {PAPER_PP[n][1]}"] for n, v in res.items()])
    md = (f"# Post-processing sweep (paper Table 5)\n\nData: {src.label}. The paper's column is its KITTI result.\n"
          "RMSE is pooled over all kept GT pixels of the split (`pipeline run completion` averages per frame).\n\n"
          + table + "\n")
    _write(args.out / "completion" / "postprocess-sweep", summary, md)
    return 0


# ----------------------------------------------------------------------------------------- Table 4
def run_sparsity(args: argparse.Namespace) -> int:
    from pipeline.completion.dataset import load_frame, prepare_inputs
    from pipeline.completion.infer import Completer
    from pipeline.completion.sparsity import subsample_lines
    from pipeline.eval.depth import depth_errors
    from pipeline.kitti.calib import read_raw_calib

    cfg = experiment_config(args)
    src = data_for(args, cfg)
    weights = completion_weights(cfg.completion, args.weights)
    comp = Completer.from_checkpoint(weights, device=cfg.completion.device)
    items = frame_items(src.root, args.split)[: args.max_frames]
    res: dict[int, dict[str, list[float]]] = {n: {"dense": [], "pseudo": []} for n in (64, 32, 16)}
    for _, f in items:
        if f.calib is None:
            raise DataError("the sparsity study needs the drive's raw calibration (calib_velo_to_cam.txt)", f.sparse)
        calib = read_raw_calib(*f.calib)
        rgb, sparse, gt = load_frame(f)
        for lines in (64, 32, 16):
            s = subsample_lines(sparse, calib, 64 // lines)
            inputs = prepare_inputs(rgb, s, gt, rectification=comp.rectification,
                                    rectify_threshold_m=comp.rectify_threshold_m)
            dense, _ = comp.predict(inputs)
            res[lines]["dense"].append(depth_errors(dense, gt).rmse_m * 1e3)
            res[lines]["pseudo"].append(depth_errors(inputs.pseudo, gt).rmse_m * 1e3)
    summary = {"data": src.label, "split": args.split, "frames": len(items), "weights": str(weights),
               "rmse_mm": {str(n): {k: float(np.mean(v)) for k, v in r.items()} for n, r in res.items()}}
    table = markdown_table(
        ["lines", "DenseLiDAR RMSE mm", "pseudo depth RMSE mm", "paper (KITTI): DenseLiDAR / baseline"],
        [[str(n), f"{v['dense']:.1f}", f"{v['pseudo']:.1f}", f"{PAPER_SPARSITY[n][0]} / {PAPER_SPARSITY[n][1]}"]
         for n, v in ((int(k), v) for k, v in summary["rmse_mm"].items())])
    md = (f"# Sparsity (paper Table 4)\n\nData: {src.label}; the model trained on 64 lines, fed 32 and 16 lines "
          "made by range-view subsampling. The paper's column is its KITTI result.\n\n" + table + "\n")
    _write(args.out / "completion" / "sparsity", summary, md)
    return 0


# ----------------------------------------------------------------------------------------- Table 3
def ablation_variants(text: str) -> tuple[str, ...]:
    """``"baseline,+residual"`` -> the variants' names in :data:`ABLATION`'s order (a leading ``+`` optional)."""
    known = {n.lstrip("+"): n for n, _ in ABLATION}
    asked = [s.strip().lstrip("+") for s in text.split(",") if s.strip()]
    bad = [s for s in asked if s not in known]
    if bad or not asked:
        raise argparse.ArgumentTypeError(f"variants must be some of {', '.join(n for n, _ in ABLATION)}; "
                                         f"got {text!r}")
    return tuple(n for n, _ in ABLATION if n.lstrip("+") in asked)


def run_ablation(args: argparse.Namespace) -> int:
    from pipeline.completion.dataset import load_frame
    from pipeline.completion.infer import Completer
    from pipeline.completion.rectify import gt_plus, rectify
    from pipeline.eval.depth import depth_errors, rmse_edge, rmse_gt_plus
    from pipeline.stages import run_stage

    cfg = experiment_config(args)
    src = data_for(args, cfg)
    train_src = train_data_for(args, cfg)
    items = frame_items(src.root, args.split)[: args.max_frames]
    base = args.out / "completion" / "ablation"
    results, train_frames = {}, 0
    for name, switches in ABLATION:
        if name not in args.variants:
            continue
        ccfg = replace(cfg.completion, **switches)
        out = base / name.lstrip("+")
        # the training of `train completion` (same frames, same rule of what makes a finished run reusable)
        stage, work = completion_training(ccfg, train_src, out, cfg.run.seed, f"ablation {name}",
                                          progress=lambda msg, name=name: print(f"[{name}] {msg}", flush=True))
        run_stage(stage, work)
        comp = Completer.from_checkpoint(out / "model.pt", device=cfg.completion.device)
        # the frames trained on (the split's and extra worlds' train frames, less the held-out drives)
        train_frames = comp.meta["train_settings"]["frames"]
        rows = []
        for _, f in items:
            rgb, sparse, gt = load_frame(f)
            res = comp(rgb, sparse, gt)
            gtp = gt_plus(gt, rectify(sparse, res.inputs.pseudo, cfg.completion.rectify_threshold_m))
            rows.append((depth_errors(res.dense, gt).rmse_m, rmse_gt_plus(res.dense, gtp),
                         rmse_edge(res.dense, gtp, res.inputs.pseudo_gt)))
        m = 1e3 * np.nanmean(np.array(rows), axis=0)
        results[name] = {"rmse_mm": float(m[0]), "rmse_gt_plus_mm": float(m[1]), "rmse_edge_mm": float(m[2])}
    summary = {"data": src.label, "train_data": train_src.train_label, "split": args.split, "frames": len(items),
               "budget": {"epochs": cfg.completion.epochs, "width": cfg.completion.width,
                          "train_frames": train_frames},
               "variants": results}
    table = markdown_table(["variant", "RMSE mm", "RMSE_GT+ mm", "RMSE_Edge mm", "paper (KITTI val)"],
                           [[n, f"{v['rmse_mm']:.1f}", f"{v['rmse_gt_plus_mm']:.1f}", f"{v['rmse_edge_mm']:.1f}",
                             " / ".join(str(x) for x in PAPER_ABLATION[n])] for n, v in results.items()])
    md = (f"# Ablation (paper Table 3)\n\nData: {src.label}; every variant trained on {train_src.train_label} "
          f"({train_frames} frames) with the same budget ({cfg.completion.epochs} epochs, width "
          f"{cfg.completion.width}). The paper's column is its KITTI val result.\n\n" + table + "\n")
    _write(base, summary, md)
    return 0
