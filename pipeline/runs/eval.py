"""``pipeline eval depth|detection|odometry``: score predictions with the official KITTI metrics.

Each command parses its arguments, calls one library function of :mod:`pipeline.eval`, prints a devkit-like
table and optionally writes the JSON report (atomically).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from pipeline.errors import DataError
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

    p = g.add_parser("odometry", help="KITTI odometry t_rel / r_rel and evo APE of pose files (KITTI or TUM)",
                     description="The odometry devkit's t_rel / r_rel (segments of 100..800 m) and evo's APE of "
                     "an estimated trajectory against ground truth: one pose file (--gt, --est) or every sequence "
                     "of a results folder (--gt-dir, --est-dir; files XX.txt matched by name, a sequence without "
                     "an estimate reported as missing, the average over all segments of all sequences as the "
                     "devkit's). KITTI files pair with the ground truth by frame, TUM files by timestamp with "
                     "evo's association.")
    p.add_argument("--gt", type=Path, metavar="POSES", help="ground-truth pose file")
    p.add_argument("--est", type=Path, metavar="POSES",
                   help="estimated pose file (KITTI: 12 columns, or 13 with a leading frame index; TUM: "
                   "timestamp tx ty tz qx qy qz qw)")
    p.add_argument("--gt-dir", type=Path, metavar="DIR", help="folder of ground-truth files XX.txt (KITTI poses/)")
    p.add_argument("--est-dir", type=Path, metavar="DIR", help="folder of estimates named like the ground truth")
    p.add_argument("--format", dest="fmt", choices=("kitti", "tum"), default="kitti",
                   help="the estimate's format (default kitti)")
    p.add_argument("--gt-format", choices=("kitti", "tum"), default=None,
                   help="the ground truth's format (default: kitti with --times, else --format)")
    p.add_argument("--times", type=Path, metavar="PATH",
                   help="timestamps of a KITTI ground truth, needed to pair a TUM estimate with it: the sequence's "
                   "times.txt (with --gt), or a folder with XX/times.txt or XX.txt (with --gt-dir, e.g. KITTI's "
                   "sequences/)")
    p.add_argument("--t-max-diff", "--t_max_diff", dest="t_max_diff", type=float, default=0.01, metavar="S",
                   help="evo's maximum timestamp difference for the association of a TUM estimate (default 0.01 s)")
    p.add_argument("--t-offset", "--t_offset", dest="t_offset", type=float, default=0.0, metavar="S",
                   help="evo's constant offset added to the estimate's timestamps for the association (default 0)")
    p.add_argument("--align", choices=("none", "se3", "sim3"), default="none",
                   help="Umeyama alignment of the estimate before scoring (default: none, as the devkit)")
    p.add_argument("--json", type=Path, metavar="FILE", help="write the report as JSON")
    p.add_argument("--md", type=Path, metavar="FILE", help="write the table as markdown")
    p.add_argument("--plots", type=Path, metavar="DIR",
                   help="write per_length.png (devkit-style errors per length) and trajectory.png there "
                   "(in DIR/XX/ per sequence with --gt-dir)")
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


def _odometry_inputs(args: argparse.Namespace) -> str:
    """``file`` or ``dir`` mode from the given paths; a DataError for any other combination."""
    single = (args.gt, args.est)
    folders = (args.gt_dir, args.est_dir)
    if all(x is not None for x in single) and all(x is None for x in folders):
        return "file"
    if all(x is not None for x in folders) and all(x is None for x in single):
        return "dir"
    raise DataError("eval odometry takes --gt and --est (one pose file) or --gt-dir and --est-dir (a results "
                    "folder), not a mix")


def _plot_odometry(res, traj_gt, traj_est, folder: Path) -> None:
    from pipeline.eval.plots import plot_per_length_errors, plot_trajectories

    plot_per_length_errors(res, folder / "per_length.png")
    plot_trajectories([traj_gt, traj_est], ["ground truth", f"estimate ({res.align})"], folder / "trajectory.png")


def _num(x: float, digits: int = 4) -> str:
    return f"{x:.{digits}f}" if math.isfinite(x) else "n/a"


def odometry_file_table(res) -> tuple[list[str], list[list[str]]]:
    """Header and rows of one estimate's per-length table (the devkit's lengths, then the pooled mean)."""
    head = ["length [m]", "segments", "t_err [%]", "r_err [deg/100m]"]
    rows = [[str(length), str(v.segments), _num(v.t_rel_pct), _num(v.r_rel_deg_per_100m)]
            for length, v in res.per_length.items()]
    rows.append(["all (t_rel, r_rel)", str(len(res.segments)), _num(res.t_rel_pct), _num(res.r_rel_deg_per_100m)])
    return head, rows


def odometry_dir_table(res) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the devkit's per-sequence table: each sequence's t_rel / r_rel, the missing ones, and
    the average over all segments of all sequences."""
    head = ["sequence", "poses", "segments", "t_rel [%]", "r_rel [deg/100m]", "APE RMSE [m]"]
    names = sorted(set(res.sequences) | set(res.missing))
    rows = []
    for name in names:
        if name in res.missing:
            rows.append([name, "missing", "", "", "", ""])
            continue
        r = res.sequences[name]
        rows.append([name, str(r.poses), str(len(r.segments)), _num(r.t_rel_pct), _num(r.r_rel_deg_per_100m),
                     _num(r.ape_rmse_m)])
    rows.append([f"all ({len(res.sequences)} scored)", "", str(res.segments), _num(res.t_rel_pct),
                 _num(res.r_rel_deg_per_100m), ""])
    return head, rows


