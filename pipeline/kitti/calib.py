"""KITTI calibration: object ``calib/*.txt``, odometry ``calib.txt`` and raw ``calib_*_to_*.txt``.

All three are read into one :class:`Calib`, so one projection serves every layout:

- ``P[i]`` (3 x 4) projects a point in the *rectified camera-0 frame* (x right, y down, z forward, metres)
  to pixels of camera i (0, 1 grey; 2, 3 colour);
- ``R0_rect`` (3 x 3) rotates the unrectified camera-0 frame into the rectified one;
- ``Tr_velo_to_cam`` (3 x 4) maps Velodyne coordinates (x forward, y left, z up, metres) to the
  unrectified camera-0 frame (in odometry ``calib.txt`` it is ``Tr`` and R0_rect is the identity);
- ``Tr_imu_to_velo`` (3 x 4), object calib only.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from pipeline.errors import DataError
from pipeline.fsutil import write_text_atomic

PathLike = os.PathLike | str


def _read_key_values(path: PathLike) -> dict[str, list[str]]:
    path = Path(path)
    if not path.is_file():
        raise DataError("calibration file not found", path)
    out: dict[str, list[str]] = {}
    for line in path.read_text().splitlines():
        if ":" not in line:
            continue
        key, _, rest = line.partition(":")
        out[key.strip()] = rest.split()
    return out


def _matrix(kv: dict[str, list[str]], key: str, shape: tuple[int, int], path: PathLike) -> np.ndarray:
    if key not in kv:
        raise DataError(f"calibration key {key!r} missing", path)
    vals = kv[key]
    n = shape[0] * shape[1]
    if len(vals) != n:
        raise DataError(f"calibration key {key!r} has {len(vals)} numbers, expected {n}", path)
    try:
        m = np.array([float(v) for v in vals], dtype=np.float64).reshape(shape)
    except ValueError:
        raise DataError(f"calibration key {key!r} holds a value that is not a number", path) from None
    if not np.isfinite(m).all():
        raise DataError(f"calibration key {key!r} holds a non-finite value", path)
    return m


def to_4x4(m: np.ndarray) -> np.ndarray:
    """Embed a 3x3 rotation or 3x4 rigid transform in a 4x4 homogeneous matrix."""
    out = np.eye(4)
    out[: m.shape[0], : m.shape[1]] = m
    return out


@dataclass(frozen=True)
class Calib:
    """One KITTI calibration (see the module docstring for frames and units)."""

    P: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    R0_rect: np.ndarray = field(default_factory=lambda: np.eye(3))
    Tr_velo_to_cam: np.ndarray = field(default_factory=lambda: np.eye(4)[:3])
    Tr_imu_to_velo: Optional[np.ndarray] = None

    @property
    def T_rect_velo(self) -> np.ndarray:
        """4x4 transform from Velodyne to the rectified camera-0 frame (R0_rect @ Tr_velo_to_cam)."""
        return to_4x4(self.R0_rect) @ to_4x4(self.Tr_velo_to_cam)

    def intrinsics(self, cam: int = 2) -> tuple[float, float, float, float]:
        """fx, fy, cx, cy [px] of camera ``cam``."""
        p = self.P[cam]
        return float(p[0, 0]), float(p[1, 1]), float(p[0, 2]), float(p[1, 2])

    def camera_offset(self, cam: int) -> np.ndarray:
        """Translation t (3,) [m] with x_cam = x_rect + t for camera ``cam`` (from P = K [I | t])."""
        p = self.P[cam]
        return np.linalg.solve(p[:, :3], p[:, 3])

    def baseline(self, left: int = 2, right: int = 3) -> float:
        """Stereo baseline [m] between cameras ``left`` and ``right`` (positive when right is to the right)."""
        return float(self.camera_offset(left)[0] - self.camera_offset(right)[0])

    def T_cam_rect(self, cam: int) -> np.ndarray:
        """4x4 transform from the rectified camera-0 frame to (rectified) camera ``cam``'s frame."""
        t = np.eye(4)
        t[:3, 3] = self.camera_offset(cam)
        return t


# ----------------------------------------------------------------------------------------- readers
def read_object_calib(path: PathLike) -> Calib:
    """Read an object-benchmark calib file (P0..P3, R0_rect, Tr_velo_to_cam, optional Tr_imu_to_velo)."""
    kv = _read_key_values(path)
    P = tuple(_matrix(kv, f"P{i}", (3, 4), path) for i in range(4))
    r0 = _matrix(kv, "R0_rect", (3, 3), path)
    tr = _matrix(kv, "Tr_velo_to_cam", (3, 4), path)
    imu = _matrix(kv, "Tr_imu_to_velo", (3, 4), path) if "Tr_imu_to_velo" in kv else None
    return Calib(P=P, R0_rect=r0, Tr_velo_to_cam=tr, Tr_imu_to_velo=imu)  # type: ignore[arg-type]


