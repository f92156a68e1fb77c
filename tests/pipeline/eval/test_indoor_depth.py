"""Indoor depth metrics (RMSE, REL, delta1) on hand-made maps."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from pipeline.errors import DataError
from pipeline.eval.indoor_depth import indoor_depth_metrics

GT = np.array([[1.0, 2.0, 12.0], [4.0, 0.0, 8.0]])
PRED = np.array([[1.5, 2.0, 1.0], [3.0, 7.0, 8.0]])


def test_hand_made_case():
    m = indoor_depth_metrics(PRED, GT)
    # scored: gt 1, 2, 4, 8 (12 m is beyond 10 m, 0 is no value); errors 0.5, 0, -1, 0
    assert m["pixels"] == 4
    assert m["rmse_m"] == pytest.approx(np.sqrt((0.25 + 1.0) / 4))
    assert m["rel"] == pytest.approx((0.5 / 1 + 1.0 / 4) / 4)
    assert m["delta1"] == pytest.approx(2 / 4)  # ratios 1.5, 1, 4/3, 1


def test_max_depth_includes_the_far_pixel():
    m = indoor_depth_metrics(PRED, GT, max_depth_m=20.0)
    assert m["pixels"] == 5
    assert m["rmse_m"] == pytest.approx(np.sqrt((0.25 + 1.0 + 121.0) / 5))
    assert m["rel"] == pytest.approx((0.5 + 0.25 + 11 / 12) / 5)
    assert m["delta1"] == pytest.approx(2 / 5)


def test_a_hole_in_the_prediction_counts_as_a_miss_without_warnings():
    pred = PRED.copy()
    pred[0, 1] = 0.0  # where gt is 2 m
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = indoor_depth_metrics(pred, GT)
    assert m["rel"] == pytest.approx((0.5 + 1.0 + 0.25) / 4)
    assert m["delta1"] == pytest.approx(1 / 4)
    assert m["rmse_m"] == pytest.approx(np.sqrt((0.25 + 4.0 + 1.0) / 4))


def test_perfect_prediction_and_inputs_unchanged():
    gt = GT.copy()
    m = indoor_depth_metrics(gt, gt)
    assert m == {"rmse_m": 0.0, "rel": 0.0, "delta1": 1.0, "pixels": 4}
    assert np.array_equal(gt, GT)


def test_errors():
    with pytest.raises(DataError, match="no valid pixel"):
        indoor_depth_metrics(np.ones((2, 2)), np.full((2, 2), 11.0))
    with pytest.raises(ValueError, match="same"):
        indoor_depth_metrics(np.ones((2, 3)), np.ones((3, 2)))
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        indoor_depth_metrics(np.ones(4), np.ones(4))
