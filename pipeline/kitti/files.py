"""Readers and writers for KITTI's per-frame files.

Units and frames, as KITTI ships them:

- velodyne ``.bin``: N x 4 float32 (x, y, z in metres in the Velodyne frame: x forward, y left, z up;
  reflectance in [0, 1]);
- depth PNG: uint16, metres = value / 256, 0 = no value;
- images: 8-bit colour PNGs (returned as H x W x 3 uint8 RGB);
- label_2: one object a line, 15 columns (16 with a detection score), camera-rectified frame
  (x right, y down, z forward, metres; location is the bottom centre of the box);
- poses: 12 numbers a line, the 3 x 4 pose of camera 0 at frame i in the camera-0 frame of frame 0
  (some tools write a 13th, leading column with the frame index);
- ``times.txt``: one timestamp in seconds a line;
- TUM trajectories (evo's ``tum`` format, not a KITTI file): ``timestamp tx ty tz qx qy qz qw`` a line
  (seconds, metres, unit quaternion x y z w), lines starting with ``#`` are comments;
- F-PointNet's ``rgb_detection_*.txt``: ``path class_id score x1 y1 x2 y2`` (pixels), class 1 Pedestrian,
  2 Car, 3 Cyclist.

Every reader raises :class:`~pipeline.errors.DataError` naming the file for anything malformed; every
writer writes atomically (temporary name, then rename).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import cv2
import numpy as np

from pipeline.errors import DataError
from pipeline.fsutil import atomic_path, write_text_atomic

PathLike = os.PathLike | str

DEPTH_SCALE = 256.0
"""KITTI depth PNGs store metres x 256 as uint16."""

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


# ----------------------------------------------------------------------------------------- helpers
def _require_file(path: PathLike) -> Path:
    path = Path(path)
    if not path.is_file():
        raise DataError("file not found", path)
    return path


def format_float(x: float) -> str:
    """Shortest decimal text that reads back as the same float64 (``-0`` written as ``0``)."""
    x = float(x)
    if x == 0.0:
        return "0"
    return np.format_float_positional(x, unique=True, trim="-") if 1e-4 <= abs(x) < 1e8 else repr(x)


def _parse_float_rows(path: Path, ncols: Sequence[int], comment: Optional[str] = None) -> np.ndarray:
    """Parse a whitespace table whose lines all have one of ``ncols`` columns (and the same count); lines that
    start with ``comment`` (when given) are skipped."""
    rows = []
    width = None
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip() or (comment is not None and line.startswith(comment)):
            continue
        parts = line.split()
        if len(parts) not in ncols or (width is not None and len(parts) != width):
            want = " or ".join(str(n) for n in ncols) if width is None else str(width)
            raise DataError(f"line {lineno} has {len(parts)} columns, expected {want}", path)
        width = len(parts)
        try:
            rows.append([float(v) for v in parts])
        except ValueError:
            raise DataError(f"line {lineno} holds a value that is not a number", path) from None
    if not rows:
        raise DataError("file holds no rows", path)
    arr = np.asarray(rows, dtype=np.float64)
    bad = ~np.isfinite(arr)
    if bad.any():
        raise DataError(f"line {int(np.argwhere(bad)[0, 0]) + 1} holds a non-finite value", path)
    return arr


# ----------------------------------------------------------------------------------------- velodyne
def read_velodyne(path: PathLike) -> np.ndarray:
    """Read a Velodyne scan: (N, 4) float32 x, y, z [m, Velodyne frame], reflectance."""
    path = _require_file(path)
    size = path.stat().st_size
    if size % 16:
        raise DataError(f"size {size} bytes is not a multiple of 16 (4 float32 a point): truncated?", path)
    pts = np.fromfile(path, dtype=np.float32).reshape(-1, 4)
    if not np.isfinite(pts).all():
        raise DataError("scan holds non-finite values", path)
    return pts


def write_velodyne(path: PathLike, points: np.ndarray) -> None:
    """Write an (N, 4) scan as float32 x, y, z, reflectance."""
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 4:
        raise DataError(f"a scan must be (N, 4), got {points.shape}", path)
    with atomic_path(path) as tmp:
        np.ascontiguousarray(points, dtype=np.float32).tofile(tmp)


# ----------------------------------------------------------------------------------------- PNG header
@dataclass(frozen=True)
class PngInfo:
    """What a PNG header says: size, bit depth per channel and colour type (0 grey, 2 RGB, 3 palette, ...)."""

    width: int
    height: int
    bit_depth: int
    color_type: int

    @property
    def channels(self) -> int:
        return {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}.get(self.color_type, 0)


def read_png_info(path: PathLike) -> PngInfo:
    """Read the IHDR chunk of a PNG without decoding it (cheap checks of size and bit depth)."""
    path = _require_file(path)
    with open(path, "rb") as f:
        head = f.read(33)
    if len(head) < 33 or head[:8] != PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise DataError("not a PNG file (bad signature or header)", path)
    width = int.from_bytes(head[16:20], "big")
    height = int.from_bytes(head[20:24], "big")
    return PngInfo(width, height, head[24], head[25])


def _imread(path: Path, flags: int) -> np.ndarray:
    img = cv2.imread(str(path), flags)
    if img is None:
        raise DataError("cannot decode image (corrupt or not an image)", path)
    return img


# ----------------------------------------------------------------------------------------- depth
def read_depth_png(path: PathLike) -> np.ndarray:
    """Read a KITTI depth PNG as (H, W) float32 metres, 0 where there is no value."""
    path = _require_file(path)
    info = read_png_info(path)
    if info.bit_depth != 16 or info.channels != 1:
        raise DataError(
            f"depth PNG must be 16-bit single-channel, got {info.bit_depth}-bit with {info.channels} channel(s)",
            path,
        )
    raw = _imread(path, cv2.IMREAD_UNCHANGED)
    if raw.dtype != np.uint16 or raw.ndim != 2:
        raise DataError(f"depth PNG decoded as {raw.dtype} {raw.shape}, expected uint16 (H, W)", path)
    return raw.astype(np.float32) / np.float32(DEPTH_SCALE)


def depth_to_uint16(depth_m: np.ndarray) -> np.ndarray:
    """Quantise metres to KITTI's uint16 (round to 1/256 m; values beyond 255.996 m are clipped)."""
    depth_m = np.asarray(depth_m, dtype=np.float64)
    if not np.isfinite(depth_m).all():
        raise DataError("depth map holds non-finite values")
    return np.clip(np.rint(depth_m * DEPTH_SCALE), 0, 65535).astype(np.uint16)


