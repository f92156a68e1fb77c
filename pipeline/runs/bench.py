"""``pipeline bench run``: measure the speed figures into ``results/bench.json`` (and its history)."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path


def register(groups) -> None:
    p = groups["bench"].add_parser(
        "run", help="run benchmarks; write their figures (fresh, with the machine) to a JSON file",
        description="Run the benchmarks and write their figures to --out, replacing it (each figure with the "
        "machine and device it was measured on); the run is also appended as one line to <out stem>_history.jsonl "
        "beside it.")
    p.add_argument("--out", type=Path, default=Path("results/bench.json"), help="JSON file (default: %(default)s)")
    p.add_argument("--only", nargs="*", default=None, help="benchmark modules to run (default: all)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.bench import history_path, run_benchmarks, this_machine

    machine = this_machine()
    records = run_benchmarks(args.out, args.only, machine=machine)
    summary = {"machine": dataclasses.asdict(machine),
               "figures": {name: {"value": r.value, "device": r.device, **({"details": dict(r.details)} if r.details
                                                                           else {})}
                           for name, r in sorted(records.items())},
               "written": [str(args.out), str(history_path(args.out))]}
    print(json.dumps(summary, indent=2))
    return 0
