"""Calibration readers and writers against the real KITTI files and hand-computed numbers."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import DataError
from pipeline.kitti import calib


def test_every_object_calib_loads(kitti_samples):
    for i in range(6):
        c = calib.read_object_calib(kitti_samples / "object" / "training" / "calib" / f"{i:06d}.txt")
        assert all(p.shape == (3, 4) for p in c.P)
        assert c.R0_rect.shape == (3, 3) and c.Tr_velo_to_cam.shape == (3, 4) and c.Tr_imu_to_velo.shape == (3, 4)
        np.testing.assert_allclose(c.R0_rect @ c.R0_rect.T, np.eye(3), atol=1e-5)


def test_hand_computed_values_000001(kitti_samples):
    c = calib.read_object_calib(kitti_samples / "object" / "training" / "calib" / "000001.txt")
    assert c.intrinsics(2) == (721.5377, 721.5377, 609.5593, 172.854)
    # P2 = K [I | t]: t_z = 2.745884e-03, t_x = (44.85728 - 609.5593 * t_z) / 721.5377
    tz = 2.745884e-03
    tx = (44.85728 - 609.5593 * tz) / 721.5377
    ty = (0.2163791 - 172.854 * tz) / 721.5377
    np.testing.assert_allclose(c.camera_offset(2), [tx, ty, tz], rtol=1e-9)
    # baseline between cameras 2 and 3: (t2_x - t3_x)
    tz3 = 2.729905e-03
    tx3 = (-339.5242 - 609.5593 * tz3) / 721.5377
    assert c.baseline(2, 3) == pytest.approx(tx - tx3, rel=1e-9)
    assert 0.53 < c.baseline(2, 3) < 0.54


def test_missing_p2(tmp_path, kitti_samples):
    text = (kitti_samples / "object" / "training" / "calib" / "000001.txt").read_text()
    p = tmp_path / "000001.txt"
    p.write_text("\n".join(line for line in text.splitlines() if not line.startswith("P2:")))
    with pytest.raises(DataError, match="'P2' missing") as e:
        calib.read_object_calib(p)
    assert e.value.path == str(p)


def test_short_key(tmp_path):
    p = tmp_path / "calib.txt"
    p.write_text("P0: 1 2 3\n")
    with pytest.raises(DataError, match="'P0' has 3 numbers, expected 12"):
        calib.read_odometry_calib(p)


def test_object_and_odometry_round_trip(tmp_path, kitti_samples):
    c = calib.read_object_calib(kitti_samples / "object" / "training" / "calib" / "000001.txt")
    calib.write_object_calib(tmp_path / "o.txt", c)
    back = calib.read_object_calib(tmp_path / "o.txt")
    for a, b in zip(c.P, back.P):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(back.Tr_velo_to_cam, c.Tr_velo_to_cam)
    calib.write_odometry_calib(tmp_path / "calib.txt", c)
    odo = calib.read_odometry_calib(tmp_path / "calib.txt")
    np.testing.assert_allclose(odo.T_rect_velo, c.T_rect_velo, atol=1e-12)


def test_raw_round_trip(tmp_path, kitti_samples):
    c = calib.read_object_calib(kitti_samples / "object" / "training" / "calib" / "000001.txt")
    calib.write_raw_calib(tmp_path / "c2c.txt", tmp_path / "v2c.txt", c, (1242, 375))
    raw = calib.read_raw_calib(tmp_path / "c2c.txt", tmp_path / "v2c.txt")
    np.testing.assert_allclose(raw.T_rect_velo, c.T_rect_velo, atol=1e-12)
    np.testing.assert_array_equal(raw.P[2], c.P[2])
