"""The stopping rule of detector training: stop on a plateau of a held-out measure, with a cap.

The measure (lower is better: the held-out box error or loss, :data:`detection.train.STOP_MEASURES`) of every
epoch is taken on frustums of train-split frames kept out of training (never on val). The rule reads the curve smoothed by a trailing mean over ``smooth`` epochs (1: the raw curve; the
held-out loss of a few hundred frustums moves by 10-20 % from epoch to epoch at a high learning rate). Epoch e
*improves* when its smoothed loss is below ``(1 - min_delta)`` times that of the last improving epoch (the first
finite value improves), and also, when smoothing, when its raw loss is below ``(1 - min_delta)`` times the lowest
raw loss before it: an epoch that sets a new held-out minimum is no plateau, whatever the mean of the epochs before
it says (of the nine detectors of session 10, one, dense_pp seed 1, stopped on such an epoch: box error 0.287, its
lowest, after 0.438 / 0.431 / 0.370; the other eight curves stop where they did). Training stops after ``patience`` epochs in a row without an improvement, or at the cap
(the configured number of epochs), and the weights of the best epoch (lowest smoothed held-out loss) are kept.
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


def smoothed(losses: Sequence[float], window: int) -> list[float]:
    """Trailing mean of each epoch's loss over the last ``window`` epochs (fewer at the start); NaN when any of
    them is not finite."""
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    out = []
    for e in range(len(losses)):
        w = [float(v) for v in losses[max(0, e - window + 1) : e + 1]]
        out.append(sum(w) / len(w) if all(math.isfinite(v) for v in w) else math.nan)
    return out


def plateau_decision(losses: Sequence[float], patience: int, min_delta: float, max_epochs: int,
                     min_epochs: int = 1, smooth: int = 1) -> StopDecision:
    """Apply the rule (module docstring) to the held-out losses of epochs 0 .. len(losses) - 1.

    ``patience`` 0 disables the plateau test (train to the cap). Non-finite losses never improve.
    Never stops before ``min_epochs`` epochs.
    """
    if patience < 0 or max_epochs < 1 or min_epochs < 1 or smooth < 1 or not (0 <= min_delta < 1):
        raise ValueError(f"bad stopping rule: patience {patience}, min_delta {min_delta}, "
                         f"max_epochs {max_epochs}, min_epochs {min_epochs}, smooth {smooth}")
    ref, best, best_epoch, since, raw_best = None, math.inf, None, 0, math.inf
    for e, (loss, raw) in enumerate(zip(smoothed(losses, smooth), losses)):
        raw = float(raw)
        if math.isfinite(loss) and loss < best:
            best, best_epoch = loss, e
        new_raw_low = smooth > 1 and math.isfinite(raw) and raw < raw_best * (1.0 - min_delta)
        if math.isfinite(raw):
            raw_best = min(raw_best, raw)
        if math.isfinite(loss) and (ref is None or loss < ref * (1.0 - min_delta)):
            ref, since = loss, 0
        elif new_raw_low:
            since = 0
        else:
            since += 1
    n = len(losses)
    if n >= max_epochs:
        return StopDecision(True, best_epoch, f"reached the cap of {max_epochs} epochs")
    if patience and n >= min_epochs and since >= patience:
        how = f"its {smooth}-epoch mean" if smooth > 1 else "it"
        return StopDecision(True, best_epoch, f"the held-out measure ({how}) has not improved by {min_delta:.1%} "
                                              f"for {patience} epochs (best: epoch {best_epoch})")
    return StopDecision(False, best_epoch, "")
