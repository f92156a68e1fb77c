"""ORB-SLAM3 settings files (OpenCV YAML, ``File.version: "1.0"``) generated from a KITTI ``calib.txt``.

ORB-SLAM3's settings reader is strict and fatal: a required key that is missing, an integer key written as a
real (``Camera.fps: 10.0``) or a real key that OpenCV parses as something else ends the whole process with
``exit(-1)`` (no exception). This module therefore writes every key ORB-SLAM3 reads for the three
non-inertial modes, integers as integers and every real with a decimal point (``35.0``, never ``35`` and
never an exponent), plus all ``Viewer.*`` keys even though no viewer runs.

Camera model: KITTI's images are rectified. The file declares ``Camera.type: "PinHole"`` without distortion
keys and gives, for stereo, the right camera (``Camera2.*`` from P3) and ``Stereo.T_c1_c2`` = [I | (b, 0, 0)]
(the right camera's pose in the left camera, b = :meth:`pipeline.kitti.calib.Calib.baseline` from P2 / P3).
ORB-SLAM3 then "rectifies" the pair with OpenCV's ``stereoRectify``, which for equal intrinsics and a pure x
translation is the identity (K unchanged). ``"Rectified"`` with ``Stereo.b`` alone is what ORB-SLAM3's own
KITTI example uses, but the ORB-SLAM3 inside ``pyorbslam3`` 0.1.1 segfaults with it in stereo mode (its
settings printer dereferences the absent second camera). One file serves all three modes: monocular reads
only ``Camera1.*``, RGB-D reads ``Stereo.b`` and ``RGBD.DepthMapFactor`` besides. Intrinsics come from P2
(the left colour camera, the one that is tracked).

Depth thresholds: ``Stereo.ThDepth`` is in baselines: points closer than ``ThDepth x b`` metres are "close"
(triangulated from one frame); ORB-SLAM2's KITTI setting is 35 (about 19 m at KITTI's 0.54 m baseline).
``RGBD.DepthMapFactor`` divides the depth image's values to give metres: 256 for KITTI's 16-bit depth PNGs
fed as their raw integer values.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Literal, Optional

import numpy as np

from pipeline.errors import DataError
from pipeline.fsutil import write_text_atomic
from pipeline.kitti.calib import Calib, read_odometry_calib

PathLike = os.PathLike | str
CameraType = Literal["Rectified", "PinHole"]


@dataclass(frozen=True)
class ViewerSettings:
    """Pangolin viewer keys; ORB-SLAM3 reads them (required when a viewer runs), never used headless."""

    KeyFrameSize: float = 0.6
    KeyFrameLineWidth: float = 2.0
    GraphLineWidth: float = 1.0
    PointSize: float = 2.0
    CameraSize: float = 0.7
    CameraLineWidth: float = 3.0
    ViewpointX: float = 0.0
    ViewpointY: float = -100.0
    ViewpointZ: float = -0.1
    ViewpointF: float = 2000.0


@dataclass(frozen=True)
class OrbSlamSettings:
    """Everything written to an ORB-SLAM3 settings file (pixels, metres, Hz).

    Attributes:
        fx, fy, cx, cy: intrinsics of the tracked (left colour) camera [px].
        baseline_m: stereo baseline [m] (also the RGB-D virtual baseline ORB-SLAM uses for ThDepth).
        right_intrinsics: (fx, fy, cx, cy) of the right camera [px] (``Camera2.*``); None: the left ones.
        width, height: image size [px].
        fps: frame rate [Hz], an integer in ORB-SLAM3.
        rgb: True when colour images are passed in RGB order (False: BGR).
        th_depth: close / far threshold in baselines.
        depth_map_factor: depth image value per metre (RGB-D).
        n_features, scale_factor, n_levels, ini_th_fast, min_th_fast: ORB extractor.
        camera_type: ``PinHole`` (written with ``Camera2.*`` and ``Stereo.T_c1_c2``; all modes) or
            ``Rectified`` (``Stereo.b`` only; crashes pyorbslam3 0.1.1 in stereo mode, see the module doc).
        th_far_points: optional ``System.thFarPoints`` [m] (ignore map points farther away; None: not written).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    baseline_m: float
    width: int
    height: int
    fps: int = 10
    rgb: bool = True
    th_depth: float = 35.0
    depth_map_factor: float = 256.0
    n_features: int = 2000
    scale_factor: float = 1.2
    n_levels: int = 8
    ini_th_fast: int = 20
    min_th_fast: int = 7
    right_intrinsics: Optional[tuple[float, float, float, float]] = None
    camera_type: CameraType = "PinHole"
    th_far_points: Optional[float] = None
    viewer: ViewerSettings = field(default_factory=ViewerSettings)

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "baseline_m", "th_depth", "depth_map_factor", "scale_factor"):
            if not float(getattr(self, name)) > 0:
                raise DataError(f"ORB-SLAM setting {name} must be > 0, got {getattr(self, name)}")
        for name in ("width", "height", "fps", "n_features", "n_levels"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v <= 0:
                raise DataError(f"ORB-SLAM setting {name} must be a positive integer, got {v!r}")
        if self.camera_type not in ("Rectified", "PinHole"):
            raise DataError(f"ORB-SLAM camera type must be Rectified or PinHole, got {self.camera_type!r}")

    def keys(self) -> dict[str, object]:
        """The settings as ``{key: value}`` in file order.

        Ints stay ints, reals are floats, strings str, and ``Stereo.T_c1_c2`` is a (4, 4) float array.
        """
        out: dict[str, object] = {
            "File.version": "1.0",
            "Camera.type": self.camera_type,
            "Camera1.fx": float(self.fx),
            "Camera1.fy": float(self.fy),
            "Camera1.cx": float(self.cx),
            "Camera1.cy": float(self.cy),
        }
        if self.camera_type == "PinHole":
            fx2, fy2, cx2, cy2 = self.right_intrinsics or (self.fx, self.fy, self.cx, self.cy)
            T_c1_c2 = np.eye(4)
            T_c1_c2[0, 3] = float(self.baseline_m)
            out.update({"Camera2.fx": float(fx2), "Camera2.fy": float(fy2), "Camera2.cx": float(cx2),
                        "Camera2.cy": float(cy2), "Stereo.T_c1_c2": T_c1_c2})
        out.update({
            "Camera.width": int(self.width),
            "Camera.height": int(self.height),
            "Camera.fps": int(self.fps),
            "Camera.RGB": int(bool(self.rgb)),
            "Stereo.b": float(self.baseline_m),
            "Stereo.ThDepth": float(self.th_depth),
            "RGBD.DepthMapFactor": float(self.depth_map_factor),
            "ORBextractor.nFeatures": int(self.n_features),
            "ORBextractor.scaleFactor": float(self.scale_factor),
            "ORBextractor.nLevels": int(self.n_levels),
            "ORBextractor.iniThFAST": int(self.ini_th_fast),
            "ORBextractor.minThFAST": int(self.min_th_fast),
        })
        if self.th_far_points is not None:
            out["System.thFarPoints"] = float(self.th_far_points)
        for name, value in asdict(self.viewer).items():
            out[f"Viewer.{name}"] = float(value)
        return out


def settings_from_calib(calib: Calib, width: int, height: int, **overrides) -> OrbSlamSettings:
    """ORB-SLAM settings for camera 2 of a KITTI calibration: intrinsics from P2, baseline from P2 / P3.

    Args:
        calib: the sequence's calibration.
        width, height: image size [px].
        overrides: any other :class:`OrbSlamSettings` field (fps, th_depth, n_features, ...).
    """
    fx, fy, cx, cy = calib.intrinsics(2)
    baseline = calib.baseline(2, 3)
    if not baseline > 0:
        raise DataError(f"stereo baseline from P2 / P3 must be > 0 m, got {baseline:.6f} m")
    overrides.setdefault("right_intrinsics", calib.intrinsics(3))
    return OrbSlamSettings(fx=fx, fy=fy, cx=cx, cy=cy, baseline_m=baseline, width=int(width),
                           height=int(height), **overrides)


def format_real(x: float) -> str:
    """A real as OpenCV's YAML reader takes it for a real: always a decimal point, never an exponent."""
    x = float(x)
    if x != x or x in (float("inf"), float("-inf")):
        raise DataError(f"ORB-SLAM setting value must be finite, got {x}")
    text = f"{x:.10f}".rstrip("0")
    if text.endswith("."):
        text += "0"
    if text in ("-0.0",):
        text = "0.0"
    return text


def format_settings(settings: OrbSlamSettings | dict[str, object]) -> str:
    """The settings-file text (``%YAML:1.0`` first, then ``key: value`` lines)."""
    keys = settings.keys() if isinstance(settings, OrbSlamSettings) else settings
    lines = ["%YAML:1.0", "# ORB-SLAM3 settings generated by slam.settings from a KITTI calib.txt", ""]
    for key, value in keys.items():
        if isinstance(value, str):
            text = f'"{value}"'
        elif isinstance(value, bool) or isinstance(value, int):
            text = str(int(value))
        elif isinstance(value, float):
            text = format_real(value)
        elif isinstance(value, np.ndarray) and value.ndim == 2:
            data = ", ".join(format_real(v) for v in value.ravel())
            text = (f"!!opencv-matrix\n  rows: {value.shape[0]}\n  cols: {value.shape[1]}\n  dt: f\n"
                    f"  data: [{data}]")
        else:
            raise TypeError(f"ORB-SLAM setting {key} has an unsupported value {value!r}")
        lines.append(f"{key}: {text}")
    return "\n".join(lines) + "\n"


def write_settings(path: PathLike, settings: OrbSlamSettings | dict[str, object]) -> Path:
    """Write an ORB-SLAM3 settings file atomically and return its path."""
    write_text_atomic(path, format_settings(settings))
    return Path(path)


def write_settings_for_sequence(path: PathLike, calib_path: PathLike, width: int, height: int,
                                **overrides) -> OrbSlamSettings:
    """Read an odometry ``calib.txt`` and write the matching settings file; returns the settings."""
    settings = settings_from_calib(read_odometry_calib(calib_path), width, height, **overrides)
    write_settings(path, settings)
    return settings


def read_settings(path: PathLike) -> dict[str, object]:
    """Read back a settings file written here: ``{key: int | float | str | (rows, cols) array}``.

    Only the subset :func:`format_settings` writes is understood: flat ``key: value`` lines (a real is a
    value with a '.') and ``!!opencv-matrix`` blocks with their data on one line.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError("ORB-SLAM settings file not found", path)
    out: dict[str, object] = {}
    lines = path.read_text().splitlines()
    n = 0
    while n < len(lines):
        line = lines[n]
        n += 1
        s = "" if line.lstrip().startswith("%") else line.split("#", 1)[0].strip()
        if not s:
            continue
        key, sep, value = s.partition(":")
        key, value = key.strip(), value.strip()
        if not sep:
            raise DataError(f"line {n} is not 'key: value'", path)
        if value == "!!opencv-matrix":
            fields: dict[str, str] = {}
            while n < len(lines) and lines[n].startswith((" ", "\t")):
                k2, _, v2 = lines[n].strip().partition(":")
                fields[k2.strip()] = v2.strip()
                n += 1
            try:
                rows, cols = int(fields["rows"]), int(fields["cols"])
                data = [float(v) for v in fields["data"].strip("[]").split(",")]
                out[key] = np.array(data, dtype=np.float64).reshape(rows, cols)
            except (KeyError, ValueError):
                raise DataError(f"matrix {key} before line {n} is malformed", path) from None
        elif value.startswith('"') and value.endswith('"'):
            out[key] = value[1:-1]
        else:
            try:
                out[key] = float(value) if "." in value else int(value)
            except ValueError:
                raise DataError(f"line {n}: value {value!r} of {key} is not a number", path) from None
    return out


def with_overrides(settings: OrbSlamSettings, **changes) -> OrbSlamSettings:
    """A copy of ``settings`` with some fields changed (validated again)."""
    return replace(settings, **changes)
