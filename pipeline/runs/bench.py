"""``pipeline bench run``: measure the speed figures into ``results/bench.json``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(groups) -> None:
    p = groups["bench"].add_parser("run", help="run benchmarks and merge their figures into a JSON file")
    p.add_argument("--out", type=Path, default=Path("results/bench.json"), help="JSON file (default: %(default)s)")
    p.add_argument("--only", nargs="*", default=None, help="benchmark modules to run (default: all)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.bench import run_benchmarks

    figures = run_benchmarks(args.out, args.only)
    print(json.dumps(figures, indent=2, sort_keys=True))
    return 0
