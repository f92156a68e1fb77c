"""Class-balanced epochs: the class shares they give, by hand and by counting a drawn epoch."""

from __future__ import annotations

import numpy as np
import pytest

from detection.sampling import batches, class_shares, epoch_order, rank_slice

TYPES = np.array(["Car"] * 900 + ["Pedestrian"] * 81 + ["Cyclist"] * 19)


def test_shares_by_hand():
    assert class_shares(TYPES, 0.0) == pytest.approx({"Car": 0.9, "Pedestrian": 0.081, "Cyclist": 0.019})
    assert class_shares(TYPES, 1.0) == pytest.approx({c: 1 / 3 for c in ("Car", "Pedestrian", "Cyclist")})
    # power 0.5: shares proportional to sqrt(n): 30, 9, sqrt(19)
    r = np.sqrt(19.0)
    assert class_shares(TYPES, 0.5) == pytest.approx({"Car": 30 / (39 + r), "Pedestrian": 9 / (39 + r),
                                                      "Cyclist": r / (39 + r)})


@pytest.mark.parametrize("power", [0.5, 1.0])
def test_a_drawn_epoch_has_the_shares(power):
    want = class_shares(TYPES, power)
    counts = {c: 0 for c in want}
    for epoch in range(20):  # 20 epochs of 1,000 draws: the shares to within about 1 point
        order = epoch_order(TYPES, power, seed=3, epoch=epoch)
        assert order.size == TYPES.size and order.min() >= 0 and order.max() < TYPES.size
        for c, n in zip(*np.unique(TYPES[order], return_counts=True)):
            counts[str(c)] += int(n)
    got = {c: n / (20 * TYPES.size) for c, n in counts.items()}
    assert got == pytest.approx(want, abs=0.012)
    # the rare class is drawn far more often than its natural 1.9 % ...
    assert got["Cyclist"] > 0.09
    # ... and the draw is the same on every call (every rank computes the same order)
    assert np.array_equal(epoch_order(TYPES, power, 3, 5), epoch_order(TYPES, power, 3, 5))
    assert not np.array_equal(epoch_order(TYPES, power, 3, 5), epoch_order(TYPES, power, 3, 6))


def test_power_zero_is_a_permutation_and_ranks_split_it():
    order = epoch_order(TYPES, 0.0, seed=0, epoch=0)
    assert sorted(order.tolist()) == list(range(TYPES.size))
    parts = [rank_slice(order, r, 3) for r in range(3)]
    assert [p.size for p in parts] == [333] * 3  # the tail cut so that every rank gets as many
    assert len(set(np.concatenate(parts).tolist())) == 999
    assert [b.size for b in batches(np.arange(10), 4, drop_last=True)] == [4, 4]
    assert [b.size for b in batches(np.arange(10), 4, drop_last=False)] == [4, 4, 2]


def test_bad_arguments():
    with pytest.raises(ValueError, match="power"):
        epoch_order(TYPES, 1.5, 0, 0)
    with pytest.raises(ValueError, match="non-empty"):
        epoch_order(np.array([]), 0.5, 0, 0)
    with pytest.raises(ValueError, match="rank"):
        rank_slice(np.arange(4), 2, 2)
