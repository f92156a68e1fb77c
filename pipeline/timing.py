"""One honest way to time a call on the CPU or a CUDA device (every speed figure of the project goes through it).

CUDA kernels run asynchronously: a host clock read while kernels are still queued measures how fast they were
*launched*, not how fast they ran. So on a CUDA device every clock read here is preceded by a synchronisation:

- ``cuda_events`` (default on CUDA): a pair of ``torch.cuda.Event(enable_timing=True)`` around the call; the end
  event is synchronised before ``elapsed_time`` is read. Events time the stream from the start event to the end
  of the call's last kernel, host work inside the call included (the stream idles while the host works).
- ``sync+perf_counter``: ``torch.cuda.synchronize(device)`` before each ``time.perf_counter()`` read (before the
  start read as well, so work queued by an earlier call never lands in this one).
- ``perf_counter``: the plain host clock, for the CPU (no device work can be pending).

Every timing runs ``warmup`` untimed calls first (cuDNN / oneDNN algorithm selection, allocator growth, lazy
initialisation) and reports the median of ``runs`` timed calls, with the device's name and, on the CPU, the
number of intra-op threads torch used (``torch.get_num_threads()``): a CPU figure without its thread count is
not comparable to anything.
"""

from __future__ import annotations

import platform
import statistics
from dataclasses import asdict, dataclass
from pathlib import Path
from time import perf_counter
from typing import Any, Callable, Optional

METHODS = ("cuda_events", "sync+perf_counter", "perf_counter")


@dataclass(frozen=True)
class Timing:
    """Seconds per call of one timed function, and how they were measured."""

    median_s: float
    min_s: float
    mean_s: float
    runs: int
    warmup: int
    device: str
    """``cpu`` or ``cuda:N``."""
    device_name: str
    """The CUDA device's name (``torch.cuda.get_device_name``) or the CPU model."""
    synchronized: bool
    """Whether every clock read was preceded by a device synchronisation (always True on CUDA)."""
    method: str
    """One of :data:`METHODS`."""
    threads: int
    """``torch.get_num_threads()`` while timing (intra-op threads of CPU work, on either device)."""

    @property
    def hz(self) -> float:
        """Calls per second at the median time."""
        return 1.0 / self.median_s

    def to_json(self) -> dict[str, Any]:
        return {**asdict(self), "hz": self.hz}


def cpu_model(cpuinfo: str) -> Optional[str]:
    """The first ``model name`` (x86) or ``Model`` / ``Hardware`` (Arm) value of ``/proc/cpuinfo`` text."""
    found: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        key, sep, value = line.partition(":")
        key, value = key.strip().lower(), value.strip()
        if sep and value and key in ("model name", "model", "hardware") and key not in found:
            found[key] = value
    return next((found[k] for k in ("model name", "model", "hardware") if k in found), None)


def cpu_name() -> str:
    """This machine's CPU model (:func:`cpu_model` of ``/proc/cpuinfo``; else ``platform.processor()`` or the
    architecture)."""
    try:
        model = cpu_model(Path("/proc/cpuinfo").read_text())
    except OSError:
        model = None
    return model or platform.processor() or platform.machine()


def device_name(device) -> str:
    """``torch.cuda.get_device_name`` of a CUDA device, else the CPU model."""
    import torch

    device = torch.device(device)
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    return cpu_name()


def synchronize(device) -> None:
    """Wait for every kernel queued on a CUDA ``device``; nothing on the CPU."""
    import torch

    device = torch.device(device)
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def synced_clock(device) -> float:
    """``time.perf_counter()`` read after :func:`synchronize` (``device``): a clock read that counts queued work."""
    synchronize(device)
    return perf_counter()


def time_call(fn: Callable[[], object], device="cpu", warmup: int = 3, runs: int = 10,
              method: Optional[str] = None) -> Timing:
    """Time ``fn()`` on ``device``: ``warmup`` untimed calls, then the median of ``runs`` timed calls.

    ``method`` (see the module docstring) defaults to ``cuda_events`` on CUDA and ``perf_counter`` on the CPU;
    ``cuda_events`` is refused for a CPU device. Raises ValueError for ``runs < 1``, ``warmup < 0`` or an unknown
    method.
    """
    import torch

    device = torch.device(device)
    on_cuda = device.type == "cuda"
    method = method or ("cuda_events" if on_cuda else "perf_counter")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if method == "cuda_events" and not on_cuda:
        raise ValueError("cuda_events times a CUDA device; use perf_counter on the CPU")
    if method == "perf_counter" and on_cuda:
        raise ValueError("a plain perf_counter read on CUDA would time kernel launches: use cuda_events or "
                         "sync+perf_counter")
    if runs < 1 or warmup < 0:
        raise ValueError(f"need runs >= 1 and warmup >= 0, got runs={runs}, warmup={warmup}")
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(runs):
        if method == "cuda_events":
            start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
            synchronize(device)  # nothing of an earlier call may run inside this one's events
            start.record()
            fn()
            end.record()
            end.synchronize()
            times.append(start.elapsed_time(end) / 1e3)  # ms -> s
        else:
            t0 = synced_clock(device) if on_cuda else perf_counter()
            fn()
            t1 = synced_clock(device) if on_cuda else perf_counter()
            times.append(t1 - t0)
    return Timing(median_s=statistics.median(times), min_s=min(times), mean_s=statistics.fmean(times), runs=runs,
                  warmup=warmup, device=str(device), device_name=device_name(device), synchronized=on_cuda,
                  method=method, threads=torch.get_num_threads())
