"""Run ORB-SLAM3 (``pyorbslam3``) on a KITTI sequence, one child process per run.

ORB-SLAM3 can end the process it runs in: a bad settings key or vocabulary calls ``exit(-1)``, some states
segfault. :func:`run_orbslam` therefore starts ``python -m slam.worker`` (see :mod:`slam.worker`) for each
run, sends its stdout and stderr (ORB-SLAM prints a lot) to ``<run_dir>/orbslam.log`` and reads back what
the child wrote. A run that crashes, times out, never initialises or is lost for more than
``max_lost_frac`` of the frames is returned as a *failed* :class:`SlamRun` (with the reason), not raised; only
bad input raises :class:`DataError`: missing files and image sizes that do not fit the settings before any
child starts, a file the child cannot decode when the child reports it.

Per frame the run keeps the tracking state, ``ok`` (state == OK: ``pose_valid`` is also true while
RECENTLY_LOST, when the pose is only predicted), the number of tracked map points and the track time. A frame
counts as *tracked* when it is OK with at least one tracked map point: given depth maps without a single
valid pixel, ORB-SLAM3's RGB-D start still reports OK on a map of 0 points, then is lost on the next frame,
resets, and so on. The
trajectory is ORB-SLAM's own final estimate after shutdown (``SaveTrajectoryEuRoC``: loop closures and bundle
adjustment included, frames of the largest map, lost frames left out), matched to frames by timestamp.

Frames: ORB-SLAM tracks camera 2 (the left colour camera) and its world frame is camera 2 at the first
keyframe. KITTI's ground truth is the pose of camera 0 in camera 0's frame at frame 0. With
``T_c2_c0 = calib.T_cam_rect(2)`` (rectified camera 0 -> camera 2, a translation by the camera-2 offset t,
``x_c2 = x_c0 + t``), the rig being rigid, the camera-0 pose in the camera-0 world is::

    T_W0_c0(k) = T_W0_W2 . T_W2_c2(k) . T_c2_c0,   with  T_W0_W2 = T_c0_c2 = inv(T_c2_c0)
    P0(k)      = inv(T) . P2(k) . T                (P2 conjugated by T = T_cam_rect(2))

i.e. the rotation is unchanged and the position becomes ``p0 = p2 + (R2 - I) t``. The world is camera 0 at
the map's first keyframe (frame 0 when ORB-SLAM initialises on the first frame; monocular starts later).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from pipeline.errors import DataError
from pipeline.fsutil import write_text_atomic
from pipeline.kitti.calib import Calib
from pipeline.kitti.files import read_png_info, read_times, write_poses
from slam import worker

PathLike = os.PathLike | str

STATE_NOT_RUN = -9
"""State recorded for frames the child never reached (it crashed or timed out before)."""
STATE_OK = 2
"""``pyorbslam3.TrackingState.OK``."""


class Mode(str, Enum):
    """ORB-SLAM sensor mode."""

    MONOCULAR = "mono"
    STEREO = "stereo"
    RGBD = "rgbd"


# ----------------------------------------------------------------------------------------- frames
@dataclass(frozen=True)
class SlamFrames:
    """The input of one run: per frame a timestamp, the camera-2 image and, by mode, a second file.

    Attributes:
        times_s: (N,) float64 timestamps [s], increasing.
        images: N camera-2 (left colour) image files.
        second: N camera-3 images (stereo) or camera-2 depth PNGs (RGB-D); None for monocular.
        frame_ids: (N,) int64 frame indices (0..N-1 unless a subset was taken).
    """

    times_s: np.ndarray
    images: tuple[Path, ...]
    second: Optional[tuple[Path, ...]] = None
    frame_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def __post_init__(self) -> None:
        n = len(self.images)
        if self.times_s.shape != (n,):
            raise ValueError(f"{n} images but {self.times_s.shape[0]} timestamps")
        if self.second is not None and len(self.second) != n:
            raise ValueError(f"{n} images but {len(self.second)} second-stream files")
        if self.frame_ids.shape[0] == 0 and n:
            object.__setattr__(self, "frame_ids", np.arange(n, dtype=np.int64))
        if self.frame_ids.shape != (n,):
            raise ValueError(f"{n} images but {self.frame_ids.shape[0]} frame ids")
        if n > 1 and not np.all(np.diff(self.times_s) > 0):  # a user's times.txt: DataError
            raise DataError("timestamps must increase from frame to frame")

    def __len__(self) -> int:
        return len(self.images)

    def head(self, n: int) -> "SlamFrames":
        """The first ``n`` frames."""
        return SlamFrames(self.times_s[:n], self.images[:n], None if self.second is None else self.second[:n],
                          self.frame_ids[:n])


def sequence_frames(seq_dir: PathLike, mode: Mode | str, depth_dir: Optional[PathLike] = None,
                    frames: Optional[Sequence[int]] = None) -> SlamFrames:
    """The frames of an odometry sequence folder (``image_2``, ``image_3``, ``times.txt``) for ``mode``.

    Args:
        seq_dir: ``sequences/XX`` (or an RGB-D export of :mod:`slam.sequence`, which has the same files).
        mode: which second stream is needed.
        depth_dir: folder of camera-2 depth PNGs ``NNNNNN.png`` (RGB-D; default ``<seq_dir>/depth_2``).
        frames: frame indices to take (default: every line of ``times.txt``).
    """
    mode = Mode(mode)
    seq_dir = Path(seq_dir)
    if not seq_dir.is_dir():
        raise DataError("sequence folder not found", seq_dir)
    times_path = seq_dir / "times.txt"
    if not times_path.is_file():
        raise DataError("sequence has no times.txt", times_path)
    times = read_times(times_path)
    ids = np.arange(times.shape[0]) if frames is None else np.asarray(frames, dtype=np.int64)
    if ids.size and (ids.min() < 0 or ids.max() >= times.shape[0]):
        raise DataError(f"frame indices beyond times.txt ({times.shape[0]} frames)", times_path)
    images = tuple(seq_dir / "image_2" / f"{i:06d}.png" for i in ids)
    second: Optional[tuple[Path, ...]] = None
    if mode == Mode.STEREO:
        second = tuple(seq_dir / "image_3" / f"{i:06d}.png" for i in ids)
    elif mode == Mode.RGBD:
        d = Path(depth_dir) if depth_dir is not None else seq_dir / "depth_2"
        second = tuple(d / f"{i:06d}.png" for i in ids)
    try:
        return SlamFrames(times[ids], images, second, ids.astype(np.int64))
    except DataError as e:
        raise DataError(e.message, times_path) from None


def check_frames(frames: SlamFrames, width: int, height: int) -> None:
    """Raise :class:`DataError` naming the missing files, or an image whose size is not width x height.

    ORB-SLAM does not check image sizes against its settings (a wrong size silently tracks garbage), so the
    first file of each stream is checked here.
    """
    streams = [("image", frames.images)] + ([("second", frames.second)] if frames.second is not None else [])
    for _, files in streams:
        missing = [p for p in files if not p.is_file()]
        if missing:
            names = ", ".join(p.name for p in missing[:5]) + (", ..." if len(missing) > 5 else "")
            raise DataError(f"{len(missing)} of {len(files)} frames missing ({names})", missing[0].parent)
        if files:
            info = read_png_info(files[0])
            if (info.width, info.height) != (width, height):
                raise DataError(f"image is {info.width}x{info.height}, the ORB-SLAM settings say "
                                f"{width}x{height}", files[0])


# ----------------------------------------------------------------------------------------- pose maths
def cam2_to_cam0(poses_cam2: np.ndarray, calib: Calib) -> np.ndarray:
    """Camera-2 poses in camera 2's world -> camera-0 poses in camera 0's world (see the module doc).

    Args:
        poses_cam2: (N, 4, 4) poses ``T_W2_c2``.
        calib: the sequence's calibration (camera-2 offset from P2).

    Returns:
        (N, 4, 4) poses ``T_W0_c0 = inv(T) @ P2 @ T`` with ``T = calib.T_cam_rect(2)``.
    """
    p = np.asarray(poses_cam2, dtype=np.float64)
    if p.ndim != 3 or p.shape[1:] != (4, 4):
        raise ValueError(f"poses must be (N, 4, 4), got {p.shape}")
    T = calib.T_cam_rect(2)
    return np.linalg.inv(T) @ p @ T


def quaternion_to_matrix(q_xyzw: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions (x, y, z, w) -> (N, 3, 3) rotation matrices."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=1)


def read_euroc_trajectory(path: PathLike) -> tuple[np.ndarray, np.ndarray]:
    """ORB-SLAM3's ``SaveTrajectoryEuRoC`` file -> times [s] (M,) and camera poses (M, 4, 4)."""
    path = Path(path)
    rows = [line.split() for line in path.read_text().splitlines() if line.strip() and not line.startswith("#")]
    if any(len(r) != 8 for r in rows):
        raise DataError("EuRoC trajectory lines must have 8 numbers (t x y z qx qy qz qw)", path)
    if not rows:
        return np.zeros(0), np.zeros((0, 4, 4))
    arr = np.array(rows, dtype=np.float64)
    poses = np.tile(np.eye(4), (arr.shape[0], 1, 1))
    poses[:, :3, :3] = quaternion_to_matrix(arr[:, 4:8])
    poses[:, :3, 3] = arr[:, 1:4]
    return arr[:, 0] * 1e-9, poses


