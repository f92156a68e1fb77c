"""Projection and box geometry, checked on the real scans and with hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.kitti import calib, files, geometry


@pytest.fixture(scope="module")
def frame1(kitti_samples):
    root = kitti_samples / "object" / "training"
    return (calib.read_object_calib(root / "calib" / "000001.txt"), files.read_velodyne(root / "velodyne" / "000001.bin"),
            files.read_image(root / "image_2" / "000001.png"))


def test_projection_matches_independent_numpy(frame1):
    c, pts, img = frame1
    H, W = img.shape[:2]
    # independent computation straight from the calib matrices
    P2 = c.P[2]
    R0 = np.eye(4)
    R0[:3, :3] = c.R0_rect
    Tr = np.vstack([c.Tr_velo_to_cam, [0, 0, 0, 1]])
    X = np.hstack([pts[:, :3].astype(np.float64), np.ones((len(pts), 1))])
    y = (P2 @ R0 @ Tr @ X.T).T
    z = y[:, 2]
    u, v = y[:, 0] / z, y[:, 1] / z
    inside = (z > 0.1) & (np.rint(u) >= 0) & (np.rint(u) < W) & (np.rint(v) >= 0) & (np.rint(v) < H)
    vu, depth, idx = geometry.project_velo(pts, c, (H, W))
    assert len(idx) == int(inside.sum())
    np.testing.assert_array_equal(idx, np.nonzero(inside)[0])
    np.testing.assert_allclose(depth, z[inside], rtol=1e-12)
    np.testing.assert_array_equal(vu[:, 1], np.rint(u[inside]).astype(int))
    # a front-facing 64-beam scan covers about a fifth of the points inside the image
    assert 15000 < len(idx) < 30000


def test_sparse_depth_keeps_nearest(frame1):
    c, pts, img = frame1
    H, W = img.shape[:2]
    d = geometry.sparse_depth_from_scan(pts, c, (H, W))
    vu, depth, _ = geometry.project_velo(pts, c, (H, W))
    expected = np.full((H, W), np.inf)
    np.minimum.at(expected, (vu[:, 0], vu[:, 1]), depth)
    expected[np.isinf(expected)] = 0
    np.testing.assert_allclose(d, expected.astype(np.float32))
    assert 0.035 < (d > 0).mean() < 0.05  # KITTI: about 4% of image pixels


def test_every_box_contains_points(kitti_samples):
    root = kitti_samples / "object" / "training"
    for i in range(6):
        c = calib.read_object_calib(root / "calib" / f"{i:06d}.txt")
        lab = files.read_labels(root / "label_2" / f"{i:06d}.txt")
        lab = lab.select(lab.type != "DontCare")
        pts = geometry.velo_to_rect(files.read_velodyne(root / "velodyne" / f"{i:06d}.bin"), c)
        counts = geometry.points_in_boxes(pts, lab.dimensions, lab.location, lab.rotation_y).sum(axis=1)
        assert np.all(counts >= 9), (i, counts)


def test_box_corners_hand_values():
    # a 2 m high, 1 m wide, 4 m long box at (1, 2, 10) rotated by 90 degrees about y
    corners = geometry.box_corners([[2.0, 1.0, 4.0]], [[1.0, 2.0, 10.0]], [np.pi / 2])[0]
    # R_y(90) maps local x (length) to -z and local z (width) to +x
    np.testing.assert_allclose(corners[0], [1 + 0.5, 2.0, 10 - 2.0], atol=1e-12)
    np.testing.assert_allclose(corners[4], [1 + 0.5, 0.0, 10 - 2.0], atol=1e-12)
    np.testing.assert_allclose(corners.mean(axis=0), [1.0, 1.0, 10.0], atol=1e-12)
    inside = geometry.points_in_boxes(np.array([[1.0, 1.0, 10.0], [1.0, 1.0, 11.9], [1.0, 1.0, 12.1],
                                                [1.6, 1.0, 10.0], [1.0, 2.1, 10.0]]),
                                      [[2.0, 1.0, 4.0]], [[1.0, 2.0, 10.0]], [np.pi / 2])[0]
    np.testing.assert_array_equal(inside, [True, True, False, False, False])


def test_projected_boxes_match_labels(kitti_samples):
    """Unclipped, untruncated boxes project onto their labelled 2D boxes within a few pixels."""
    root = kitti_samples / "object" / "training"
    c = calib.read_object_calib(root / "calib" / "000004.txt")
    lab = files.read_labels(root / "label_2" / "000004.txt")
    lab = lab.select((lab.type != "DontCare") & (lab.truncated == 0))
    bb = geometry.box_to_image_bbox(geometry.box_corners(lab.dimensions, lab.location, lab.rotation_y), c.P[2])
    np.testing.assert_allclose(bb, lab.bbox, atol=2.0)


def test_frame_round_trips(frame1, rng):
    c, pts, _ = frame1
    back = geometry.rect_to_velo(geometry.velo_to_rect(pts[:1000], c), c)
    np.testing.assert_allclose(back, pts[:1000, :3], atol=1e-5)
    X = rng.uniform([-10, -2, 5], [10, 2, 60], size=(200, 3))
    uv, z = geometry.rect_to_image(X, c.P[2])
    np.testing.assert_allclose(geometry.image_to_rect(uv[:, 0], uv[:, 1], z, c.P[2]), X, atol=1e-9)


def test_observation_angle():
    # a car straight ahead facing right (ry = 0) has alpha 0; one at 45 degrees to the left has alpha pi/4
    np.testing.assert_allclose(geometry.observation_angle([[0, 1, 10], [-10, 1, 10]], [0.0, 0.0]), [0.0, np.pi / 4])
