"""Class-balanced sampling of training frustums.

An epoch draws as many samples as the set holds. With ``power`` p, a frustum of a class with n_c frustums is
drawn with probability proportional to n_c^-p, so class c gets the share n_c^(1-p) / sum_k n_k^(1-p):
p = 0 keeps the natural shares (then the epoch is a plain permutation, every frustum once), p = 1 gives every
class the same share, p = 0.5 shares proportional to sqrt(n_c). For p > 0 the draw is with replacement.
The order depends only on (seed, epoch), so every rank of a distributed run computes the same one and takes
its own slice (:func:`rank_slice`).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np


def class_shares(types: Sequence[str], power: float) -> dict[str, float]:
    """Expected share of each class in an epoch drawn with ``power`` (see the module docstring)."""
    if not (np.isfinite(power) and 0 <= power <= 1):
        raise ValueError(f"power must be in [0, 1], got {power}")
    names, counts = np.unique(np.asarray(types), return_counts=True)
    w = counts.astype(np.float64) ** (1.0 - power)
    return {str(n): float(v) for n, v in zip(names, w / w.sum())}


def epoch_order(types: Sequence[str], power: float, seed: int, epoch: int) -> np.ndarray:
    """(F,) int64 sample indices of one epoch: a permutation for ``power`` 0, else a class-balanced draw."""
    types = np.asarray(types)
    if types.ndim != 1 or types.size == 0:
        raise ValueError(f"types must be a non-empty 1-D array, got shape {types.shape}")
    class_shares(types, power)  # validates power
    rng = np.random.default_rng([int(seed), int(epoch), 7919])
    if power == 0:
        return rng.permutation(types.size).astype(np.int64)
    _, inverse, counts = np.unique(types, return_inverse=True, return_counts=True)
    p = counts[inverse].astype(np.float64) ** -power
    return rng.choice(types.size, size=types.size, replace=True, p=p / p.sum()).astype(np.int64)


def rank_slice(order: np.ndarray, rank: int, world_size: int) -> np.ndarray:
    """Rank ``rank``'s samples of an epoch order: every ``world_size``-th, the tail cut so that all ranks get
    the same count (as DistributedSampler with drop_last)."""
    if not 0 <= rank < world_size:
        raise ValueError(f"rank {rank} outside a world of {world_size}")
    per = order.size // world_size
    return order[rank::world_size][:per]


def batches(indices: np.ndarray, batch_size: int, drop_last: bool) -> list[np.ndarray]:
    """Consecutive batches of ``indices``; the last partial one dropped when ``drop_last``."""
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    n = indices.size - (indices.size % batch_size if drop_last else 0)
    return [indices[i : i + batch_size] for i in range(0, n, batch_size)]
