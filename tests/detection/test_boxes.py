"""Box encoding: heading bins, size clusters, frustum frame <-> rect, and the torch corner twin."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from detection.boxes import (
    MEAN_SIZE_LWH,
    NUM_HEADING_BIN,
    SIZE_CLASSES,
    angle_to_class,
    box_center_rect,
    box_corners_torch,
    class_to_angle,
    class_to_size,
    decode_boxes,
    encode_boxes,
    frustum_rotation_angle,
    frustum_to_rect,
    one_hot,
    rect_to_frustum,
    size_to_class,
    wrap_angle,
)
from pipeline.errors import DataError
from pipeline.kitti.geometry import box_corners

DEG = np.pi / 180


def test_heading_bins_by_hand():
    a = np.array([0, 14, 16, -10, 30, 180, -165.5]) * DEG
    cls, res = angle_to_class(a)
    # bins are 30 degrees wide and centred on k * 30 degrees
    np.testing.assert_array_equal(cls, [0, 0, 1, 0, 1, 6, 6])
    np.testing.assert_allclose(res / DEG, [0, 14, -14, -10, 0, 0, 14.5], atol=1e-9)


def test_heading_round_trip(rng):
    a = rng.uniform(-3 * np.pi, 3 * np.pi, 1000)
    cls, res = angle_to_class(a)
    assert cls.min() >= 0 and cls.max() <= NUM_HEADING_BIN - 1
    assert np.all(np.abs(res) <= np.pi / NUM_HEADING_BIN + 1e-12)
    back = class_to_angle(cls, res)
    assert np.all(back > -np.pi) and np.all(back <= np.pi)
    np.testing.assert_allclose(np.cos(back - a), 1.0, atol=1e-12)
    np.testing.assert_allclose(back, wrap_angle(a), atol=1e-9)


def test_wrap_angle_range():
    np.testing.assert_allclose(wrap_angle(np.array([np.pi, -np.pi, 3 * np.pi, 0.5])), [np.pi, np.pi, np.pi, 0.5])


def test_size_clusters():
    # the three means REFERENCE.md quotes (l, w, h, 3 decimals) for the classes we detect
    np.testing.assert_allclose(MEAN_SIZE_LWH[SIZE_CLASSES.index("Car")], [3.883, 1.629, 1.526], atol=5e-4)
    np.testing.assert_allclose(MEAN_SIZE_LWH[SIZE_CLASSES.index("Pedestrian")], [0.844, 0.661, 1.763], atol=5e-4)
    np.testing.assert_allclose(MEAN_SIZE_LWH[SIZE_CLASSES.index("Cyclist")], [1.763, 0.597, 1.737], atol=5e-4)
    assert len(SIZE_CLASSES) == 8 and MEAN_SIZE_LWH.shape == (8, 3)
    cls, res = size_to_class(["Car", "Cyclist"], np.array([[4.0, 1.6, 1.5], MEAN_SIZE_LWH[5]]))
    np.testing.assert_array_equal(cls, [0, 5])
    np.testing.assert_allclose(res[1], 0.0)
    np.testing.assert_allclose(class_to_size(cls, res), [[4.0, 1.6, 1.5], MEAN_SIZE_LWH[5]])
    with pytest.raises(DataError, match="size cluster"):  # a type name from the data
        size_to_class(["Bus"], np.ones((1, 3)))
    with pytest.raises(ValueError, match="2 types but 1 sizes"):  # arrays that disagree: the caller's error
        size_to_class(["Car", "Car"], np.ones((1, 3)))


def test_one_hot():
    np.testing.assert_array_equal(one_hot(["Cyclist", "Car"]), [[0, 0, 1], [1, 0, 0]])
    with pytest.raises(DataError, match="classes"):
        one_hot(["Van"])


def _P(fx=700.0, cx=600.0, cy=180.0, t=(0.0, 0.0, 0.0)):
    K = np.array([[fx, 0, cx], [0, fx, cy], [0, 0, 1.0]])
    return np.concatenate([K, (K @ np.asarray(t))[:, None]], axis=1)


def test_frustum_angle_by_hand():
    P = _P()
    # box centred on the principal point: the ray is +z already, phi = 0
    assert frustum_rotation_angle(np.array([590, 170, 610, 190]), P)[0] == pytest.approx(0.0, abs=1e-12)
    # box centred 700 px (one focal length) right of it: ray (1, 0, 1), atan2(z, x) = 45 deg, phi = +45 deg
    phi = frustum_rotation_angle(np.array([1290, 170, 1310, 190]), P)[0]
    assert phi == pytest.approx(np.pi / 4)
    # the point (1, 0, 1) lands on +z at sqrt(2); a point to its right gets x > 0
    np.testing.assert_allclose(rect_to_frustum(np.array([[1.0, 0.5, 1.0]]), phi), [[0, 0.5, np.sqrt(2)]], atol=1e-12)
    assert rect_to_frustum(np.array([[2.0, 0.0, 1.0]]), phi)[0, 0] > 0


def test_frustum_rotation_is_fpointnet_rotate_pc_along_y(rng):
    # F-PointNet rotates with rot_angle = pi/2 + frustum_angle by x' = c x - s z, z' = s x + c z (written out here)
    pts = rng.normal(size=(50, 3)) * 10
    phi = 0.7
    c, s = np.cos(phi), np.sin(phi)
    expect = np.stack([c * pts[:, 0] - s * pts[:, 2], pts[:, 1], s * pts[:, 0] + c * pts[:, 2]], axis=1)
    np.testing.assert_allclose(rect_to_frustum(pts, phi), expect, atol=1e-12)
    np.testing.assert_allclose(frustum_to_rect(rect_to_frustum(pts, phi), phi), pts, atol=1e-12)
    # batched form, one angle per frustum
    batch = rng.normal(size=(3, 7, 4))
    angles = np.array([0.1, -0.5, 1.2])
    out = rect_to_frustum(batch, angles)
    for f in range(3):
        np.testing.assert_allclose(out[f], rect_to_frustum(batch[f], angles[f]), atol=1e-12)


def _random_boxes(rng, n):
    types = list(rng.choice(["Car", "Pedestrian", "Cyclist"], n))
    hwl = np.stack([rng.uniform(1.4, 1.9, n), rng.uniform(0.5, 1.8, n), rng.uniform(0.6, 4.5, n)], axis=1)
    loc = np.stack([rng.uniform(-15, 15, n), rng.uniform(1.0, 2.5, n), rng.uniform(5, 60, n)], axis=1)
    ry = rng.uniform(-np.pi, np.pi, n)
    phi = np.pi / 2 - np.arctan2(loc[:, 2], loc[:, 0]) + rng.normal(0, 0.02, n)
    return types, hwl, loc, ry, phi


def test_box_round_trip_frustum_to_camera(rng):
    types, hwl, loc, ry, phi = _random_boxes(rng, 200)
    tg = encode_boxes(types, hwl, loc, ry, phi)
    heading = class_to_angle(tg.heading_class, tg.heading_residual, wrap=False)
    size = class_to_size(tg.size_class, tg.size_residual)
    d, l2, r2 = decode_boxes(tg.center, heading, size, phi)
    np.testing.assert_allclose(d, hwl, atol=1e-12)
    np.testing.assert_allclose(l2, loc, atol=1e-9)
    np.testing.assert_allclose(r2, wrap_angle(ry), atol=1e-9)
    # boxes sit near the frustum axis: centre x small, z positive
    assert np.all(np.abs(tg.center[:, 0]) < 0.1 * tg.center[:, 2]) and np.all(tg.center[:, 2] > 0)


def test_frustum_frame_box_has_the_rotated_corners(rng):
    """Corners of the rect box, rotated into the frustum frame, are the corners of (centre_f, ry - phi, lwh)."""
    types, hwl, loc, ry, phi = _random_boxes(rng, 20)
    tg = encode_boxes(types, hwl, loc, ry, phi)
    rect = box_corners(hwl, loc, ry)  # (20, 8, 3)
    in_frustum = rect_to_frustum(rect, phi)
    heading = class_to_angle(tg.heading_class, tg.heading_residual)
    mine = box_corners_torch(torch.from_numpy(tg.center), torch.from_numpy(heading),
                             torch.from_numpy(hwl[:, [2, 1, 0]])).numpy()
    np.testing.assert_allclose(mine, in_frustum, atol=1e-9)


def test_torch_corners_match_geometry(rng):
    types, hwl, loc, ry, _ = _random_boxes(rng, 10)
    ref = box_corners(hwl, loc, ry)
    got = box_corners_torch(torch.from_numpy(box_center_rect(hwl, loc)), torch.from_numpy(ry),
                            torch.from_numpy(hwl[:, [2, 1, 0]])).numpy()
    np.testing.assert_allclose(got, ref, atol=1e-12)
    with pytest.raises(ValueError, match="expected center"):
        box_corners_torch(torch.zeros(2, 3), torch.zeros(3), torch.zeros(2, 3))


def test_encode_rejects_mismatched_lengths():
    with pytest.raises(ValueError, match="disagree in length"):
        encode_boxes(["Car"], np.ones((2, 3)), np.ones((2, 3)), np.zeros(2), np.zeros(2))