def run_odometry(args: argparse.Namespace) -> int:
    from pipeline.eval.odometry_files import evaluate_odometry_dirs, evaluate_odometry_files
    from pipeline.report import markdown_table

    mode = _odometry_inputs(args)
    opts = dict(align=args.align, fmt=args.fmt, gt_fmt=args.gt_format, max_diff_s=args.t_max_diff,
                offset_s=args.t_offset)
    if mode == "file":
        res, traj_gt, traj_est = evaluate_odometry_files(args.gt, args.est, times_path=args.times, **opts)
        head, rows = odometry_file_table(res)
        title = (f"poses: {res.poses}, segments: {len(res.segments)}, align: {res.align}"
                 + (f" (scale {res.scale:.6f})" if res.align == "sim3" else ""))
        report = res.as_report()
    else:
        res, trajs = evaluate_odometry_dirs(args.gt_dir, args.est_dir, times_dir=args.times, **opts)
        head, rows = odometry_dir_table(res)
        title = (f"sequences: {len(res.sequences)} scored, {len(res.missing)} missing"
                 + (f" ({', '.join(res.missing)})" if res.missing else "") + f", align: {args.align}; "
                 "all = mean over all segments of all sequences (the devkit's average)")
        report = res.as_report()
    print(title)
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    for line in [head] + rows:
        print("  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(line, widths))))
    if mode == "file":
        print(f"t_rel [%]          : {res.t_rel_pct:.4f}")
        print(f"r_rel [deg/100m]   : {res.r_rel_deg_per_100m:.4f}")
        print(f"APE RMSE [m] (evo) : {res.ape_rmse_m:.4f}")
    else:
        print(f"t_rel [%] (all)        : {_num(res.t_rel_pct)}")
        print(f"r_rel [deg/100m] (all) : {_num(res.r_rel_deg_per_100m)}")
    if args.plots is not None:
        if mode == "file":
            _plot_odometry(res, traj_gt, traj_est, args.plots)
        else:
            for name, (traj_gt, traj_est) in trajs.items():
                _plot_odometry(res.sequences[name], traj_gt, traj_est, args.plots / name)
    _write_json(args.json, report)
    if args.md is not None:
        write_text_atomic(args.md, f"# KITTI odometry errors\n\n{title}\n\n{markdown_table(head, rows)}\n")
    return 0
