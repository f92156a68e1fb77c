"""Benchmarks behind ``make bench``.

Each module in this package defines ``measure() -> dict[str, float | None]``: named figures, ``None``
where a figure cannot be measured on this machine (a GPU figure without a GPU). ``run_benchmarks``
merges them into one flat JSON object (``results/bench.json``).
"""

from __future__ import annotations

import importlib
import json
import pkgutil
import platform
import sys
import time
from pathlib import Path
from typing import Iterable, Optional

from pipeline.fsutil import write_text_atomic


def bench_modules() -> list[str]:
    """Names of the benchmark modules in this package."""
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


def run_benchmarks(out: Path, only: Optional[Iterable[str]] = None) -> dict:
    """Run the benchmark modules (all, or those named in ``only``) and merge their figures into ``out``."""
    names = bench_modules() if not only else list(only)
    unknown = sorted(set(names) - set(bench_modules()))
    if unknown:
        from pipeline.errors import DataError

        raise DataError(f"unknown benchmark(s) {unknown}; known: {bench_modules()}")
    figures: dict = json.loads(out.read_text()) if out.is_file() else {}
    for name in names:
        t0 = time.perf_counter()
        print(f"[bench] {name} ...", file=sys.stderr, flush=True)
        module = importlib.import_module(f"{__name__}.{name}")
        figures.update(module.measure())
        print(f"[bench] {name} done in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
        figures["machine"] = f"{platform.machine()} {platform.processor() or ''} python {platform.python_version()}".strip()
        write_text_atomic(out, json.dumps(figures, indent=2, sort_keys=True) + "\n")
    return figures
