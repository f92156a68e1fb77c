"""Post-processing: global thresholds and the paper's dynamic rule."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.completion import DYNAMIC, dynamic_threshold, keep_mask, postprocess


def test_dynamic_thresholds_at_the_band_edges():
    r = np.array([9.9, 10.0, 10.1, 39.9, 40.0, 40.1], np.float32)
    np.testing.assert_array_equal(dynamic_threshold(r), np.float32([0.1, 0.3, 0.3, 0.3, 0.3, 0.5]))


def test_dynamic_rule_keeps_and_drops_by_the_pseudo_range():
    pseudo = np.array([[9.9, 10.1, 39.9, 40.1]], np.float32)
    # deviations just inside / just outside each pixel's band
    inside = pseudo + np.float32([0.09, 0.29, 0.29, 0.49])
    outside = pseudo + np.float32([0.11, 0.31, 0.31, 0.51])
    np.testing.assert_array_equal(postprocess(inside, pseudo), inside)
    np.testing.assert_array_equal(postprocess(outside, pseudo), np.zeros_like(outside))
    np.testing.assert_array_equal(postprocess(pseudo - (inside - pseudo), pseudo) > 0, [[True] * 4])


def test_range_from_pred_differs_only_near_a_band_edge():
    pseudo = np.array([[9.9]], np.float32)
    pred = np.array([[10.15]], np.float32)  # 0.25 m off: the pseudo range says 0.1 m, the predicted 0.3 m
    assert not keep_mask(pred, pseudo, DYNAMIC)[0, 0]
    assert keep_mask(pred, pseudo, DYNAMIC, range_from="pred")[0, 0]


def test_global_thresholds_none_and_empty_pixels():
    pseudo = np.array([[10.0, 10.0, 10.0, 0.0, 10.0]], np.float32)
    pred = np.array([[12.9, 13.1, 7.0, 5.0, 0.0]], np.float32)
    p0 = pred.copy()
    np.testing.assert_array_equal(postprocess(pred, pseudo, 3.0), np.float32([[12.9, 0.0, 7.0, 0.0, 0.0]]))
    np.testing.assert_array_equal(pred, p0)
    # None keeps every predicted value, including where the pseudo depth has none
    np.testing.assert_array_equal(postprocess(pred, pseudo, None), pred)
    # a tighter threshold keeps a subset
    for loose, tight in [(10.0, 5.0), (5.0, 3.0), (3.0, 1.0)]:
        assert np.all(keep_mask(pred, pseudo, loose) >= keep_mask(pred, pseudo, tight))
    out = np.full(pred.shape, 7.0, np.float32)
    assert postprocess(pred, pseudo, 1.0, out=out) is out and out.sum() == 0


def test_bad_inputs():
    a = np.ones((3, 3), np.float32)
    with pytest.raises(ValueError, match="threshold"):
        postprocess(a, a, "adaptive")
    with pytest.raises(ValueError, match="threshold"):
        postprocess(a, a, -1.0)
    with pytest.raises(ValueError, match="range_from"):
        postprocess(a, a, DYNAMIC, range_from="gt")
    with pytest.raises(ValueError, match="same shape"):
        postprocess(a, np.ones((3, 4), np.float32))
    with pytest.raises(TypeError, match="float32"):
        postprocess(a, a, DYNAMIC, out=np.zeros((3, 3), np.float64))
    with pytest.raises(ValueError, match=r"shape \(3, 3\)"):
        postprocess(a, a, DYNAMIC, out=np.zeros((3, 4), np.float32))


def test_pp_threshold_of_a_config():
    from pipeline.completion.postprocess import DYNAMIC, pp_threshold

    assert pp_threshold("dynamic", 3.0) == DYNAMIC and pp_threshold("global", 3) == 3.0
    assert pp_threshold("none", 3.0) is None
    with pytest.raises(ValueError, match="pp_mode"):
        pp_threshold("adaptive", 3.0)
