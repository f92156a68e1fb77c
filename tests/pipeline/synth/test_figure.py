"""The overview figure."""

from __future__ import annotations

import numpy as np

from pipeline.synth.figure import compose, depth_colour


def test_compose_marks_penetration_pixels_red():
    H, W = 40, 60
    rgb = np.full((H, W, 3), 100, np.uint8)
    dense = np.full((H, W), 10.0, np.float32)
    sparse = np.zeros((H, W), np.float32)
    sparse[20, 30] = 15.0  # 5 m behind the surface: penetration
    sparse[5, 5] = 10.1
    img = compose(rgb, sparse, dense, np.zeros((H, W), np.float32))
    assert img.shape == (4 * (H + 28), W, 3)
    panel4 = img[3 * (H + 28) + 28:]
    assert tuple(panel4[20, 30]) == (255, 30, 30) and tuple(panel4[5, 5]) != (255, 30, 30)
    assert np.all(depth_colour(np.zeros((3, 3), np.float32)) == 0)
