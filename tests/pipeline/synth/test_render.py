"""Frame-level products: semi-dense ground truth, penetration, drives and sequences."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.kitti.calib import read_object_calib
from pipeline.kitti.files import read_poses
from pipeline.kitti.geometry import rect_to_velo
from pipeline.synth.presets import get_preset
from pipeline.synth.render import (
    drive_setup,
    penetration_share,
    semi_dense_groundtruth,
    sequence_setup,
)
from pipeline.synth.trajectory import planar_track_from_kitti, relative_poses

H, W = 375, 1242


def test_groundtruth_keeps_returns_on_the_seen_surface_and_drops_the_rest(kitti_samples):
    calib = read_object_calib(kitti_samples / "object/training/calib/000001.txt")
    tz = calib.camera_offset(2)[2]
    dense = np.full((H, W), 10.0 + tz, np.float32)  # camera 2 sees a wall at z = 10 m everywhere
    rng = np.random.default_rng(0)
    wall = np.column_stack([rng.uniform(-5, 5, 400), rng.uniform(-1.5, 1.5, 400), np.full(400, 10.0)])
    behind = wall[:50] + [0, 0, 3.0]  # returns from 3 m behind the wall (seen through it by the LiDAR)
    T0 = np.eye(4)
    T1 = np.eye(4)
    T1[:3, 3] = [1.0, 0.0, 0.0]  # the next scan, taken 1 m further forward (Velodyne x)
    s0 = np.column_stack([rect_to_velo(np.vstack([wall[:200], behind]), calib), np.zeros(250)])
    s1 = np.column_stack([rect_to_velo(wall[200:], calib) - [1.0, 0, 0], np.zeros(200)])
    gt = semi_dense_groundtruth([(s0, T0), (s1, T1)], T0, calib, dense)
    vals = gt[gt > 0]
    assert 380 <= len(vals) <= 400  # the wall points (a few share a pixel), none of those behind it
    np.testing.assert_allclose(vals, 10.0 + tz, atol=1e-4)


def test_penetration_share_by_hand():
    dense = np.array([[5.0, 5.0, 5.0, 0.0]])
    sparse = np.array([[5.2, 7.0, 0.0, 9.0]])
    assert penetration_share(sparse, dense) == 0.5  # of the two sparse pixels with a dense value, one is behind


@pytest.mark.slow
def test_worlds_are_pure_functions_of_the_seed():
    pre = get_preset("tiny")
    a = drive_setup.__wrapped__(5, 0, pre, 1.65)
    b = drive_setup.__wrapped__(5, 0, pre, 1.65)
    c = drive_setup.__wrapped__(6, 0, pre, 1.65)
    np.testing.assert_array_equal(a.world.static.vertices, b.world.static.vertices)
    np.testing.assert_array_equal(a.poses, b.poses)
    assert a.world.agents == b.world.agents
    assert a.world.static.vertices.shape != c.world.static.vertices.shape or \
        not np.array_equal(a.world.static.vertices, c.world.static.vertices)
    assert len(a.poses) == pre.frames_per_drive + 2 * pre.gt_window
    kinds = {ag.kind for ag in a.world.agents}
    assert {"Car", "Pedestrian"} <= kinds


def test_a_sequence_follows_a_kitti_trajectory(kitti_samples):
    f = kitti_samples / "odometry/poses/00.txt"
    setup = sequence_setup.__wrapped__(0, 0, 60, 1.65, str(f))
    rel = relative_poses(setup.poses)
    real = read_poses(f).poses[:60]
    np.testing.assert_allclose(rel[:, [0, 2], 3], real[:, [0, 2], 3], atol=1e-6)
    _, h_real = planar_track_from_kitti(real)
    _, h_ours = planar_track_from_kitti(rel)
    np.testing.assert_allclose(h_ours, h_real, atol=1e-9)
    np.testing.assert_allclose(np.diff(setup.times), 0.1)
