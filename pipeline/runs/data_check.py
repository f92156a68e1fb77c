"""``pipeline data check PATH``: which KITTI or NYUv2 layout PATH holds, and what in it is missing or malformed."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(groups) -> None:
    p = groups["data"].add_parser(
        "check", help="recognise a KITTI or NYUv2 layout and check every file it lists (cheaply)",
        description="Recognise which KITTI layout PATH holds (object, depth completion, odometry, or a root "
        "with several) and open every file it lists cheaply: scan sizes, PNG headers and bit depth, calib "
        "keys, label columns, pose and time rows. NYUv2 (nyu_depth_v2_labeled.mat, or Ma's nyudepthv2/ "
        "with train/ and val/ .h5 files): frames per split and each file's dataset shapes and dtypes. "
        "Prints one line per problem; exit code 2 if any.")
    p.add_argument("path", type=Path, help="a KITTI tree, a NYUv2 labelled .mat or Ma's nyudepthv2/ folder")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.kitti.check import check_tree
    from pipeline.nyu.check import check_nyu, is_nyu_layout

    reports = check_nyu(args.path) if is_nyu_layout(args.path) else check_tree(args.path)
    for rep in reports:
        print("\n".join(rep.lines()))
    return 0 if all(r.ok for r in reports) else 2
