"""The simulated 2D detector."""

from __future__ import annotations

import numpy as np

from pipeline.synth.detections import DetectorModel, GtObject, simulate_detections

SHAPE = (375, 1242)


def _objs(n, kind="Car", occluded=0, h=80.0):
    return [GtObject(kind, np.array([100.0, 150.0, 100.0 + 2 * h, 150.0 + h]), occluded, 0.0) for _ in range(n)]


def test_misses_grow_with_difficulty_and_boxes_stay_in_the_image():
    m = DetectorModel(false_positives_per_frame=0.0)
    easy = simulate_detections(_objs(2000), SHAPE, np.random.default_rng(0), m)
    hard = simulate_detections(_objs(2000, occluded=2, h=20.0), SHAPE, np.random.default_rng(0), m)
    assert abs(1 - len(easy) / 2000 - m.miss_easy) < 0.02
    assert len(hard) < 0.85 * len(easy)
    boxes = np.array([b for _, _, b in easy + hard])
    assert boxes.min() >= 0 and boxes[:, 2].max() <= SHAPE[1] - 1 and boxes[:, 3].max() <= SHAPE[0] - 1
    s_easy = np.mean([s for _, s, _ in easy])
    s_hard = np.mean([s for _, s, _ in hard])
    assert 0 < s_hard < s_easy < 1


def test_classes_false_positives_and_determinism():
    vans = simulate_detections(_objs(1000, "Van"), SHAPE, np.random.default_rng(1), DetectorModel(0, 0, 0, 0))
    assert {c for c, _, _ in vans} == {"Car"} and 500 < len(vans) < 700  # van_as_car 0.6
    rng = np.random.default_rng(3)
    fps = [len(simulate_detections([], SHAPE, rng)) for _ in range(2000)]
    assert abs(np.mean(fps) - DetectorModel().false_positives_per_frame) < 0.1  # Poisson, sd of the mean 0.025
    a = simulate_detections(_objs(20), SHAPE, np.random.default_rng(7))
    b = simulate_detections(_objs(20), SHAPE, np.random.default_rng(7))
    assert [(c, s, x.tolist()) for c, s, x in a] == [(c, s, x.tolist()) for c, s, x in b]
