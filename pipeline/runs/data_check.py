"""``pipeline data check PATH``: which KITTI layout a folder holds, and what in it is missing or malformed."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(groups) -> None:
    p = groups["data"].add_parser(
        "check", help="recognise a KITTI layout and check every file it lists (cheaply)",
        description="Recognise which KITTI layout PATH holds (object, depth completion, odometry, or a root "
        "with several) and open every file it lists cheaply: scan sizes, PNG headers and bit depth, calib "
        "keys, label columns, pose and time rows. Prints one line per problem; exit code 2 if any.")
    p.add_argument("path", type=Path, help="a KITTI tree")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.kitti.check import check_tree

    reports = check_tree(args.path)
    for rep in reports:
        print("\n".join(rep.lines()))
    return 0 if all(r.ok for r in reports) else 2
