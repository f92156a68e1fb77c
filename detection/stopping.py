"""The stopping rule of detector training: stop on a plateau of the held-out loss, with a cap.

The held-out loss of every epoch is measured on frustums of train-split frames kept out of training (never
on val). Epoch e *improves* when its loss is below ``(1 - min_delta)`` times the loss of the last improving epoch
(the first finite loss improves). Training stops after ``patience`` epochs in a row without an improvement, or
at the cap (the configured number of epochs), and the weights of the best epoch (lowest held-out loss) are kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence


@dataclass(frozen=True)
class StopDecision:
    """Whether to stop after the epochs seen, the best epoch so far (0-based; None before any) and why."""

    stop: bool
    best_epoch: Optional[int]
    reason: str


def plateau_decision(losses: Sequence[float], patience: int, min_delta: float, max_epochs: int,
                     min_epochs: int = 1) -> StopDecision:
    """Apply the rule (module docstring) to the held-out losses of epochs 0 .. len(losses) - 1.

    ``patience`` 0 disables the plateau test (train to the cap). Non-finite losses never improve.
    Never stops before ``min_epochs`` epochs.
    """
    if patience < 0 or max_epochs < 1 or min_epochs < 1 or not (0 <= min_delta < 1):
        raise ValueError(f"bad stopping rule: patience {patience}, min_delta {min_delta}, "
                         f"max_epochs {max_epochs}, min_epochs {min_epochs}")
    ref, best, best_epoch, since = None, math.inf, None, 0
    for e, loss in enumerate(losses):
        loss = float(loss)
        if math.isfinite(loss) and loss < best:
            best, best_epoch = loss, e
        if math.isfinite(loss) and (ref is None or loss < ref * (1.0 - min_delta)):
            ref, since = loss, 0
        else:
            since += 1
    n = len(losses)
    if n >= max_epochs:
        return StopDecision(True, best_epoch, f"reached the cap of {max_epochs} epochs")
    if patience and n >= min_epochs and since >= patience:
        return StopDecision(True, best_epoch, f"no improvement of the held-out loss by {min_delta:.1%} for "
                                              f"{patience} epochs (best: epoch {best_epoch})")
    return StopDecision(False, best_epoch, "")
