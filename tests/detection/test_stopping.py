"""The plateau rule on synthetic held-out loss curves with known stopping epochs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from detection.stopping import plateau_decision


def _first_stop(curve, **kw):
    """(epochs trained, decision) when the rule is applied after every epoch, as the trainer does."""
    for n in range(1, len(curve) + 1):
        d = plateau_decision(curve[:n], **kw)
        if d.stop:
            return n, d
    return len(curve), plateau_decision(curve, **kw)


def test_stops_patience_epochs_after_the_last_real_improvement():
    # decays to a floor at epoch 9 (loss 1.0), then flat with small noise (< 1 %): the last improvement by more
    # than 1 % is epoch 9, so with patience 3 training stops after epoch 12 (13 epochs) and keeps the lowest
    curve = [10.0 * 0.8 ** e for e in range(9)] + [1.0, 0.998, 1.004, 0.995, 1.002, 0.999, 0.997]
    assert curve[8] > 1.0 * 1.01  # epoch 8 is still above the floor by more than 1 %
    n, d = _first_stop(curve, patience=3, min_delta=0.01, max_epochs=40)
    assert n == 13 and d.stop and "has not improved" in d.reason
    assert d.best_epoch == 12  # 0.995: the lowest loss seen, though below the floor by less than 1 %


def test_a_falling_curve_runs_to_the_cap():
    curve = list(5.0 / (1 + np.arange(30)))  # keeps improving by more than 1 % every epoch
    n, d = _first_stop(curve, patience=3, min_delta=0.01, max_epochs=20)
    assert n == 20 and d.best_epoch == 19 and "cap" in d.reason


def test_patience_zero_trains_to_the_cap_and_min_epochs_is_respected():
    flat = [1.0] * 12
    assert _first_stop(flat, patience=0, min_delta=0.0, max_epochs=10)[0] == 10
    n, d = _first_stop(flat, patience=2, min_delta=0.0, max_epochs=10, min_epochs=6)
    assert n == 6 and d.best_epoch == 0


def test_non_finite_losses_never_improve():
    n, d = _first_stop([2.0, math.nan, math.inf, 2.5, 1.0], patience=3, min_delta=0.0, max_epochs=10)
    assert n == 4 and d.best_epoch == 0
    assert plateau_decision([], 2, 0.0, 5).best_epoch is None


def test_bad_rules_rejected():
    with pytest.raises(ValueError):
        plateau_decision([1.0], patience=-1, min_delta=0.0, max_epochs=5)
    with pytest.raises(ValueError):
        plateau_decision([1.0], patience=1, min_delta=1.0, max_epochs=5)


def test_smoothing_waits_out_a_lucky_epoch():
    # a noisy curve that keeps falling on average: one lucky epoch (2) that raw patience would stop on,
    # while its 3-epoch mean keeps improving until the floor
    curve = [10.0, 9.0, 5.0, 8.6, 8.2, 7.5, 7.2, 6.8, 6.5, 6.2, 6.0, 6.1, 6.05, 6.1, 6.0, 6.1]
    raw_n, raw = _first_stop(curve, patience=4, min_delta=0.01, max_epochs=40)
    assert raw_n == 7 and raw.best_epoch == 2  # stopped on the lucky epoch, keeping it
    n, d = _first_stop(curve, patience=4, min_delta=0.01, max_epochs=40, smooth=3)
    assert n > 10 and d.best_epoch >= 10 and "3-epoch mean" in d.reason


def test_smoothed_by_hand():
    from detection.stopping import smoothed

    assert smoothed([3.0, 1.0, 2.0, 6.0], 2) == [3.0, 2.0, 1.5, 4.0]
    assert math.isnan(smoothed([1.0, math.nan, 2.0], 2)[2])


def test_a_new_raw_minimum_is_no_plateau():
    # session 10's dense_pp seed 1 (held-out box error per epoch): its 3-epoch mean had not improved since epoch 7
    # when epoch 15 set the curve's lowest value; the rule that stopped there (16 epochs) now goes on
    curve = [0.805, 0.660, 0.609, 0.410, 0.336, 0.316, 0.372, 0.310, 0.393, 0.405, 0.411, 0.364, 0.438, 0.431,
             0.370, 0.287]
    rule = dict(patience=4, min_delta=0.01, max_epochs=30, min_epochs=16, smooth=3)
    assert not plateau_decision(curve, **rule).stop
    assert plateau_decision(curve[:-1] + [0.308], **rule).stop  # 0.308 > 0.310 * 0.99: not a new low by 1 %
    # four more epochs above that low and the plateau holds again (best: the lowest 3-epoch mean)
    d = plateau_decision(curve + [0.40, 0.41, 0.42, 0.43], **rule)
    assert d.stop and d.best_epoch == 7
    # without smoothing the raw curve is the measure: nothing changes there
    assert _first_stop(curve, patience=4, min_delta=0.01, max_epochs=30, min_epochs=1)[0] == 12
