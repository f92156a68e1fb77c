"""ORB-SLAM3 settings from a real KITTI calibration: values by hand, key types, every required key."""

from __future__ import annotations

import re

import numpy as np
import pytest

from pipeline.errors import DataError
from pipeline.kitti.calib import write_odometry_calib
from slam.settings import (
    OrbSlamSettings,
    format_real,
    format_settings,
    read_settings,
    settings_from_calib,
    write_settings,
    write_settings_for_sequence,
)

# What ORB-SLAM3's settings reader (File.version 1.0) requires for PinHole MONOCULAR / STEREO / RGBD, headless
# included, and of which type: a real key written as an integer or the reverse ends the process.
REAL_KEYS = ["Camera1.fx", "Camera1.fy", "Camera1.cx", "Camera1.cy", "Camera2.fx", "Camera2.fy", "Camera2.cx",
             "Camera2.cy", "Stereo.b", "Stereo.ThDepth", "RGBD.DepthMapFactor", "ORBextractor.scaleFactor",
             "Viewer.KeyFrameSize", "Viewer.KeyFrameLineWidth", "Viewer.GraphLineWidth", "Viewer.PointSize",
             "Viewer.CameraSize", "Viewer.CameraLineWidth", "Viewer.ViewpointX", "Viewer.ViewpointY",
             "Viewer.ViewpointZ", "Viewer.ViewpointF"]
INT_KEYS = ["Camera.width", "Camera.height", "Camera.fps", "Camera.RGB", "ORBextractor.nFeatures",
            "ORBextractor.nLevels", "ORBextractor.iniThFAST", "ORBextractor.minThFAST"]


def test_values_from_p2_p3_by_hand(real_calib):
    s = settings_from_calib(real_calib, 1242, 375)
    # P2 of 2011_09_26: fx = fy = 721.5377, cx = 609.5593, cy = 172.854
    assert (s.fx, s.fy, s.cx, s.cy) == (721.5377, 721.5377, 609.5593, 172.854)
    # camera offsets t = K^-1 p4: t_x = (p4_x - cx * p4_z) / fx for P2 and P3
    t2x = (44.85728 - 609.5593 * 2.745884e-03) / 721.5377      # +0.05985 m (camera 2 is left of camera 0)
    t3x = (-339.5242 - 609.5593 * 2.729905e-03) / 721.5377     # -0.47286 m
    assert s.baseline_m == pytest.approx(t2x - t3x, abs=1e-9)
    assert s.baseline_m == pytest.approx(0.53271, abs=1e-5)
    assert s.right_intrinsics == (721.5377, 721.5377, 609.5593, 172.854)


def test_file_text_types_and_keys(tmp_path, real_calib):
    path = write_settings(tmp_path / "s.yaml", settings_from_calib(real_calib, 1242, 375))
    text = path.read_text()
    assert text.startswith("%YAML:1.0\n")
    assert 'File.version: "1.0"' in text and 'Camera.type: "PinHole"' in text
    values = dict(re.findall(r"^([A-Za-z0-9_.]+): (\S+)$", text, flags=re.M))
    for key in REAL_KEYS:
        assert re.fullmatch(r"-?\d+\.\d+", values[key]), f"{key}: {values[key]!r} needs a decimal point"
    for key in INT_KEYS:
        assert re.fullmatch(r"\d+", values[key]), f"{key}: {values[key]!r} must be an integer"
    assert values["Camera.fps"] == "10" and values["Camera.RGB"] == "1"
    assert values["Stereo.ThDepth"] == "35.0" and values["RGBD.DepthMapFactor"] == "256.0"
    assert values["Camera1.fx"] == "721.5377" and values["Camera.width"] == "1242"
    back = read_settings(path)
    assert back["Camera.height"] == 375 and back["Stereo.b"] == pytest.approx(0.5327119288)
    T = back["Stereo.T_c1_c2"]
    want = np.eye(4)
    want[0, 3] = back["Stereo.b"]
    np.testing.assert_allclose(T, want)  # the right camera b metres along +x, no rotation


def test_format_real():
    assert format_real(35) == "35.0"
    assert format_real(721.5377) == "721.5377"
    assert format_real(1e-5) == "0.00001"
    assert format_real(-100) == "-100.0"
    assert format_real(-0.0) == "0.0"
    with pytest.raises(DataError):
        format_real(float("nan"))


def test_settings_for_sequence_and_overrides(tmp_path, real_calib):
    write_odometry_calib(tmp_path / "calib.txt", real_calib)
    s = write_settings_for_sequence(tmp_path / "o.yaml", tmp_path / "calib.txt", 1242, 375, th_depth=40.0,
                                    n_features=1500)
    back = read_settings(tmp_path / "o.yaml")
    assert back["Stereo.ThDepth"] == 40.0 and back["ORBextractor.nFeatures"] == 1500
    assert s.fx == pytest.approx(721.5377)


def test_bad_values_rejected():
    with pytest.raises(DataError, match="fps"):
        OrbSlamSettings(fx=700.0, fy=700.0, cx=600.0, cy=180.0, baseline_m=0.5, width=1242, height=375, fps=10.5)
    with pytest.raises(DataError, match="baseline"):
        OrbSlamSettings(fx=700.0, fy=700.0, cx=600.0, cy=180.0, baseline_m=0.0, width=1242, height=375)
    # a value of a type no settings file holds is a caller's error
    with pytest.raises(TypeError, match="unsupported"):
        format_settings({"Camera.fx": [700.0]})