def match_times(times_s: np.ndarray, query_s: np.ndarray) -> np.ndarray:
    """Index into ``times_s`` of each query time (nearest), -1 where none lies within 1 ms."""
    times_s = np.asarray(times_s, dtype=np.float64)
    if times_s.size == 0:
        return np.full(len(query_s), -1, dtype=np.int64)
    idx = np.clip(np.searchsorted(times_s, query_s), 1, max(times_s.size - 1, 1))
    lo = np.clip(idx - 1, 0, times_s.size - 1)
    hi = np.clip(idx, 0, times_s.size - 1)
    best = np.where(np.abs(times_s[lo] - query_s) <= np.abs(times_s[hi] - query_s), lo, hi)
    return np.where(np.abs(times_s[best] - query_s) <= 1e-3, best, -1).astype(np.int64)


# ----------------------------------------------------------------------------------------- result
@dataclass(frozen=True)
class SlamRun:
    """One ORB-SLAM run.

    Attributes:
        mode: sensor mode.
        failed: True for a crash, time-out, no initialisation or too many lost frames.
        reason: why it failed (None when it did not).
        returncode: the child's exit code (negative: killed by that signal; None: timed out).
        frame_ids: (N,) int64 frame indices of the input.
        states: (N,) int16 tracking state per frame (``pyorbslam3.TrackingState`` values; -9 not reached).
        ok: (N,) bool, state == OK.
        map_points: (N,) int32 tracked map points per frame (0 where not tracking).
        track_time_s: (N,) float64 time of each track call [s] (nan where not reached).
        poses_online: (N, 4, 4) camera-2 pose per frame as tracked (nan where the pose is not valid).
        traj_frames: (M,) int64 frame indices of ORB-SLAM's final trajectory.
        traj_cam2: (M, 4, 4) final camera-2 poses in ORB-SLAM's world (camera 2 at the first keyframe).
        log_path: the child's stdout / stderr.
        wall_s: wall time of the child process [s].
    """

    mode: Mode
    failed: bool
    reason: Optional[str]
    returncode: Optional[int]
    frame_ids: np.ndarray
    states: np.ndarray
    ok: np.ndarray
    map_points: np.ndarray
    track_time_s: np.ndarray
    poses_online: np.ndarray
    traj_frames: np.ndarray
    traj_cam2: np.ndarray
    log_path: Path
    wall_s: float

    @property
    def n_frames(self) -> int:
        return int(self.frame_ids.shape[0])

    @property
    def tracked(self) -> np.ndarray:
        """(N,) bool: state OK with at least one tracked map point."""
        return self.ok & (self.map_points > 0)

    @property
    def tracked_frac(self) -> float:
        """Share of frames tracked (state OK, map points > 0)."""
        return float(self.tracked.mean()) if self.n_frames else 0.0

    @property
    def initialised(self) -> bool:
        """Whether any frame was tracked."""
        return bool(self.tracked.any())

    @property
    def mean_map_points(self) -> float:
        """Mean tracked map points per frame over all frames (0 for frames not tracked), the paper's MP."""
        return float(self.map_points.mean()) if self.n_frames else 0.0

    @property
    def fps(self) -> Optional[float]:
        """Tracking rate [Hz]: 1 / mean track time over the frames processed (None if none was)."""
        t = self.track_time_s[np.isfinite(self.track_time_s)]
        return float(1.0 / t.mean()) if t.size and t.mean() > 0 else None

    def trajectory_cam0(self, calib: Calib, anchor: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray]:
        """Frame ids (M,) and camera-0 poses (M, 4, 4) of the final trajectory, in camera 0's world.

        Args:
            calib: the sequence's calibration.
            anchor: optional (4, 4) ground-truth camera-0 pose of the trajectory's first frame; the poses are
                then expressed in the ground truth's world (its frame 0) instead of the map's first keyframe.
        """
        poses = cam2_to_cam0(self.traj_cam2, calib)
        if anchor is not None and poses.shape[0]:
            anchor = np.asarray(anchor, dtype=np.float64)
            if anchor.shape != (4, 4):
                raise ValueError(f"anchor must be (4, 4), got {anchor.shape}")
            poses = anchor @ np.linalg.inv(poses[0]) @ poses
        return self.traj_frames.copy(), poses

    def write_trajectory(self, path: PathLike, calib: Calib, times_s: np.ndarray,
                         anchor: Optional[np.ndarray] = None) -> "TrajectoryFiles":
        """Write the camera-0 trajectory as two files that evo's CLI reads as they are (see
        :func:`write_trajectory_files`): ``path`` in KITTI's format (12 columns, one row per input frame) and
        ``path`` with suffix ``.tum`` (the frames of the final trajectory only, with their timestamps).

        Args:
            path: the KITTI file, e.g. ``run_0.txt``.
            calib: the sequence's calibration.
            times_s: (F,) the sequence's timestamps [s] indexed by frame index (``times.txt``).
            anchor: as :meth:`trajectory_cam0`.
        """
        ids, poses = self.trajectory_cam0(calib, anchor)
        return write_trajectory_files(path, self.frame_ids, ids, poses, times_s)

    def summary(self) -> dict:
        """Plain numbers of the run (for JSON)."""
        return {"mode": self.mode.value, "failed": self.failed, "reason": self.reason,
                "returncode": self.returncode, "frames": self.n_frames, "tracked_frac": self.tracked_frac,
                "trajectory_frames": int(self.traj_frames.shape[0]), "matched_points": self.mean_map_points,
                "fps": self.fps, "wall_s": self.wall_s, "log": str(self.log_path)}


