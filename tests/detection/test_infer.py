"""Inference: a model with hand-set output layers gives boxes and scores derived here by hand."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from detection.boxes import MEAN_SIZE_LWH, frustum_to_rect
from detection.frustum import FrustumSet
from detection.infer import labels_by_frame, predict
from detection.model import FPointNetV1
from pipeline.kitti.files import format_labels, parse_labels


def _fixed_model(n=32) -> FPointNetV1:
    """Every point masked (object logit 1 vs 0), no T-Net residual, box net: centre +(0, 0, 1.5), bin 3, Car."""
    m = FPointNetV1(width=0.25, n_points=n, n_object_points=16).eval()
    with torch.no_grad():
        seg, tnet, box = m.seg_head[-1], m.tnet_fc[-1], m.box_fc[-1]
        for layer in (seg, tnet, box):
            layer.weight.zero_()
            layer.bias.zero_()
        seg.bias.copy_(torch.tensor([0.0, 1.0]))
        box.bias[2] = 1.5  # centre z offset
        box.bias[3 + 3] = 10.0  # heading bin 3 (90 degrees), residual 0
        box.bias[3 + 24 + 0] = 10.0  # size cluster 0 (Car), residual 0
    return m


def test_predict_by_hand(rng):
    n = 32
    f = 3
    pts = rng.normal(size=(f, n, 4)).astype(np.float32) + np.array([0, 1, 20, 0], np.float32)
    rot = np.array([0.0, 0.3, -0.5])
    fs = FrustumSet(np.array([4, 4, 9]), np.array(["Car", "Cyclist", "Car"]), np.tile([10.0, 20, 60, 80], (f, 1)),
                    rot, pts, np.ones((f, n), bool), None, np.array([0.9, 0.5, 1.0]), None, np.full(f, n))
    dets = predict(_fixed_model(n), fs)
    mean_f = fs.points_frustum()[..., :3].mean(axis=1)  # all points masked: centroid, then +1.5 m in z
    centre_rect = frustum_to_rect((mean_f + [0, 0, 1.5])[:, None, :], rot)[:, 0]
    l, w, h = MEAN_SIZE_LWH[0]
    np.testing.assert_allclose(dets.dimensions, np.tile([h, w, l], (f, 1)), rtol=1e-6)
    np.testing.assert_allclose(dets.location, centre_rect + [0, h / 2, 0], atol=1e-4)
    np.testing.assert_allclose(dets.rotation_y, np.pi / 2 + rot, atol=1e-6)
    p_mask = np.e / (1 + np.e)
    p_cls10 = np.exp(10) / (np.exp(10) + 11)  # 12 bins, one at logit 10
    p_size10 = np.exp(10) / (np.exp(10) + 7)
    np.testing.assert_allclose(dets.score, fs.scores * p_mask * p_cls10 * p_size10, rtol=1e-5)
    labels = labels_by_frame(dets, frame_ids=[4, 5, 9])
    assert sorted(labels) == [4, 5, 9] and len(labels[5]) == 0 and len(labels[4]) == 2
    text = format_labels(labels[4])
    assert all(len(line.split()) == 16 for line in text.splitlines())
    back = parse_labels(text)
    np.testing.assert_allclose(back.location, dets.location[:2])
    np.testing.assert_allclose(back.score, dets.score[:2])
    assert list(back.type) == ["Car", "Cyclist"]
    np.testing.assert_allclose(back.bbox, fs.box2d[:2])


def test_predict_checks_point_count(rng):
    fs = FrustumSet(np.zeros(1, np.int64), np.array(["Car"]), np.zeros((1, 4)), np.zeros(1),
                    np.zeros((1, 64, 4), np.float32), np.ones((1, 64), bool), None, np.ones(1), None, np.ones(1, int))
    with pytest.raises(ValueError, match="built for 32"):
        predict(_fixed_model(32), fs)
    empty = predict(_fixed_model(64), fs.select(np.zeros(1, bool)))
    assert len(empty) == 0 and labels_by_frame(empty, [3])[3].score.shape == (0,)