def write_depth_png(path: PathLike, depth_m: np.ndarray) -> None:
    """Write (H, W) metres as a KITTI uint16 depth PNG (0 = no value; negative values are clipped to 0)."""
    depth_m = np.asarray(depth_m)
    if depth_m.ndim != 2:
        raise DataError(f"a depth map must be (H, W), got {depth_m.shape}", path)
    try:
        raw = depth_to_uint16(depth_m)
    except DataError as e:
        raise DataError(e.message, path) from None
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), raw):
            raise DataError("OpenCV could not write the PNG", path)


# ----------------------------------------------------------------------------------------- images
def read_image(path: PathLike) -> np.ndarray:
    """Read an 8-bit image as (H, W, 3) uint8 RGB (grey images are replicated to three channels)."""
    path = _require_file(path)
    img = _imread(path, cv2.IMREAD_UNCHANGED)
    if img.dtype != np.uint8:
        raise DataError(f"image must be 8-bit, got {img.dtype}", path)
    if img.ndim == 2:
        return np.repeat(img[:, :, None], 3, axis=2)
    if img.shape[2] == 4:
        img = img[:, :, :3]
    return np.ascontiguousarray(img[:, :, ::-1])


def write_image(path: PathLike, rgb: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 RGB image (PNG by default; format from the suffix)."""
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise DataError(f"an image must be (H, W, 3) uint8, got {rgb.dtype} {rgb.shape}", path)
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), np.ascontiguousarray(rgb[:, :, ::-1])):
            raise DataError("OpenCV could not write the image", path)


# ----------------------------------------------------------------------------------------- labels
LABEL_COLUMNS = 15
"""type, truncated, occluded, alpha, x1, y1, x2, y2, h, w, l, x, y, z, rotation_y (+ score in results)."""


@dataclass(frozen=True)
class Labels:
    """Objects of one frame in KITTI's label_2 layout, as arrays (N objects).

    Attributes:
        type: (N,) object class names (``Car``, ``Pedestrian``, ``DontCare``, ...).
        truncated: (N,) float in [0, 1] (-1 for DontCare).
        occluded: (N,) int 0..3 (-1 for DontCare).
        alpha: (N,) observation angle [rad].
        bbox: (N, 4) 2D box x1, y1, x2, y2 [px] in image_2.
        dimensions: (N, 3) h, w, l [m].
        location: (N, 3) x, y, z of the bottom centre in the rectified camera frame [m].
        rotation_y: (N,) yaw about the camera y axis [rad].
        score: (N,) detection scores, or None for ground truth.
    """

    type: np.ndarray
    truncated: np.ndarray
    occluded: np.ndarray
    alpha: np.ndarray
    bbox: np.ndarray
    dimensions: np.ndarray
    location: np.ndarray
    rotation_y: np.ndarray
    score: Optional[np.ndarray] = None

    def __len__(self) -> int:
        return int(self.type.shape[0])

    @staticmethod
    def empty(with_score: bool = False) -> "Labels":
        z = np.zeros((0,), np.float64)
        return Labels(
            type=np.zeros((0,), dtype="<U16"), truncated=z, occluded=np.zeros((0,), np.int64), alpha=z,
            bbox=np.zeros((0, 4)), dimensions=np.zeros((0, 3)), location=np.zeros((0, 3)), rotation_y=z,
            score=z.copy() if with_score else None,
        )

    def select(self, mask: np.ndarray) -> "Labels":
        """The objects where ``mask`` (bool (N,) or index array) holds."""
        return Labels(
            type=self.type[mask], truncated=self.truncated[mask], occluded=self.occluded[mask],
            alpha=self.alpha[mask], bbox=self.bbox[mask], dimensions=self.dimensions[mask],
            location=self.location[mask], rotation_y=self.rotation_y[mask],
            score=None if self.score is None else self.score[mask],
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Labels):
            return NotImplemented
        if (self.score is None) != (other.score is None):
            return False
        names = ["type", "truncated", "occluded", "alpha", "bbox", "dimensions", "location", "rotation_y"]
        if self.score is not None:
            names.append("score")
        return all(np.array_equal(getattr(self, n), getattr(other, n)) for n in names)


def parse_labels(text: str, path: Optional[PathLike] = None, allow_score: bool = True) -> Labels:
    """Parse label_2 text (15 columns a line; 16 with a score when ``allow_score``)."""
    rows = [line.split() for line in text.splitlines() if line.strip()]
    if not rows:
        return Labels.empty()
    width = len(rows[0])
    allowed = (15, 16) if allow_score else (15,)
    for lineno, parts in enumerate(rows, 1):
        if len(parts) not in allowed or len(parts) != width:
            want = " or ".join(map(str, allowed)) if lineno == 1 else str(width)
            raise DataError(f"label line {lineno} has {len(parts)} columns, expected {want}", path)
    try:
        nums = np.array([[float(v) for v in p[1:]] for p in rows], dtype=np.float64)
    except ValueError:
        raise DataError("label file holds a value that is not a number", path) from None
    if not np.isfinite(nums).all():
        raise DataError("label file holds a non-finite value", path)
    return Labels(
        type=np.array([p[0] for p in rows], dtype="<U16"),
        truncated=nums[:, 0],
        occluded=nums[:, 1].astype(np.int64),
        alpha=nums[:, 2],
        bbox=nums[:, 3:7],
        dimensions=nums[:, 7:10],
        location=nums[:, 10:13],
        rotation_y=nums[:, 13],
        score=nums[:, 14] if width == 16 else None,
    )


def read_labels(path: PathLike, allow_score: bool = True) -> Labels:
    """Read a label_2 (15 columns) or result (16 columns, with score) file."""
    path = _require_file(path)
    return parse_labels(path.read_text(), path, allow_score)


def format_labels(labels: Labels) -> str:
    """label_2 text for ``labels`` (16 columns when it has scores); floats in shortest round-trip form."""
    lines = []
    for i in range(len(labels)):
        vals = [labels.truncated[i], labels.occluded[i], labels.alpha[i], *labels.bbox[i], *labels.dimensions[i],
                *labels.location[i], labels.rotation_y[i]]
        if labels.score is not None:
            vals.append(labels.score[i])
        txt = [str(labels.type[i])] + [str(int(labels.occluded[i])) if k == 1 else format_float(v)
                                       for k, v in enumerate(vals)]
        lines.append(" ".join(txt))
    return "".join(line + "\n" for line in lines)


def write_labels(path: PathLike, labels: Labels) -> None:
    """Write a label_2 / result file atomically."""
    write_text_atomic(path, format_labels(labels))


# ----------------------------------------------------------------------------------------- poses
@dataclass(frozen=True)
class PoseFile:
    """Poses read from a KITTI pose file.

    Attributes:
        poses: (N, 4, 4) float64 homogeneous poses (camera-0 at frame i expressed in the first camera frame).
        frame_ids: (N,) int frame indices (0..N-1 for 12-column files, the leading column otherwise).
    """

    poses: np.ndarray
    frame_ids: np.ndarray


def read_poses(path: PathLike) -> PoseFile:
    """Read a pose file with 12 numbers a line, or 13 with a leading frame index."""
    path = _require_file(path)
    arr = _parse_float_rows(path, (12, 13))
    if arr.shape[1] == 13:
        ids = arr[:, 0]
        if not np.all(ids == np.round(ids)) or np.any(np.diff(ids) <= 0):
            raise DataError("the frame-index column is not increasing integers", path)
        frame_ids, arr = ids.astype(np.int64), arr[:, 1:]
    else:
        frame_ids = np.arange(arr.shape[0], dtype=np.int64)
    poses = np.tile(np.eye(4), (arr.shape[0], 1, 1))
    poses[:, :3, :] = arr.reshape(-1, 3, 4)
    return PoseFile(poses, frame_ids)


def format_poses(poses: np.ndarray, frame_ids: Optional[np.ndarray] = None) -> str:
    """Pose-file text: 12 numbers a line (13 with a leading frame index when ``frame_ids`` is given)."""
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] not in ((3, 4), (4, 4)):
        raise DataError(f"poses must be (N, 3, 4) or (N, 4, 4), got {poses.shape}")
    flat = poses[:, :3, :].reshape(-1, 12)
    lines = []
    for i, row in enumerate(flat):
        head = [str(int(frame_ids[i]))] if frame_ids is not None else []
        lines.append(" ".join(head + [repr(float(v)) for v in row]))
    return "".join(line + "\n" for line in lines)


def write_poses(path: PathLike, poses: np.ndarray, frame_ids: Optional[np.ndarray] = None) -> None:
    """Write poses in KITTI's format atomically."""
    if not np.isfinite(np.asarray(poses, dtype=np.float64)).all():
        raise DataError("poses hold non-finite values", path)
    write_text_atomic(path, format_poses(poses, frame_ids))


def read_times(path: PathLike) -> np.ndarray:
    """Read ``times.txt``: (N,) float64 seconds."""
    path = _require_file(path)
    return _parse_float_rows(path, (1,))[:, 0]


def write_times(path: PathLike, times_s: np.ndarray) -> None:
    """Write ``times.txt`` in KITTI's ``%e`` style."""
    write_text_atomic(path, "".join(f"{t:.6e}\n" for t in np.asarray(times_s, dtype=np.float64)))


# ----------------------------------------------------------------------------------------- TUM trajectories
TUM_COLUMNS = 8


@dataclass(frozen=True)
class TumFile:
    """Poses read from a TUM trajectory file (checked as :func:`read_tum_poses` says).

    Attributes:
        times_s: (N,) float64 timestamps [s], strictly increasing.
        poses: (N, 4, 4) float64 homogeneous poses (rotation from the normalised quaternion).
    """

    times_s: np.ndarray
    poses: np.ndarray


def read_tum_poses(path: PathLike) -> TumFile:
    """Read and check a TUM trajectory: 8 numbers a line (``#`` comments skipped), finite, timestamps strictly
    increasing, non-zero quaternions. Every problem is a :class:`DataError` naming the file and line."""
    path = _require_file(path)
    arr = _parse_float_rows(path, (TUM_COLUMNS,), comment="#")
    back = np.nonzero(np.diff(arr[:, 0]) <= 0)[0]
    if back.size:
        i = int(back[0])
        raise DataError(f"timestamps must increase: {arr[i + 1, 0]!r} follows {arr[i, 0]!r} (data row {i + 2})",
                        path)
    norm = np.linalg.norm(arr[:, 4:8], axis=1)
    if np.any(norm < 1e-12):
        raise DataError(f"data row {int(np.argmax(norm < 1e-12)) + 1} holds a zero quaternion", path)
    from evo.core.transformations import quaternion_matrix

    poses = np.tile(np.eye(4), (arr.shape[0], 1, 1))
    for i, (x, y, z, w) in enumerate(arr[:, 4:8] / norm[:, None]):
        poses[i, :3, :3] = quaternion_matrix([w, x, y, z])[:3, :3]  # evo's convention: w first
    poses[:, :3, 3] = arr[:, 1:4]
    return TumFile(arr[:, 0].copy(), poses)


def format_tum_poses(times_s: np.ndarray, poses: np.ndarray, header: Sequence[str] = ()) -> str:
    """TUM trajectory text, ``timestamp tx ty tz qx qy qz qw`` a line (the quaternion of each rotation, by evo's
    :func:`~evo.core.transformations.quaternion_from_matrix`, w >= 0), ``# ``-prefixed ``header`` lines first.

    Args:
        times_s: (N,) strictly increasing timestamps [s].
        poses: (N, 4, 4) or (N, 3, 4) poses with orthonormal rotations [m].
        header: comment lines (without the ``#``) that evo's reader skips.
    """
    from evo.core.transformations import quaternion_from_matrix

    times_s = np.asarray(times_s, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] not in ((3, 4), (4, 4)):
        raise DataError(f"poses must be (N, 3, 4) or (N, 4, 4), got {poses.shape}")
    if times_s.shape != (poses.shape[0],):
        raise DataError(f"{poses.shape[0]} poses but {times_s.size} timestamps")
    if times_s.size > 1 and not np.all(np.diff(times_s) > 0):
        raise DataError("timestamps must increase")
    lines = ["# " + h for h in header]
    for t, p in zip(times_s, poses):
        m = np.eye(4)
        m[:3, :3] = p[:3, :3]
        w, x, y, z = quaternion_from_matrix(m)
        q = np.array([x, y, z, w]) * (-1.0 if w < 0 else 1.0)
        lines.append(" ".join(repr(float(v)) for v in (t, *p[:3, 3], *q)))
    return "".join(line + "\n" for line in lines)


def write_tum_poses(path: PathLike, times_s: np.ndarray, poses: np.ndarray, header: Sequence[str] = ()) -> None:
    """Write a TUM trajectory (:func:`format_tum_poses`) atomically."""
    if not (np.isfinite(np.asarray(poses, dtype=np.float64)).all()
            and np.isfinite(np.asarray(times_s, dtype=np.float64)).all()):
        raise DataError("trajectory holds non-finite values", path)
    try:
        text = format_tum_poses(times_s, poses, header)
    except DataError as e:
        raise DataError(e.message, path) from None
    write_text_atomic(path, text)


# ----------------------------------------------------------------------------------------- 2D detections
RGB_DETECTION_CLASSES = {1: "Pedestrian", 2: "Car", 3: "Cyclist"}
RGB_DETECTION_IDS = {v: k for k, v in RGB_DETECTION_CLASSES.items()}
_FRAME_RE = re.compile(r"(\d+)\.\w+$")


@dataclass(frozen=True)
class RgbDetections:
    """F-PointNet-format 2D detections (N rows).

    Attributes:
        frame_ids: (N,) int frame numbers taken from the image file names.
        classes: (N,) class names (Pedestrian / Car / Cyclist).
        scores: (N,) detector scores.
        boxes: (N, 4) x1, y1, x2, y2 [px].
        paths: (N,) the image paths as written in the file.
    """

    frame_ids: np.ndarray
    classes: np.ndarray
    scores: np.ndarray
    boxes: np.ndarray
    paths: np.ndarray

    def __len__(self) -> int:
        return int(self.frame_ids.shape[0])

    def select(self, mask: np.ndarray) -> "RgbDetections":
        return RgbDetections(self.frame_ids[mask], self.classes[mask], self.scores[mask], self.boxes[mask],
                             self.paths[mask])


def read_rgb_detections(path: PathLike) -> RgbDetections:
    """Read F-PointNet's ``rgb_detection_*.txt`` (``path class_id score x1 y1 x2 y2`` a line)."""
    path = _require_file(path)
    paths, ids, cls, nums = [], [], [], []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 7:
            raise DataError(f"line {lineno} has {len(parts)} columns, expected 7", path)
        m = _FRAME_RE.search(parts[0])
        if m is None:
            raise DataError(f"line {lineno}: cannot read a frame number from {parts[0]!r}", path)
        try:
            cid = int(parts[1])
            vals = [float(v) for v in parts[2:]]
        except ValueError:
            raise DataError(f"line {lineno} holds a value that is not a number", path) from None
        if cid not in RGB_DETECTION_CLASSES:
            raise DataError(f"line {lineno}: unknown class id {cid} (1 Pedestrian, 2 Car, 3 Cyclist)", path)
        if not np.isfinite(vals).all():
            raise DataError(f"line {lineno} holds a non-finite value", path)
        paths.append(parts[0])
        ids.append(int(m.group(1)))
        cls.append(RGB_DETECTION_CLASSES[cid])
        nums.append(vals)
    arr = np.asarray(nums, dtype=np.float64).reshape(-1, 5)
    return RgbDetections(np.asarray(ids, np.int64), np.asarray(cls, dtype="<U16"), arr[:, 0], arr[:, 1:5],
                         np.asarray(paths, dtype=object))


def format_rgb_detections(dets: RgbDetections) -> str:
    """F-PointNet-format text for ``dets``."""
    return "".join(
        f"{dets.paths[i]} {RGB_DETECTION_IDS[str(dets.classes[i])]} {format_float(dets.scores[i])} "
        + " ".join(format_float(v) for v in dets.boxes[i]) + "\n"
        for i in range(len(dets))
    )


def write_rgb_detections(path: PathLike, dets: RgbDetections) -> None:
    write_text_atomic(path, format_rgb_detections(dets))


def read_id_list(path: PathLike) -> list[str]:
    """Read an ImageSets split file: one frame id a line (kept as text, e.g. ``000001``)."""
    path = _require_file(path)
    ids = [line.strip() for line in path.read_text().splitlines() if line.strip()]
    for i, s in enumerate(ids, 1):
        if not s.isdigit():
            raise DataError(f"line {i}: {s!r} is not a frame id", path)
    return ids
