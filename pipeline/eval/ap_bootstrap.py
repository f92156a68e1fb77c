"""Paired bootstrap of KITTI AP R40 differences between two detectors over the same validation frames.

The quantity is, per class and difficulty (easy, moderate, hard),
``delta = mean over A's training seeds of AP_A - mean over B's training seeds of AP_B`` [AP percentage points],
with AP R40 of one metric (:class:`~pipeline.eval.detection.FrameAPStatistics`). The point estimate uses every
frame once and every seed once.

What is resampled, in each of ``n_resamples`` draws:

- the frames: ``n_frames`` frames with replacement, one draw shared by A and B (paired: both detectors are
  scored on the same multiset of frames; AP is recomputed on that multiset exactly as the devkit would on the
  duplicated frame list, thresholds included);
- with ``resample_seeds``, the training seeds: each side draws as many seeds as it has, with replacement,
  independently of the other side, so the interval carries the training noise as well as the frame noise.

The interval is the percentile interval of the resampled deltas (2.5 % and 97.5 % for ``level=0.95``).
Pure numpy, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence, Union

import numpy as np

from pipeline.eval.detection import DIFFICULTIES, FrameAPStatistics

Verdict = str
"""``"holds"``, ``"refuted"`` or ``"inconclusive"``."""


@dataclass(frozen=True, eq=False)
class BootstrapDelta:
    """AP R40 difference A - B of one class with its bootstrap interval.

    Attributes:
        delta: (3,) point estimate [AP points] for easy, moderate, hard.
        ci: (3, 2) percentile interval (low, high) [AP points] per difficulty.
        level: coverage of the interval (0.95: 2.5 % to 97.5 %).
        n_resamples: number of bootstrap resamples.
    """

    delta: np.ndarray
    ci: np.ndarray
    level: float
    n_resamples: int

    def to_json(self) -> dict:
        """``{"delta": [3 floats], "ci95": [[lo, hi] x 3]}`` (the key names the level in percent)."""
        return {"delta": [float(x) for x in self.delta],
                f"ci{self.level * 100:g}": [[float(lo), float(hi)] for lo, hi in self.ci]}


def _check_same_frames(stats: Sequence[FrameAPStatistics]) -> None:
    ref = stats[0]
    for i, s in enumerate(stats[1:], 1):
        for name in ("n_frames", "classes", "metric", "loose"):
            if getattr(s, name) != getattr(ref, name):
                raise ValueError(f"statistics {i} has {name} {getattr(s, name)!r}, statistics 0 has "
                                 f"{getattr(ref, name)!r}: all must be on the same frames and metric")
        if not np.array_equal(s.frame_num_gt, ref.frame_num_gt):
            raise ValueError(f"statistics {i} has other per-frame ground-truth counts than statistics 0: "
                             "all must be on the same frames")


def _row_counts(draws: np.ndarray, n: int) -> np.ndarray:
    """(R, k) draws of indices in [0, n) -> (R, n) how often each index was drawn in each row."""
    rows = np.arange(draws.shape[0])[:, None]
    return np.bincount((rows * n + draws).ravel(), minlength=draws.shape[0] * n).reshape(-1, n)


def _seed_mean_ap(stats: Sequence[FrameAPStatistics], frame_counts: np.ndarray,
                  seed_counts: np.ndarray) -> np.ndarray:
    """Mean AP R40 [%] over drawn seeds: (R, n_frames) frame counts and (R, S) seed counts -> (R, C, 3)."""
    aps = np.stack([s.ap_many(frame_counts) for s in stats])  # (S, R, C, 3)
    return np.einsum("rs,srcd->rcd", seed_counts.astype(np.float64), aps) / len(stats)


def paired_bootstrap(stats_a: Sequence[FrameAPStatistics], stats_b: Sequence[FrameAPStatistics],
                     n_resamples: int = 1000, seed: int = 0, resample_seeds: bool = True,
                     level: float = 0.95) -> dict[str, BootstrapDelta]:
    """Paired bootstrap of the AP R40 difference A - B per class and difficulty.

    Args:
        stats_a: one :class:`FrameAPStatistics` per training seed of detector A.
        stats_b: one per training seed of detector B (the reference); all on the same frames, classes and
            metric as ``stats_a`` (the seed counts may differ).
        n_resamples: number of bootstrap resamples (>= 1).
        seed: seed of the resampling generator.
        resample_seeds: also draw each side's seeds with replacement in every resample.
        level: coverage of the percentile interval, in (0, 1).

    Returns:
        class -> :class:`BootstrapDelta` [AP points].
    """
    stats_a, stats_b = tuple(stats_a), tuple(stats_b)
    if not stats_a or not stats_b:
        raise ValueError(f"need statistics for at least one seed per side, got {len(stats_a)} and {len(stats_b)}")
    _check_same_frames(stats_a + stats_b)
    if n_resamples < 1:
        raise ValueError(f"n_resamples must be >= 1, got {n_resamples}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    n_frames = stats_a[0].n_frames
    if n_frames == 0:
        raise ValueError("no frames to resample")

    once = np.ones((1, n_frames), np.int64)
    point = (_seed_mean_ap(stats_a, once, np.ones((1, len(stats_a)), np.int64))
             - _seed_mean_ap(stats_b, once, np.ones((1, len(stats_b)), np.int64)))[0]

    rng = np.random.default_rng(seed)
    frames = _row_counts(rng.integers(0, n_frames, size=(n_resamples, n_frames)), n_frames)
    seeds = []
    for stats in (stats_a, stats_b):
        n_s = len(stats)
        seeds.append(_row_counts(rng.integers(0, n_s, size=(n_resamples, n_s)), n_s) if resample_seeds
                     else np.ones((n_resamples, n_s), np.int64))
    deltas = _seed_mean_ap(stats_a, frames, seeds[0]) - _seed_mean_ap(stats_b, frames, seeds[1])
    ci = np.quantile(deltas, [(1.0 - level) / 2.0, (1.0 + level) / 2.0], axis=0)  # (2, C, 3)
    return {c: BootstrapDelta(point[ci_].copy(), ci[:, ci_].T.copy(), float(level), int(n_resamples))
            for ci_, c in enumerate(stats_a[0].classes)}


def _interval(b: BootstrapDelta, difficulty: Union[int, str]) -> tuple[float, float]:
    if isinstance(difficulty, str):
        if difficulty not in DIFFICULTIES:
            raise ValueError(f"unknown difficulty {difficulty!r}; known: {', '.join(DIFFICULTIES)}")
        difficulty = DIFFICULTIES.index(difficulty)
    if not 0 <= difficulty < len(DIFFICULTIES):
        raise ValueError(f"difficulty index must be 0..{len(DIFFICULTIES) - 1}, got {difficulty}")
    lo, hi = b.ci[difficulty]
    return float(lo), float(hi)


def verdict_greater(b: BootstrapDelta, difficulty_index: Union[int, str], margin: float = 0.0) -> Verdict:
    """Is delta > ``margin`` [AP points]? "holds" if the interval lies above it, "refuted" if below it,
    otherwise "inconclusive" (difficulty as index 0..2 or name)."""
    lo, hi = _interval(b, difficulty_index)
    if lo > margin:
        return "holds"
    if hi < margin:
        return "refuted"
    return "inconclusive"


def verdict_within(b: BootstrapDelta, difficulty_index: Union[int, str], tolerance: float) -> Verdict:
    """Is |delta| <= ``tolerance`` [AP points]? "holds" if the interval lies within [-tol, tol], "refuted" if
    it lies entirely outside it, otherwise "inconclusive" (difficulty as index 0..2 or name)."""
    if tolerance < 0:
        raise ValueError(f"tolerance must be >= 0, got {tolerance}")
    lo, hi = _interval(b, difficulty_index)
    if -tolerance <= lo and hi <= tolerance:
        return "holds"
    if lo > tolerance or hi < -tolerance:
        return "refuted"
    return "inconclusive"