# ----------------------------------------------------------------------------------------- trajectory files
@dataclass(frozen=True)
class TrajectoryFiles:
    """The two trajectory files of a run (:func:`write_trajectory_files`).

    Attributes:
        kitti: the KITTI pose file (12 columns, one row per input frame).
        tum: the TUM file (``timestamp tx ty tz qx qy qz qw``, the frames of the final trajectory only).
        held_frames: (H,) frame indices whose KITTI row holds another frame's pose (not in the final trajectory).
    """

    kitti: Path
    tum: Path
    held_frames: np.ndarray


def hold_lost_poses(frame_ids: np.ndarray, traj_frames: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray,
                                                                                                np.ndarray]:
    """One pose per input frame from a trajectory that leaves frames out.

    A frame of the trajectory keeps its pose; a frame missing from it (lost, or not in the final map) holds the
    pose of the nearest earlier frame that has one, and frames before the first take the first one's pose (a
    tracker that stood still: the devkit then charges the ground truth's motion over the gap to it).

    Args:
        frame_ids: (N,) increasing frame indices of the input.
        traj_frames: (M,) increasing frame indices of the trajectory, M >= 1, each in ``frame_ids``.
        poses: (M, 4, 4) poses of the trajectory.

    Returns:
        (N, 4, 4) poses and the (N,) bool mask of the frames that hold another frame's pose.
    """
    frame_ids = np.asarray(frame_ids, dtype=np.int64)
    traj_frames = np.asarray(traj_frames, dtype=np.int64)
    poses = np.asarray(poses, dtype=np.float64)
    if poses.shape != (traj_frames.shape[0], 4, 4) or traj_frames.shape[0] == 0:
        raise ValueError(f"need (M, 4, 4) poses for M >= 1 trajectory frames, got {poses.shape} for "
                         f"{traj_frames.shape[0]}")
    if np.any(np.diff(traj_frames) <= 0) or not np.isin(traj_frames, frame_ids).all():
        raise ValueError("trajectory frames must be increasing input frames")
    pos = np.searchsorted(traj_frames, frame_ids, side="right") - 1  # last trajectory frame <= each input frame
    held = (pos < 0) | (traj_frames[np.maximum(pos, 0)] != frame_ids)
    return poses[np.maximum(pos, 0)], held


