"""The file side of the odometry evaluator: KITTI and TUM pose files in, :mod:`pipeline.eval.odometry` results out.

Formats (``fmt``):

- ``kitti``: 12 numbers a line (row i is frame i), or 13 with a leading frame index (frames may be skipped);
  checked by :func:`pipeline.kitti.files.read_poses`, then read with evo's KITTI reader. A KITTI file has no
  timestamps; given the sequence's ``times.txt`` (``times``), frame i gets line i's time.
- ``tum``: ``timestamp tx ty tz qx qy qz qw`` a line (evo's ``tum`` format), checked by
  :func:`pipeline.kitti.files.read_tum_poses` (8 columns, finite, timestamps strictly increasing), then read with
  evo's :func:`~evo.tools.file_interface.read_tum_trajectory_file`.

Pairing with the ground truth: a KITTI estimate by frame (row or frame index); a TUM estimate by timestamp with
evo's association (:func:`pipeline.eval.odometry.associate_by_time`; ``max_diff_s`` and ``offset_s`` are
``evo_ape``'s ``--t_max_diff`` and ``--t_offset``), so its ground truth needs timestamps: a TUM ground truth, or
a KITTI one with its ``times.txt``.

Folders (:func:`evaluate_odometry_dirs`), as the KITTI devkit: every ground-truth file ``XX.txt`` (``XX.tum``
too for a TUM ground truth) is a sequence; its estimate is the file of the same name in the results folder
(``XX.tum`` or ``XX.txt`` for TUM estimates). A sequence without an estimate is reported as missing, not an
error; the average is the devkit's, over all segments of all scored sequences.

Every problem with a file is a :class:`~pipeline.errors.DataError` naming it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np
from evo.core.trajectory import PosePath3D, PoseTrajectory3D

from pipeline.errors import DataError
from pipeline.eval.odometry import (
    OdometryResult,
    SequenceSetResult,
    associate_by_time,
    evaluate_and_align,
    pool_sequences,
)
from pipeline.fsutil import list_files

PathLike = os.PathLike | str
FORMATS = ("kitti", "tum")
MAX_DIFF_S = 0.01
"""evo's default ``--t_max_diff`` [s]."""


