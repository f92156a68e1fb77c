"""Rectification against the pseudo depth, and GT+."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.completion import gt_plus, penetration_mask, pseudo_depth, rectify


def wall_with_penetrating_point() -> tuple[np.ndarray, np.ndarray]:
    """A near wall (8 m) sampled every other pixel, with one far return (30 m) showing through it."""
    sparse = np.zeros((40, 60), np.float32)
    sparse[10:30:2, 10:50:2] = 8.0
    sparse[20, 31] = 30.0  # between wall samples: the penetration problem
    return sparse, pseudo_depth(sparse)


def test_penetrating_point_is_removed_and_a_loose_threshold_keeps_it():
    sparse, pseudo = wall_with_penetrating_point()
    # the fill spreads the nearest depth: the wall covers the far point's pixel
    assert abs(pseudo[20, 31] - 8.0) < 0.01
    out = rectify(sparse, pseudo, threshold_m=1.0)
    assert out[20, 31] == 0.0
    expected = sparse.copy()
    expected[20, 31] = 0.0
    np.testing.assert_array_equal(out, expected)  # every wall sample stays
    # 22 m off the pseudo depth: kept by a threshold above that, dropped by one below
    assert rectify(sparse, pseudo, threshold_m=25.0)[20, 31] == np.float32(30.0)
    assert rectify(sparse, pseudo, threshold_m=21.0)[20, 31] == 0.0
    np.testing.assert_array_equal(penetration_mask(sparse, pseudo, 1.0), sparse != out)


def test_threshold_is_strict_and_inputs_untouched():
    sparse = np.array([[5.0, 5.0, 5.0, 0.0]], np.float32)
    pseudo = np.array([[5.5, 6.0, 6.5, 9.0]], np.float32)
    s0, p0 = sparse.copy(), pseudo.copy()
    np.testing.assert_array_equal(rectify(sparse, pseudo, 1.0), [[5.0, 5.0, 0.0, 0.0]])  # |d| = 1.0 stays
    np.testing.assert_array_equal(sparse, s0)
    np.testing.assert_array_equal(pseudo, p0)
    # no pseudo value at a sparse pixel: nothing confirms it, it goes
    assert rectify(np.array([[4.0]], np.float32), np.array([[0.0]], np.float32))[0, 0] == 0.0


def test_gt_plus_supplements_gt_where_it_is_empty():
    gt = np.array([[0.0, 10.0, 0.0, 12.0]], np.float32)
    rect = np.array([[3.0, 11.0, 0.0, 0.0]], np.float32)
    out = gt_plus(gt, rect)
    assert out.dtype == np.float32
    np.testing.assert_array_equal(out, [[3.0, 10.0, 0.0, 12.0]])  # GT wins where it has a value


def test_bad_inputs():
    a = np.zeros((4, 5), np.float32)
    with pytest.raises(ValueError, match="same shape"):
        rectify(a, np.zeros((4, 6), np.float32))
    with pytest.raises(ValueError, match="threshold"):
        rectify(a, a, threshold_m=0.0)
    with pytest.raises(TypeError, match="dtype"):
        gt_plus(a.astype(np.uint16), a)