def write_trajectory_files(path: PathLike, frame_ids: np.ndarray, traj_frames: np.ndarray, poses: np.ndarray,
                           times_s: np.ndarray) -> TrajectoryFiles:
    """Write a run's camera-0 trajectory as ``evo_ape kitti GT path`` and ``evo_ape tum GT.tum path.tum`` read it.

    - ``path`` (KITTI, 12 columns): one row per input frame (``frame_ids``; in ``pipeline run slam`` every frame
      of the sequence, or the first N with ``--max-frames N``, so row i is ground-truth frame i); a frame missing from the trajectory holds the last
      tracked pose (:func:`hold_lost_poses`). It is complete, as the devkit and ``evo_ape kitti`` want, and a
      scorer of it charges the lost frames as a standing tracker.
    - ``path.with_suffix(".tum")`` (TUM): only the trajectory's frames, each at its ``times.txt`` timestamp, so
      evo (and ``pipeline eval odometry --format tum --times times.txt``) associates them with the ground truth;
      its ``#`` header lists the held frames. ``pipeline run slam`` scores this file: no held pose is scored.

    Args:
        path: the KITTI file.
        frame_ids: (N,) increasing frame indices of the input.
        traj_frames: (M,) frame indices of the trajectory (increasing, M >= 1).
        poses: (M, 4, 4) camera-0 poses [m].
        times_s: (F,) timestamps [s] indexed by frame index (F > every frame index).
    """
    from pipeline.kitti.files import write_tum_poses

    path = Path(path)
    times_s = np.asarray(times_s, dtype=np.float64)
    traj_frames = np.asarray(traj_frames, dtype=np.int64)
    if traj_frames.size and traj_frames.max() >= times_s.size:
        raise ValueError(f"frame {int(traj_frames.max())} has no timestamp ({times_s.size} given)")
    filled, held = hold_lost_poses(frame_ids, traj_frames, poses)
    held_ids = np.asarray(frame_ids, dtype=np.int64)[held]
    write_poses(path, filled)
    shown = " ".join(str(int(i)) for i in held_ids[:200]) + (" ..." if held_ids.size > 200 else "")
    header = [f"camera-0 poses of {traj_frames.size} tracked frames of {len(frame_ids)} "
              f"(frames {int(frame_ids[0])}..{int(frame_ids[-1])}); timestamps from times.txt",
              f"{held_ids.size} frames not tracked, holding the last tracked pose in {path.name}"
              + (f": {shown}" if held_ids.size else ""),
              "timestamp tx ty tz qx qy qz qw"]
    tum = path.with_suffix(".tum")
    write_tum_poses(tum, times_s[traj_frames], poses, header)
    return TrajectoryFiles(path, tum, held_ids)


