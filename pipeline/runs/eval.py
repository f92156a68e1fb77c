"""``pipeline eval depth|detection|odometry``: score predictions with the official KITTI metrics.

Each command parses its arguments, calls one library function of :mod:`pipeline.eval`, prints a devkit-like
table and optionally writes the JSON report (atomically).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from pipeline.fsutil import write_text_atomic


def register(groups) -> None:
    g = groups["eval"]
    p = g.add_parser("depth", help="KITTI depth-completion metrics (MAE, RMSE, iMAE, iRMSE) of uint16 PNGs",
                     description="Pair ground-truth and predicted uint16 depth PNGs by file name, fill the "
                     "prediction's holes as the devkit does, and average per-image MAE / RMSE / iMAE / iRMSE.")
    p.add_argument("--gt", type=Path, required=True, metavar="DIR", help="ground-truth depth PNGs")
    p.add_argument("--pred", type=Path, required=True, metavar="DIR", help="predicted depth PNGs (same names)")
    p.add_argument("--no-fill", action="store_true", help="skip the devkit's hole filling of the prediction")
    p.add_argument("--json", type=Path, metavar="FILE", help="write the report as JSON")
    p.set_defaults(func=run_depth)

    p = g.add_parser("detection", help="KITTI object AP (2D, BEV, 3D, AOS) of result files",
                     description="Score KITTI result files (16 columns) against label_2 ground truth with the "
                     "object devkit's AP for Car, Pedestrian and Cyclist.")
    p.add_argument("--gt", type=Path, required=True, metavar="LABEL_DIR", help="label_2 folder")
    p.add_argument("--pred", type=Path, required=True, metavar="RESULT_DIR",
                   help="result files NNNNNN.txt (a missing file means no detections)")
    p.add_argument("--ids", type=Path, metavar="FILE", help="frame ids to evaluate (default: every label file)")
    p.add_argument("--recall-points", type=int, choices=(40, 11), default=40, help="AP recall points (default 40)")
    p.add_argument("--loose", action="store_true",
                   help="the devkit's second overlap set (Car 0.7/0.5/0.5, others 0.5/0.25/0.25)")
    p.add_argument("--json", type=Path, metavar="FILE", help="write the report as JSON")
    p.set_defaults(func=run_detection)

    p = g.add_parser("odometry", help="KITTI odometry t_rel / r_rel and evo APE of a pose file",
                     description="The odometry devkit's t_rel / r_rel (segments of 100..800 m) and evo's APE of "
                     "an estimated KITTI pose file against ground truth.")
    p.add_argument("--gt", type=Path, required=True, metavar="POSES", help="ground-truth pose file")
    p.add_argument("--est", type=Path, required=True, metavar="POSES",
                   help="estimated pose file (12 columns, or 13 with a leading frame index)")
    p.add_argument("--align", choices=("none", "se3", "sim3"), default="none",
                   help="Umeyama alignment of the estimate before scoring (default: none, as the devkit)")
    p.add_argument("--json", type=Path, metavar="FILE", help="write the report as JSON")
    p.add_argument("--plots", type=Path, metavar="DIR",
                   help="write per_length.png (devkit-style errors per length) and trajectory.png there")
    p.set_defaults(func=run_odometry)


def _finite(obj):
    """Replace non-finite floats by None so that the JSON is standard."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def _write_json(path: Path | None, report: dict) -> None:
    if path is not None:
        write_text_atomic(path, json.dumps(_finite(report), indent=2) + "\n")


def run_depth(args: argparse.Namespace) -> int:
    from pipeline.eval.depth import evaluate_depth_dirs

    res = evaluate_depth_dirs(args.gt, args.pred, fill=not args.no_fill)
    rep = res.as_report()
    print(f"frames: {res.frames}{'' if not args.no_fill else ' (no hole filling)'}")
    print(f"MAE   [mm]   : {rep['mae_mm']:.2f}")
    print(f"RMSE  [mm]   : {rep['rmse_mm']:.2f}")
    print(f"iMAE  [1/km] : {rep['imae_per_km']:.2f}")
    print(f"iRMSE [1/km] : {rep['irmse_per_km']:.2f}")
    _write_json(args.json, rep)
    return 0


def run_detection(args: argparse.Namespace) -> int:
    from pipeline.eval.detection import evaluate_detection_dirs, format_table

    res = evaluate_detection_dirs(args.gt, args.pred, args.ids, loose=args.loose)
    print(f"frames: {res.frames}")
    print(format_table(res, args.recall_points))
    _write_json(args.json, res.as_report(args.recall_points))
    return 0


def run_odometry(args: argparse.Namespace) -> int:
    from pipeline.eval.odometry import evaluate_odometry_files

    res, traj_gt, traj_est = evaluate_odometry_files(args.gt, args.est, args.align)
    print(f"poses: {res.poses}, segments: {len(res.segments)}, align: {res.align}"
          + (f" (scale {res.scale:.6f})" if res.align == "sim3" else ""))
    print(f"{'length [m]':>10} {'segments':>9} {'t_err [%]':>10} {'r_err [deg/100m]':>17}")
    for length, v in res.per_length.items():
        print(f"{length:>10} {v.segments:>9} {v.t_rel_pct:>10.4f} {v.r_rel_deg_per_100m:>17.4f}")
    print(f"t_rel [%]          : {res.t_rel_pct:.4f}")
    print(f"r_rel [deg/100m]   : {res.r_rel_deg_per_100m:.4f}")
    print(f"APE RMSE [m] (evo) : {res.ape_rmse_m:.4f}")
    if args.plots is not None:
        from pipeline.eval.plots import plot_per_length_errors, plot_trajectories

        plot_per_length_errors(res, args.plots / "per_length.png")
        plot_trajectories([traj_gt, traj_est], ["ground truth", f"estimate ({res.align})"],
                          args.plots / "trajectory.png")
    _write_json(args.json, res.as_report())
    return 0
