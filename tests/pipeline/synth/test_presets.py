"""Sensor rig and presets."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import ConfigError
from pipeline.kitti.calib import read_object_calib
from pipeline.synth.presets import DEFAULT_SENSORS, LidarConfig, get_preset, load_sensors


def test_sensor_yaml_holds_the_real_calibration_numbers(kitti_samples):
    real = read_object_calib(kitti_samples / "object/training/calib/000001.txt")
    cfg = load_sensors()
    c = cfg.calib.to_calib()
    for a, b in zip(c.P, real.P):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(c.R0_rect, real.R0_rect)
    np.testing.assert_array_equal(c.Tr_velo_to_cam, real.Tr_velo_to_cam)
    np.testing.assert_array_equal(c.Tr_imu_to_velo, real.Tr_imu_to_velo)
    assert cfg.image_shape == (375, 1242)
    assert "000001.txt" in DEFAULT_SENSORS.read_text()  # the source is named


def test_hdl64_beam_pattern():
    e = LidarConfig().elevations_deg()
    assert e.shape == (64,) and e[0] == 2.0 and e[-1] == -24.8
    np.testing.assert_allclose(np.diff(e[:32]), -(2.0 + 8.33) / 31)  # about 1/3 deg
    np.testing.assert_allclose(np.diff(e[32:]), -(24.8 - 8.83) / 31)  # about 1/2 deg
    assert np.all(np.diff(e) < 0)


def test_presets():
    d = get_preset("default")
    assert (d.train_drives * d.frames_per_drive, d.val_drives * d.frames_per_drive) == (300, 100)
    assert (d.odometry_sequences, d.sequence_frames(0), d.sequence_frames(1)) == (2, 500, 250)
    assert get_preset("large").sequence_frames(1) == get_preset("large").odometry_frames  # 0: as many as 00
    t = get_preset("tiny")
    assert (t.train_drives * t.frames_per_drive, t.val_drives * t.frames_per_drive) == (8, 4)
    assert get_preset("large").object_frames > d.object_frames
    with pytest.raises(ConfigError, match="unknown synth preset"):
        get_preset("huge")


def test_bad_sensor_file_is_refused(tmp_path):
    bad = tmp_path / "s.yaml"
    text = DEFAULT_SENSORS.read_text().replace("P2: [7.215377e+02, 0.0,", "P2: [")
    bad.write_text(text)
    with pytest.raises(ConfigError, match="12 numbers"):
        load_sensors(bad)
