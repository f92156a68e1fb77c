"""``pipeline complete``: DenseLiDAR on one's own frames, as a tool (a top-level command, in no group).

One frame (``--image`` with ``--scan`` and ``--calib``, or with ``--sparse`` and optionally ``--calib`` or
``--intrinsics``) or a whole KITTI tree (``--data``) into uint16 depth PNGs; the work and the output layouts are in
:mod:`pipeline.runs.complete_frames`.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from pipeline.completion.backends import BACKENDS
from pipeline.errors import DataError
from pipeline.stages import add_frame_args

WHAT = ("sparse", "pseudo", "dense", "dense_pp")


def parse_what(text: str) -> tuple[str, ...]:
    """``--what``: a comma-separated subset of sparse, pseudo, dense, dense_pp."""
    kinds = tuple(k.strip() for k in text.split(",") if k.strip())
    bad = [k for k in kinds if k not in WHAT]
    if bad or not kinds:
        raise argparse.ArgumentTypeError(f"--what takes a comma-separated subset of {','.join(WHAT)}, got {text!r}")
    return kinds


def parse_intrinsics(text: str) -> np.ndarray:
    """``--intrinsics fx,fy,cx,cy`` [px] as a 3x3 K; DataError naming the option for anything else."""
    parts = text.split(",")
    try:
        vals = [float(v) for v in parts]
    except ValueError:
        vals = []
    if len(vals) != 4 or not all(math.isfinite(v) for v in vals) or vals[0] <= 0 or vals[1] <= 0:
        raise DataError(f"must be fx,fy,cx,cy: four finite numbers [px] with fx, fy > 0, got {text!r}",
                        "--intrinsics")
    fx, fy, cx, cy = vals
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def register_top(top) -> None:
    p = top.add_parser(
        "complete", help="complete your own frames: one frame or a KITTI tree into depth PNGs",
        description="DenseLiDAR on your own data: the sparse depth of a scan (or a sparse depth PNG), its "
        "pseudo depth and the dense depth without / with post-processing, as KITTI uint16 depth PNGs (m x 256). "
        "One frame: --image with --scan and --calib, or with --sparse (and --calib or --intrinsics, optional). "
        "A tree: --data (object split, odometry sequence, depth-completion drive or KITTI raw drive, or a tree of "
        "them).")
    one = p.add_argument_group("one frame")
    one.add_argument("--image", type=Path, metavar="PNG", help="camera-2 colour image")
    one.add_argument("--scan", type=Path, metavar="BIN", help="Velodyne scan (.bin, N x 4 float32)")
    one.add_argument("--sparse", type=Path, metavar="PNG", help="sparse depth PNG (uint16, m x 256) of the image")
    one.add_argument("--calib", type=Path, metavar="FILE", help="KITTI calibration of the frame (P2 projects the scan)")
    one.add_argument("--calib-format", choices=("object", "odometry"), default="object",
                     help="--calib is an object calib/*.txt (default) or an odometry calib.txt")
    one.add_argument("--intrinsics", metavar="fx,fy,cx,cy", help="camera intrinsics [px] when there is no KITTI "
                     "calibration (checked; the network does not use them)")
    tree = p.add_argument_group("a whole tree")
    tree.add_argument("--data", type=Path, metavar="PATH", help="KITTI object, odometry or depth-completion tree, "
                      "or one training|testing folder, sequences/XX folder or <split>/<drive>_sync folder, or a "
                      "KITTI raw <date> folder or <date>_drive_<NNNN>_sync folder")
    tree.add_argument("--split", default=None, metavar="A,B", help="only these: training,testing (object), "
                      "sequence ids (odometry), train,val (depth completion), drive folder names or NNNN numbers "
                      "(raw); default all present")
    add_frame_args(tree)
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--what", type=parse_what, default=WHAT, metavar="KINDS",
                   help="maps to write: a subset of sparse,pseudo,dense,dense_pp (default all four; sparse and "
                   "pseudo need no network)")
    p.add_argument("--weights", type=Path, default=None, metavar="FILE",
                   help="checkpoint (.pt) or exported model (.onnx) (default: the shipped completion_default.pt)")
    p.add_argument("--backend", choices=BACKENDS, default="torch", help="runtime of the network (default torch)")
    p.add_argument("--device", default="auto", help="auto (default), cpu, cuda or cuda:N")
    p.set_defaults(func=run)


ONE_FRAME_OPTIONS = ("image", "scan", "sparse", "calib", "intrinsics")


def run(args: argparse.Namespace) -> int:
    from pipeline.runs.complete_frames import complete_frame, complete_tree

    given = [f"--{o}" for o in ONE_FRAME_OPTIONS if getattr(args, o) is not None]
    if args.data is not None:
        if given:
            raise DataError(f"--data completes a tree; {', '.join(given)} are for one frame")
        splits = [s.strip() for s in args.split.split(",") if s.strip()] if args.split else None
        res = complete_tree(args.data, args.out, args.what, splits=splits, weights=args.weights,
                            backend=args.backend, device=args.device, workers=args.workers, shard=args.shard)
        done = sum(res.computed.values())
        state = "complete" if res.complete else f"shard {args.shard} done, other shards remain"
        dens = ", ".join(f"{k} {v:.1%}" for k, v in res.density.items() if v is not None)
        skipped = ""
        if res.skipped:
            shown = ", ".join(str(p) for p in res.skipped[:3])
            more = f" and {len(res.skipped) - 3} more" if len(res.skipped) > 3 else ""
            skipped = f" ({len(res.skipped)} more skipped, image or scan missing: {shown}{more})"
        print(f"{res.layout.replace('_', '-')} tree, {res.frames} frames{skipped}: {done} frame-stages computed, "
              f"the rest already done ({state}); density {dens}; maps in {res.out}")
        return 0
    if args.image is None:
        raise DataError("give --image (one frame, with --scan or --sparse) or --data (a KITTI tree)")
    K = parse_intrinsics(args.intrinsics) if args.intrinsics is not None else None
    res = complete_frame(args.image, args.out, args.what, scan=args.scan, sparse=args.sparse, calib=args.calib,
                         calib_format=args.calib_format, K=K, weights=args.weights, backend=args.backend,
                         device=args.device)
    wrote = ", ".join(f"{p.name} ({res.density[k]:.1%} of pixels)" for k, p in res.paths.items())
    print(f"wrote {wrote} to {args.out}")
    return 0