def read_odometry_calib(path: PathLike) -> Calib:
    """Read an odometry ``calib.txt`` (P0..P3 and Tr, Velodyne -> rectified camera 0)."""
    kv = _read_key_values(path)
    P = tuple(_matrix(kv, f"P{i}", (3, 4), path) for i in range(4))
    return Calib(P=P, R0_rect=np.eye(3), Tr_velo_to_cam=_matrix(kv, "Tr", (3, 4), path))  # type: ignore[arg-type]


def read_raw_calib(cam_to_cam: PathLike, velo_to_cam: PathLike) -> Calib:
    """Read KITTI raw ``calib_cam_to_cam.txt`` (P_rect_0i, R_rect_00) and ``calib_velo_to_cam.txt`` (R, T)."""
    c2c = _read_key_values(cam_to_cam)
    v2c = _read_key_values(velo_to_cam)
    P = tuple(_matrix(c2c, f"P_rect_0{i}", (3, 4), cam_to_cam) for i in range(4))
    r0 = _matrix(c2c, "R_rect_00", (3, 3), cam_to_cam)
    R = _matrix(v2c, "R", (3, 3), velo_to_cam)
    T = _matrix(v2c, "T", (3, 1), velo_to_cam)
    return Calib(P=P, R0_rect=r0, Tr_velo_to_cam=np.hstack([R, T]))  # type: ignore[arg-type]


CALIB_FORMATS = ("object", "odometry")
"""The one-file calibrations a camera-2 frame may come with (a raw drive's is a pair: :func:`read_raw_calib`)."""


def read_frame_calib(path: PathLike, calib_format: str = "object") -> Calib:
    """A frame's one-file calibration: an object ``calib/*.txt`` or an odometry ``calib.txt``."""
    if calib_format not in CALIB_FORMATS:
        raise ValueError(f"calib_format must be one of {CALIB_FORMATS}, got {calib_format!r}")
    return read_object_calib(path) if calib_format == "object" else read_odometry_calib(path)


# ----------------------------------------------------------------------------------------- writers
def _fmt(m: np.ndarray) -> str:
    return " ".join(f"{v:.12e}" for v in np.asarray(m, dtype=np.float64).ravel())


def write_object_calib(path: PathLike, calib: Calib) -> None:
    """Write an object-benchmark calib file in KITTI's layout (``%.12e``)."""
    lines = [f"P{i}: {_fmt(calib.P[i])}" for i in range(4)]
    lines += [f"R0_rect: {_fmt(calib.R0_rect)}", f"Tr_velo_to_cam: {_fmt(calib.Tr_velo_to_cam)}"]
    imu = calib.Tr_imu_to_velo if calib.Tr_imu_to_velo is not None else np.eye(4)[:3]
    lines.append(f"Tr_imu_to_velo: {_fmt(imu)}")
    write_text_atomic(path, "\n".join(lines) + "\n\n")


def write_odometry_calib(path: PathLike, calib: Calib) -> None:
    """Write an odometry ``calib.txt`` (Tr = R0_rect @ Tr_velo_to_cam, so the result is rectified)."""
    tr = calib.T_rect_velo[:3]
    lines = [f"P{i}: {_fmt(calib.P[i])}" for i in range(4)] + [f"Tr: {_fmt(tr)}"]
    write_text_atomic(path, "\n".join(lines) + "\n")


def write_raw_calib(cam_to_cam: PathLike, velo_to_cam: PathLike, calib: Calib, image_size: tuple[int, int]) -> None:
    """Write KITTI raw-style calibration files; ``image_size`` is (width, height) of the rectified images."""
    w, h = image_size
    c2c = ["calib_time: synthetic", "corner_dist: 0.000000e+00"]
    for i in range(4):
        c2c += [f"S_rect_0{i}: {float(w):.6e} {float(h):.6e}",
                f"R_rect_0{i}: {_fmt(calib.R0_rect if i == 0 else np.eye(3))}",
                f"P_rect_0{i}: {_fmt(calib.P[i])}"]
    v2c = ["calib_time: synthetic", f"R: {_fmt(calib.Tr_velo_to_cam[:, :3])}",
           f"T: {_fmt(calib.Tr_velo_to_cam[:, 3])}"]
    write_text_atomic(cam_to_cam, "\n".join(c2c) + "\n")
    write_text_atomic(velo_to_cam, "\n".join(v2c) + "\n")
