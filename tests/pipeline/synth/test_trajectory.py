"""Roads and ego trajectories."""

from __future__ import annotations

import numpy as np

from pipeline.kitti.files import read_poses
from pipeline.synth.trajectory import (
    FRAME_DT_S,
    PATH_STEP_M,
    drive_along,
    path_from_curvature,
    path_through,
    planar_poses,
    planar_track_from_kitti,
    procedural_path,
    relative_poses,
    speed_profile,
)


def test_constant_curvature_draws_a_circle():
    R = 20.0
    n = int(round(2 * np.pi * R / PATH_STEP_M))
    p = path_from_curvature(np.full(n + 1, 1.0 / R))
    centre = np.array([0.0, R])
    np.testing.assert_allclose(np.linalg.norm(p.xy - centre, axis=1), R, rtol=1e-3)
    np.testing.assert_allclose(p.heading[-1], 2 * np.pi * (n * PATH_STEP_M) / (2 * np.pi * R), rtol=1e-9)


def test_procedural_route_turns_and_keeps_clear_of_itself():
    p = procedural_path(np.random.default_rng(4), 900)
    assert np.abs(np.degrees(np.diff(p.heading[:: int(40 / PATH_STEP_M)]))).max() > 60  # some corner
    far = p.xy[:: 20]
    d = np.linalg.norm(far[:, None] - far[None], axis=2)
    i, j = np.triu_indices(len(far), k=int(120 / (20 * PATH_STEP_M)))
    assert d[i, j].min() > 25  # no pass comes back onto an earlier one


def test_speed_profile_limits_lateral_acceleration():
    p = procedural_path(np.random.default_rng(5), 600)
    v = speed_profile(p, 10.0, lateral_accel=2.0)
    kappa = np.abs(np.gradient(p.heading, PATH_STEP_M))
    assert np.all(v ** 2 * kappa <= 2.0 + 1e-6) and v.max() <= 10.0
    s = drive_along(p, v, 60.0, 300)
    step = np.diff(s)
    assert 0.3 < step.min() and step.max() <= 10.0 * FRAME_DT_S + 1e-9


def test_planar_poses_are_level_cameras_looking_along_the_heading():
    T = planar_poses(np.array([[1.0, 2.0]]), np.array([np.pi / 2]), 1.65)[0]
    np.testing.assert_allclose(T[:3, 2], [0, 1, 0], atol=1e-12)  # forward = north
    np.testing.assert_allclose(T[:3, 1], [0, 0, -1])  # down
    np.testing.assert_allclose(T[:3, 0], [1, 0, 0], atol=1e-12)  # right = east
    np.testing.assert_allclose(T[:3, 3], [1, 2, 1.65])
    np.testing.assert_allclose(np.linalg.det(T[:3, :3]), 1.0)


def test_kitti_track_round_trip(kitti_samples):
    P = read_poses(kitti_samples / "odometry/poses/00.txt").poses[:500]
    xy, h = planar_track_from_kitti(P)
    rel = relative_poses(planar_poses(xy, h, 1.65))
    np.testing.assert_allclose(rel[:, 0, 3], P[:, 0, 3], atol=1e-6)  # x and z of the real file, y flattened
    np.testing.assert_allclose(rel[:, 2, 3], P[:, 2, 3], atol=1e-6)
    np.testing.assert_allclose(rel[:, 1, 3], 0.0, atol=1e-9)
    path, s = path_through(xy, 60, 200)
    on, _ = path.at(s)
    assert np.linalg.norm(on - xy, axis=1).max() < 1.5  # the road's centre line runs through the track
    assert np.all(np.diff(s) >= -1e-9) and path.length > s[-1] + 150