# ----------------------------------------------------------------------------------------- running
def _describe_exit(code: Optional[int], timeout_s: Optional[float]) -> str:
    if code is None:
        return f"timed out after {timeout_s:.0f} s"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"crashed ({name})"
    if code == 255:
        return "ORB-SLAM exited with code 255 (exit(-1): bad settings key or vocabulary; see the log)"
    return f"exited with code {code} (see the log)"


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.setdefault("OMP_NUM_THREADS", "1")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _read_frames_tsv(path: Path, frame_ids: np.ndarray):
    n = frame_ids.shape[0]
    states = np.full(n, STATE_NOT_RUN, dtype=np.int16)
    ok = np.zeros(n, dtype=bool)
    points = np.zeros(n, dtype=np.int32)
    times = np.full(n, np.nan)
    poses = np.full((n, 4, 4), np.nan)
    if path.is_file():
        pos_of = {int(f): i for i, f in enumerate(frame_ids)}
        for line in path.read_text().splitlines()[1:]:
            cols = line.split("\t")
            if len(cols) != 22:
                break  # a line cut short by a crash
            i = pos_of.get(int(cols[0]))
            if i is None:
                continue
            states[i] = int(cols[1])
            ok[i] = cols[2] == "1"
            points[i] = int(cols[4])
            times[i] = float(cols[5])
            poses[i] = np.array(cols[6:], dtype=np.float64).reshape(4, 4)
    return states, ok, points, times, poses


