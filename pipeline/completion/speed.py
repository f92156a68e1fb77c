"""How fast a DenseLiDAR completer runs on one frame: network only and end to end, per precision.

Two scopes, because the paper's "50 Hz" is the network alone while a user waits for the whole method:

- ``network``: the forward pass on inputs already on the device (padded to multiples of 16); no pseudo depth, no
  rectification, no transfers. For a completer without a torch module (another runtime) it is ``predict`` on
  prepared inputs (transfers included; ``what`` says so).
- ``end_to_end``: one call of the completer on the frame's RGB and sparse depth: IP-Basic pseudo depth and
  rectification (on the CPU), the transfers, the forward pass, the copy back and the post-processing (CPU).

Precisions: ``fp32`` and ``bf16`` (autocast); bf16 autocast runs on CUDA only in this project, so on the CPU the
bf16 figures are ``None`` with the reason. Every figure is timed with :func:`pipeline.timing.time_call` (warm-up,
median; CUDA synchronised before each clock read) and carries the device's name and torch's thread count.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from pipeline.timing import Timing, time_call

PRECISIONS = ("fp32", "bf16")
SCOPES = ("network", "end_to_end")
#: What runs on the CPU in an end-to-end call, whatever the network's device.
CPU_STAGES = ("pseudo_depth", "rectification", "post_processing")


@dataclass(frozen=True)
class SpeedFigure:
    """Frames per second of one scope at one precision, or why it was not measured (``timing`` None)."""

    scope: str
    precision: str
    includes_cpu_stages: bool
    what: str
    timing: Optional[Timing] = None
    reason: Optional[str] = None

    @property
    def name(self) -> str:
        return f"{self.scope}_{self.precision}"

    @property
    def fps(self) -> Optional[float]:
        return None if self.timing is None else self.timing.hz

    def to_json(self) -> dict[str, Any]:
        doc: dict[str, Any] = {"fps": self.fps, "scope": self.scope, "precision": self.precision,
                               "includes_cpu_stages": self.includes_cpu_stages,
                               "cpu_stages": list(CPU_STAGES) if self.includes_cpu_stages else [], "what": self.what}
        if self.timing is not None:
            doc.update({k: v for k, v in self.timing.to_json().items() if k != "hz"})
        else:
            doc["reason"] = self.reason
        return doc


def _is_torch_completer(comp) -> bool:
    import torch

    return isinstance(getattr(comp, "model", None), torch.nn.Module) and hasattr(comp, "use_autocast")


def completion_speed(comp, rgb: np.ndarray, sparse: np.ndarray, *, warmup: int = 3, runs: int = 10,
                     precisions=PRECISIONS, scopes=SCOPES) -> list[SpeedFigure]:
    """Time ``comp`` (a :class:`~pipeline.completion.infer.Completer`-like object) on one frame.

    ``rgb`` (H, W, 3) uint8 and ``sparse`` (H, W) [m]. Returns one :class:`SpeedFigure` per scope and precision
    (``scopes`` x ``precisions``); ``comp`` is left as it was (its autocast switch is restored).
    """
    import torch

    from pipeline.completion.dataset import prepare_inputs
    from pipeline.torchutil import autocast, eval_mode

    for p in precisions:
        if p not in PRECISIONS:
            raise ValueError(f"precision must be one of {PRECISIONS}, got {p!r}")
    device = torch.device(getattr(comp, "device", "cpu"))
    torch_backend = _is_torch_completer(comp)
    inputs = prepare_inputs(rgb, sparse, rectification=getattr(comp, "rectification", True),
                            rectify_threshold_m=getattr(comp, "rectify_threshold_m", 1.0))
    out: list[SpeedFigure] = []
    saved = getattr(comp, "use_autocast", None)
    try:
        for precision in precisions:
            bf16 = precision == "bf16"
            reason = None
            if bf16 and device.type != "cuda":
                reason = "bf16 autocast runs on CUDA only in this project; the CPU runs float32"
            elif bf16 and not torch_backend:
                reason = "this runtime has no bf16 autocast switch"
            if torch_backend:
                comp.use_autocast = bf16
            for scope in scopes:
                e2e = scope == "end_to_end"
                if e2e:
                    what = "completer call: pseudo depth + rectification (CPU), transfers, forward, post-processing"
                elif torch_backend:
                    what = "forward pass on device-resident inputs (no transfers, no CPU stages)"
                else:
                    what = "predict on prepared inputs (transfers included, no CPU stages)"
                if reason is not None:
                    out.append(SpeedFigure(scope, precision, e2e, what, reason=reason))
                    continue
                if e2e:
                    def fn(c=comp):
                        c(rgb, sparse)
                elif torch_backend:
                    args = [a.to(device) for a in comp.network_inputs(inputs)]

                    def fn(c=comp, a=args, b=bf16):
                        with eval_mode(c.model), autocast(device, b):
                            c.model(*a)
                else:
                    def fn(c=comp):
                        c.predict(inputs)
                # another runtime's kernels need not run on torch's stream: its CUDA events would not see them,
                # a device-wide synchronize does
                method = None if torch_backend or device.type != "cuda" else "sync+perf_counter"
                out.append(SpeedFigure(scope, precision, e2e, what,
                                       timing=time_call(fn, device, warmup, runs, method=method)))
    finally:
        if torch_backend:
            comp.use_autocast = saved
    return out


def speed_json(figures: list[SpeedFigure], frame: str, shape_hw) -> dict[str, Any]:
    """The ``speed`` block of a report: the frame timed and every figure by name (``network_fp32``, ...)."""
    return {"frame": frame, "frame_hw": [int(shape_hw[0]), int(shape_hw[1])],
            "figures": {f.name: f.to_json() for f in figures}}
