"""``pipeline compare runs``: put the numbers of finished runs (their ``summary.json``) side by side."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from pipeline.errors import DataError
from pipeline.report import markdown_table


def register(groups) -> None:
    p = groups["compare"].add_parser(
        "runs", help="compare summary.json files of finished runs",
        description="Print a Markdown table with one row per numeric value and one column per run.")
    p.add_argument("runs", nargs="+", type=Path, help="summary.json files or run folders holding one")
    p.add_argument("--only", default=None, help="keep rows whose key contains this text")
    p.set_defaults(func=run)


def flatten(obj, prefix: str = "") -> dict[str, float]:
    """Numeric leaves of a nested JSON object, keyed by dotted path (list items by index)."""
    out: dict[str, float] = {}
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else ()
    for k, v in items:
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, bool):
            continue
        if isinstance(v, (int, float)):
            out[key] = float(v)
        elif isinstance(v, (dict, list)):
            out.update(flatten(v, key))
    return out


def load_summary(path: Path) -> dict:
    p = path / "summary.json" if path.is_dir() else path
    if not p.is_file():
        raise DataError("no summary.json here", p)
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise DataError(f"not valid JSON ({e.msg})", p) from None


def comparison_table(summaries: list[tuple[str, dict]], only: str | None = None) -> str:
    """Markdown table: rows are dotted keys present in any run, columns the runs."""
    flat = [(name, flatten(s)) for name, s in summaries]
    keys = sorted({k for _, f in flat for k in f if only is None or only in k})
    rows = [[k, *(f"{f[k]:.4g}" if k in f else "-" for _, f in flat)] for k in keys]
    return markdown_table(["value", *(n for n, _ in flat)], rows)


def run(args: argparse.Namespace) -> int:
    summaries = [(str(p), load_summary(p)) for p in args.runs]
    print(comparison_table(summaries, args.only))
    return 0