def _check_format(fmt: str) -> str:
    if fmt not in FORMATS:
        raise ValueError(f"pose file format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    return fmt


def read_trajectory(path: PathLike, fmt: str = "kitti",
                    times_s: Optional[np.ndarray] = None) -> tuple[PosePath3D, Optional[np.ndarray]]:
    """Read a pose file as an evo trajectory.

    Args:
        path: the pose file.
        fmt: ``kitti`` or ``tum`` (see the module doc).
        times_s: for a KITTI file, the sequence's timestamps [s] indexed by frame (``times.txt``); the result is
            then a :class:`~evo.core.trajectory.PoseTrajectory3D` (frame i at ``times_s[i]``).

    Returns:
        The trajectory (``PoseTrajectory3D`` for TUM files and timed KITTI files, else ``PosePath3D``) and the
        frame indices of a 13-column KITTI file (None otherwise).

    A 12-column KITTI file that passed the project's check but that evo refuses (trailing spaces, say) and a TUM
    file likewise are built from the checked values.
    """
    from evo.tools import file_interface

    from pipeline.kitti.files import read_poses, read_tum_poses

    path = Path(path)
    name = path.name
    if _check_format(fmt) == "tum":
        tf = read_tum_poses(path)
        try:
            traj = file_interface.read_tum_trajectory_file(os.fspath(path))
        except file_interface.FileInterfaceException:
            traj = PoseTrajectory3D(poses_se3=list(tf.poses), timestamps=tf.times_s, name=name)
        return traj, None
    pf = read_poses(path)
    with open(path) as fh:
        width = next((len(line.split()) for line in fh if line.strip()), 0)
    ids = None if width == 12 else pf.frame_ids
    poses = pf.poses
    if width == 12:
        try:
            poses = np.asarray(file_interface.read_kitti_poses_file(os.fspath(path)).poses_se3)
        except file_interface.FileInterfaceException:
            pass
    if times_s is None:
        return PosePath3D(poses_se3=list(poses), name=name), ids
    times_s = np.asarray(times_s, dtype=np.float64)
    if pf.frame_ids[-1] >= times_s.size:
        raise DataError(f"frame {int(pf.frame_ids[-1])} has no timestamp: times.txt has {times_s.size} lines", path)
    return PoseTrajectory3D(poses_se3=list(poses), timestamps=times_s[pf.frame_ids], name=name), ids


def _read_gt(gt_path: Path, gt_fmt: str, times_path: Optional[Path]) -> PosePath3D:
    from pipeline.kitti.files import read_times

    times = None
    if times_path is not None:
        if gt_fmt != "kitti":
            raise DataError("times.txt gives a KITTI ground truth its timestamps; this ground truth is TUM",
                            times_path)
        times = read_times(times_path)
    traj, ids = read_trajectory(gt_path, gt_fmt, times)
    if ids is not None and not np.array_equal(ids, np.arange(ids.size)):
        raise DataError("ground-truth poses must cover every frame 0..N-1", gt_path)
    if times is not None and times.size != traj.num_poses:
        raise DataError(f"times.txt has {times.size} lines for {traj.num_poses} ground-truth poses ({gt_path})",
                        times_path)
    return traj


def evaluate_odometry_files(gt_path: PathLike, est_path: PathLike, align: str = "none", fmt: str = "kitti",
                            gt_fmt: Optional[str] = None, times_path: Optional[PathLike] = None,
                            max_diff_s: float = MAX_DIFF_S,
                            offset_s: float = 0.0) -> tuple[OdometryResult, PosePath3D, PosePath3D]:
    """Evaluate pose file ``est_path`` against ``gt_path`` with the devkit's t_rel / r_rel and evo's APE.

    Args:
        gt_path, est_path: ground-truth and estimated pose files.
        align: ``none``, ``se3`` or ``sim3`` (see :func:`pipeline.eval.odometry.evaluate_odometry`).
        fmt: the estimate's format, ``kitti`` or ``tum``.
        gt_fmt: the ground truth's format (default: ``kitti`` when ``times_path`` is given, else ``fmt``).
        times_path: the sequence's ``times.txt``, the timestamps of a KITTI ground truth (needed to pair a TUM
            estimate with it).
        max_diff_s, offset_s: evo's association of a TUM estimate (``--t_max_diff``, ``--t_offset``) [s].

    Returns:
        The result, the ground truth and the aligned estimate (at the estimated frames; for plots).
    """
    fmt = _check_format(fmt)
    gt_fmt = _check_format(gt_fmt or ("kitti" if times_path is not None else fmt))
    gt_path, est_path = Path(gt_path), Path(est_path)
    try:
        traj_gt = _read_gt(gt_path, gt_fmt, None if times_path is None else Path(times_path))
    except DataError as e:
        if gt_fmt == "tum" and times_path is None and "columns, expected 8" in e.message:
            raise DataError(e.message + " (the ground truth was read as TUM; a KITTI ground truth for a TUM "
                            "estimate needs its times.txt: --times)", e.path) from None
        raise
    traj_est, est_ids = read_trajectory(est_path, fmt)
    try:
        if fmt == "tum":
            if not isinstance(traj_gt, PoseTrajectory3D):
                raise DataError("a TUM estimate is paired with the ground truth by timestamp: give the sequence's "
                                "times.txt (--times) or a TUM ground truth (--gt-format tum)")
            traj_est, est_ids = associate_by_time(traj_gt, traj_est, max_diff_s, offset_s)
        result, _, aligned = evaluate_and_align(traj_gt, traj_est, align, est_ids)
    except DataError as e:
        raise DataError(e.message, est_path) from None
    return result, traj_gt, aligned


# ----------------------------------------------------------------------------------------- folders
@dataclass(frozen=True)
class SequenceFiles:
    """One ground-truth sequence of a folder evaluation and its estimate (None: missing)."""

    name: str
    gt: Path
    est: Optional[Path]
    times: Optional[Path]


def _times_file(times_dir: Path, name: str) -> Path:
    """``times_dir/XX/times.txt`` (KITTI's ``sequences/`` folder) or ``times_dir/XX.txt``."""
    for p in (times_dir / name / "times.txt", times_dir / f"{name}.txt"):
        if p.is_file():
            return p
    raise DataError(f"no times.txt for sequence {name} (looked for {name}/times.txt and {name}.txt)", times_dir)


def sequence_files(gt_dir: PathLike, est_dir: PathLike, fmt: str = "kitti", gt_fmt: Optional[str] = None,
                   times_dir: Optional[PathLike] = None) -> list[SequenceFiles]:
    """Pair the ground-truth files of ``gt_dir`` with the estimates of ``est_dir`` by name (see the module doc)."""
    fmt = _check_format(fmt)
    gt_fmt = _check_format(gt_fmt or ("kitti" if times_dir is not None else fmt))
    gt_dir, est_dir = Path(gt_dir), Path(est_dir)
    for d, what in ((gt_dir, "ground-truth"), (est_dir, "results")):
        if not d.is_dir():
            raise DataError(f"{what} folder not found", d)
    if times_dir is not None and not Path(times_dir).is_dir():
        raise DataError("times folder not found", times_dir)
    gt_suffixes = (".txt",) if gt_fmt == "kitti" else (".txt", ".tum")
    est_suffixes = (".txt",) if fmt == "kitti" else (".tum", ".txt")
    gts: dict[str, Path] = {}
    for p in list_files(gt_dir):
        if p.suffix in gt_suffixes:
            if p.stem in gts:
                raise DataError(f"two ground-truth files for sequence {p.stem}: {gts[p.stem].name}, {p.name}", gt_dir)
            gts[p.stem] = p
    if not gts:
        raise DataError(f"no ground-truth pose files ({', '.join('*' + s for s in gt_suffixes)})", gt_dir)
    out = []
    for name in sorted(gts):
        est = next((est_dir / f"{name}{s}" for s in est_suffixes if (est_dir / f"{name}{s}").is_file()), None)
        times = _times_file(Path(times_dir), name) if times_dir is not None and est is not None else None
        out.append(SequenceFiles(name, gts[name], est, times))
    return out


def evaluate_odometry_dirs(gt_dir: PathLike, est_dir: PathLike, align: str = "none", fmt: str = "kitti",
                           gt_fmt: Optional[str] = None, times_dir: Optional[PathLike] = None,
                           max_diff_s: float = MAX_DIFF_S, offset_s: float = 0.0
                           ) -> tuple[SequenceSetResult, dict[str, tuple[PosePath3D, PosePath3D]]]:
    """Every sequence of a results folder (see the module doc): the per-sequence results, the missing sequences
    and the devkit's pooled average; also each scored sequence's ground truth and aligned estimate (for plots).

    ``times_dir`` holds the KITTI ground truths' timestamps (``XX/times.txt`` or ``XX.txt``), needed for TUM
    estimates against KITTI ground truth; the other arguments are :func:`evaluate_odometry_files`'s.
    """
    results: dict[str, OdometryResult] = {}
    trajs: dict[str, tuple[PosePath3D, PosePath3D]] = {}
    missing = []
    for s in sequence_files(gt_dir, est_dir, fmt, gt_fmt, times_dir):
        if s.est is None:
            missing.append(s.name)
            continue
        res, traj_gt, aligned = evaluate_odometry_files(s.gt, s.est, align, fmt, gt_fmt, s.times, max_diff_s,
                                                        offset_s)
        results[s.name] = res
        trajs[s.name] = (traj_gt, aligned)
    return pool_sequences(results, missing), trajs


__all__ = ["FORMATS", "MAX_DIFF_S", "read_trajectory", "evaluate_odometry_files", "SequenceFiles",
           "sequence_files", "evaluate_odometry_dirs"]
