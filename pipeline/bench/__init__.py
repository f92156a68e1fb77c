"""Benchmarks behind ``make bench``.

Each module in this package defines ``measure() -> dict[str, float | None | Measured]``: named figures, ``None``
where a figure cannot be measured on this machine (a GPU figure without a GPU). ``run_benchmarks`` writes
them, fresh, into one JSON object (``results/bench.json``): figure name -> ``{"value", "device", "machine"}``,
where ``machine`` holds hostname-independent facts (platform, CPU model and cores, torch version, CUDA
device) and ``device`` is the CPU model, or the CUDA device name for a GPU figure (a figure with ``gpu`` among
the words of its name; ``None`` on a machine without CUDA). Nothing of an older file is kept: a figure in
the file was measured by the run that wrote it. Each finished run also appends one line
``{"utc": ..., "figures": <that object>}`` to the history beside it (``results/bench_history.jsonl``).

A module may return a :class:`Measured` instead of a bare number: the value and ``details``, how it was measured
(for a timed figure the :class:`pipeline.timing.Timing` fields: method, whether the device was synchronised before
each clock read, warm-up and runs, device name, torch threads; plus its precision and whether the CPU stages are
included), or, for a ``None`` value, the ``reason`` it is missing. They are written as the record's ``details``.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
import os
import pkgutil
import platform
import sys
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional, Union

from pipeline.fsutil import write_text_atomic
from pipeline.timing import cpu_name


@dataclass(frozen=True)
class Machine:
    """Hostname-independent facts of the machine a figure was measured on."""

    platform: str
    """``platform.platform()``, e.g. ``Linux-6.8.0-51-generic-x86_64-with-glibc2.39``."""
    python: str
    cpu_model: str
    """``model name`` of ``/proc/cpuinfo`` (else ``platform.processor()`` or the architecture)."""
    cpu_cores: int
    """Logical CPUs of the machine (``os.cpu_count()``)."""
    cpus_usable: int
    """Logical CPUs this process may run on (its affinity mask)."""
    torch: str
    """``torch.__version__``."""
    cuda_device: Optional[str]
    """``torch.cuda.get_device_name()`` of the current device; None without CUDA."""


@dataclass(frozen=True)
class Measured:
    """A figure with how it was measured (``details``: JSON values), or why it could not be (``reason``)."""

    value: Optional[float]
    details: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    @classmethod
    def missing(cls, reason: str, **details: Any) -> "Measured":
        """A figure this machine cannot measure (e.g. a GPU figure without CUDA), with the reason."""
        return cls(None, {"reason": reason, **details})


FigureValue = Union[float, int, None, Measured]


@dataclass(frozen=True)
class FigureRecord:
    """One figure as written: its value, the device it ran on and the machine (and how it was measured)."""

    value: Optional[float]
    device: Optional[str]
    """The CPU model, or the CUDA device name for a GPU figure; None for a GPU figure without CUDA."""
    machine: Machine
    details: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    """How the figure was measured (:class:`Measured`); left out of the JSON when empty."""

    def to_json(self) -> dict:
        doc = {"value": self.value, "device": self.device, "machine": dataclasses.asdict(self.machine)}
        if self.details:
            doc["details"] = json.loads(json.dumps(dict(self.details), allow_nan=False))
        return doc


def this_machine() -> Machine:
    """The facts of the machine this process runs on (imports torch)."""
    import torch

    cuda = torch.cuda.get_device_name(torch.cuda.current_device()) if torch.cuda.is_available() else None
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return Machine(platform=platform.platform(), python=platform.python_version(),
                   cpu_model=cpu_name(), cpu_cores=os.cpu_count() or 1,
                   cpus_usable=usable, torch=torch.__version__, cuda_device=cuda)


def is_gpu_figure(name: str) -> bool:
    """Whether figure ``name`` is measured on the GPU: ``gpu`` is one of its ``_``-separated words."""
    return "gpu" in name.split("_")


def figure_records(values: Mapping[str, FigureValue], machine: Machine) -> dict[str, FigureRecord]:
    """Each figure with the device it ran on and ``machine``; raises ValueError for a non-finite or non-number value."""
    out = {}
    for name, value in values.items():
        details: Mapping[str, Any] = {}
        if isinstance(value, Measured):
            value, details = value.value, value.details
        if value is not None:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"figure {name!r}: expected a number or None, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"figure {name!r}: not finite ({value})")
        device = machine.cuda_device if is_gpu_figure(name) else machine.cpu_model
        out[name] = FigureRecord(None if value is None else float(value), device, machine, dict(details))
    return out


def history_path(out: Path) -> Path:
    """The history file beside ``out``: ``results/bench.json`` -> ``results/bench_history.jsonl``."""
    out = Path(out)
    return out.with_name(f"{out.stem}_history.jsonl")


def _document(records: Mapping[str, FigureRecord]) -> dict:
    return {name: records[name].to_json() for name in sorted(records)}


def write_figures(out: Path, records: Mapping[str, FigureRecord]) -> Path:
    """Write ``records`` as ``out`` (atomically), replacing whatever was there."""
    return write_text_atomic(out, json.dumps(_document(records), indent=2, allow_nan=False) + "\n")


def write_bench(out: Path, values: Mapping[str, FigureValue], machine: Machine,
                utc: Optional[datetime] = None) -> dict[str, FigureRecord]:
    """Write one finished run: ``out`` afresh, and one line appended to :func:`history_path` ``(out)``.

    ``utc`` (default now) is the time of the history line.
    """
    records = figure_records(values, machine)
    write_figures(out, records)
    stamp = (utc or datetime.now(timezone.utc)).astimezone(timezone.utc).isoformat(timespec="seconds")
    line = json.dumps({"utc": stamp, "figures": _document(records)}, sort_keys=True, allow_nan=False)
    with open(history_path(out), "a", encoding="utf-8") as f:
        f.write(line + "\n")
    return records


def bench_modules() -> list[str]:
    """Names of the benchmark modules in this package."""
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


def run_benchmarks(out: Path, only: Optional[Iterable[str]] = None,
                   machine: Optional[Machine] = None) -> dict[str, FigureRecord]:
    """Run the benchmark modules (all, or those named in ``only``) and write their figures to ``out``.

    ``out`` is rewritten after each module with this run's figures so far (never an older run's), and the
    finished run is appended to the history (:func:`write_bench`). ``machine`` defaults to :func:`this_machine`.
    """
    names = bench_modules() if not only else list(only)
    unknown = sorted(set(names) - set(bench_modules()))
    if unknown:
        from pipeline.errors import DataError

        raise DataError(f"unknown benchmark(s) {unknown}; known: {bench_modules()}")
    machine = machine or this_machine()
    values: dict[str, FigureValue] = {}
    for name in names:
        t0 = time.perf_counter()
        print(f"[bench] {name} ...", file=sys.stderr, flush=True)
        module = importlib.import_module(f"{__name__}.{name}")
        values.update(module.measure())
        print(f"[bench] {name} done in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
        write_figures(out, figure_records(values, machine))
    return write_bench(out, values, machine)
