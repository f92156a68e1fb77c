"""Labels from geometry."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.synth.labels import LabelRules, ObjectView, bbox_of_pixels, build_labels, occlusion_level, truncation

P = np.array([[100.0, 0, 50, 0], [0, 100.0, 50, 0], [0, 0, 1, 0]])
SHAPE = (101, 101)  # pixel centres 0..100: the principal point is the image centre


def test_truncation_by_hand():
    thin = np.array([0.2, 0.001, 2.0])  # h, w, l: a 2 m long, 20 cm high, paper-thin box across the view
    assert truncation(thin, np.array([0.0, 0.1, 10.0]), 0.0, P, SHAPE) == pytest.approx(0.0)
    # x from -6 to -4 m at 10 m: u from -10 to 10, half of it left of the image
    assert truncation(thin, np.array([-5.0, 0.1, 10.0]), 0.0, P, SHAPE) == pytest.approx(0.5, abs=0.01)
    assert truncation(thin, np.array([0.0, 0.1, -10.0]), 0.0, P, SHAPE) == 1.0  # behind the camera
    straddle = truncation(np.array([1.0, 1.0, 8.0]), np.array([2.0, 0.5, 0.0]), np.pi / 2, P, SHAPE)
    assert 0.5 < straddle < 1.0  # partly behind the camera: its projection runs off the image


def test_occlusion_levels_and_boxes():
    assert [occlusion_level(f) for f in (1.0, 0.8, 0.79, 0.4, 0.39, 0.0)] == [0, 0, 1, 1, 2, 2]
    np.testing.assert_array_equal(bbox_of_pixels(np.array([3, 5, 4]), np.array([10, 2, 7])), [2, 3, 10, 5])


def _view(kind="Car", n_points=50, visible=400, full=500, height=40, z=20.0):
    return ObjectView(kind, np.array([1.5, 1.6, 3.9]), np.array([1.0, 1.6, z]), 0.3, visible, full,
                      np.array([10.0, 100.0, 60.0, 100.0 + height - 1]), 0.1, n_points)


def test_dontcare_rules_and_order():
    views = [_view(n_points=2), _view(kind="Pedestrian"), _view(height=10), _view(z=90.0), _view(visible=3)]
    lab, kept = build_labels(views, LabelRules())
    assert lab.type.tolist() == ["Pedestrian", "DontCare", "DontCare", "DontCare"]  # classes first
    assert [v.kind for v in kept] == ["Pedestrian", "Car", "Car", "Car"]
    assert lab.occluded[0] == 0 and lab.truncated[0] == 0.1
    np.testing.assert_allclose(lab.alpha[0], 0.3 - np.arctan2(1.0, 20.0))
    dc = lab.select(lab.type == "DontCare")
    assert np.all(dc.location == -1000) and np.all(dc.rotation_y == -10) and np.all(dc.occluded == -1)