def run_orbslam(mode: Mode | str, frames: SlamFrames, settings_path: PathLike, vocabulary_path: PathLike,
                run_dir: PathLike, width: int, height: int, max_lost_frac: float = 0.2,
                timeout_s: Optional[float] = None, pace: bool = False, depth_map_factor: float = 256.0,
                python: Optional[str] = None) -> SlamRun:
    """Run ORB-SLAM3 once in a child process and return the (possibly failed) run.

    Args:
        mode: ``mono``, ``stereo`` or ``rgbd``.
        frames: the input (see :func:`sequence_frames`).
        settings_path: ORB-SLAM3 settings file (:mod:`slam.settings`).
        vocabulary_path: DBoW2 text vocabulary (:mod:`slam.vocabulary`).
        run_dir: folder for the job, the child's output and ``orbslam.log``.
        width, height: image size the settings were written for (checked against the files).
        max_lost_frac: the run fails when more than this share of frames is not tracked (state OK with
            tracked map points) or missing from the final trajectory.
        timeout_s: kill the child after this many seconds (a failed run); None: no limit.
        pace: wait out each frame period as ORB-SLAM's KITTI examples do (real-time rate).
        depth_map_factor: depth PNG metres are multiplied by this before ORB-SLAM divides by
            ``RGBD.DepthMapFactor`` (keep the two equal).
        python: interpreter for the child (default: this one).

    Returns:
        The run; ``failed`` and ``reason`` say whether it counts.
    """
    mode = Mode(mode)
    if not 0.0 <= max_lost_frac <= 1.0:
        raise ValueError(f"max_lost_frac must be in [0, 1], got {max_lost_frac}")
    for p, what in ((settings_path, "ORB-SLAM settings"), (vocabulary_path, "vocabulary")):
        if not Path(p).is_file():
            raise DataError(f"{what} file not found", p)
    if len(frames) == 0:
        raise DataError("no frames to track")
    if (mode == Mode.MONOCULAR) != (frames.second is None):
        raise ValueError(f"mode {mode.value} needs {'no' if mode == Mode.MONOCULAR else 'a'} second stream")
    check_frames(frames, width, height)

    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    for name in (worker.FRAMES_FILE, worker.TRAJECTORY_FILE, worker.DONE_FILE, worker.ERROR_FILE):
        (run_dir / name).unlink(missing_ok=True)
    job = {
        "mode": mode.value, "vocabulary": str(Path(vocabulary_path).resolve()),
        "settings": str(Path(settings_path).resolve()), "out_dir": str(run_dir.resolve()),
        "width": int(width), "height": int(height), "depth_map_factor": float(depth_map_factor), "pace": pace,
        "frames": [[int(f), float(t), str(Path(img).resolve()), None if frames.second is None
                    else str(Path(frames.second[i]).resolve())]
                   for i, (f, t, img) in enumerate(zip(frames.frame_ids, frames.times_s, frames.images))],
    }
    job_path = run_dir / "job.json"
    write_text_atomic(job_path, json.dumps(job) + "\n")
    log_path = run_dir / "orbslam.log"

    t0 = time.perf_counter()
    with open(log_path, "wb") as log:
        proc = subprocess.Popen([python or sys.executable, "-m", "slam.worker", str(job_path.resolve())], stdout=log,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=_child_env(),
                                cwd=str(run_dir))
        try:
            code: Optional[int] = proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            code = None
    wall = time.perf_counter() - t0
    if code == 2 and (run_dir / worker.ERROR_FILE).is_file():
        err = json.loads((run_dir / worker.ERROR_FILE).read_text())
        raise DataError(err["message"], err["path"])

    states, ok, points, times, poses = _read_frames_tsv(run_dir / worker.FRAMES_FILE, frames.frame_ids)
    traj_frames = np.zeros(0, dtype=np.int64)
    traj = np.zeros((0, 4, 4))
    done = code == 0 and (run_dir / worker.DONE_FILE).is_file()
    if done and (run_dir / worker.TRAJECTORY_FILE).is_file():
        t_traj, p_traj = read_euroc_trajectory(run_dir / worker.TRAJECTORY_FILE)
        idx = match_times(frames.times_s, t_traj)
        keep = idx >= 0
        traj_frames, traj = frames.frame_ids[idx[keep]], p_traj[keep]

    n = len(frames)
    tracked = ok & (points > 0)
    in_traj = np.isin(frames.frame_ids, traj_frames)
    lost = 1.0 - float((tracked & in_traj).mean())
    reason: Optional[str] = None
    if not done:
        reason = _describe_exit(code, timeout_s)
    elif not tracked.any():
        reason = "never initialised"
    elif traj_frames.shape[0] == 0:
        reason = "no trajectory saved"
    elif lost > max_lost_frac:
        reason = (f"lost {lost:.1%} of {n} frames (tracked {tracked.mean():.1%}, in the final trajectory "
                  f"{in_traj.mean():.1%}; limit {max_lost_frac:.1%})")
    return SlamRun(mode=mode, failed=reason is not None, reason=reason, returncode=code,
                   frame_ids=frames.frame_ids.copy(), states=states, ok=ok, map_points=points,
                   track_time_s=times, poses_online=poses, traj_frames=traj_frames, traj_cam2=traj,
                   log_path=log_path, wall_s=wall)


def run_many(mode: Mode | str, frames: SlamFrames, settings_path: PathLike, vocabulary_path: PathLike,
             out_dir: PathLike, runs: int, calib: Optional[Calib] = None,
             anchor_poses: Optional[np.ndarray] = None, seq_times_s: Optional[np.ndarray] = None,
             **kwargs) -> list[SlamRun]:
    """``runs`` independent runs (ORB-SLAM is not deterministic); each in ``<out_dir>/run_<k>/``.

    With ``calib``, each successful run's camera-0 trajectory is also written as ``<out_dir>/run_<k>.txt``
    (KITTI, 12 columns, one row per frame, lost frames holding the last tracked pose) and ``<out_dir>/run_<k>.tum``
    (TUM, the tracked frames at their timestamps; see :func:`write_trajectory_files`), anchored to
    ``anchor_poses[first frame]`` when ground-truth poses (N, 4, 4) are given. ``seq_times_s`` are the TUM file's
    timestamps indexed by frame index (the sequence's ``times.txt``; default: the times the frames were fed with,
    which differ when pacing slows the feed).
    """
    out: list[SlamRun] = []
    out_dir = Path(out_dir)
    if seq_times_s is None and len(frames):
        seq_times_s = np.full(int(frames.frame_ids.max()) + 1, np.nan)
        seq_times_s[frames.frame_ids] = frames.times_s
    for k in range(runs):
        run = run_orbslam(mode, frames, settings_path, vocabulary_path, out_dir / f"run_{k}", **kwargs)
        if calib is not None and not run.failed:
            anchor = None
            if anchor_poses is not None:
                anchor = np.asarray(anchor_poses)[int(run.traj_frames[0])]
            run.write_trajectory(out_dir / f"run_{k}.txt", calib, seq_times_s, anchor)
        out.append(run)
    return out


def failure_count(runs: Sequence[SlamRun]) -> int:
    return sum(1 for r in runs if r.failed)
