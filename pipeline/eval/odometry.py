"""KITTI odometry errors (the devkit's evaluate_odometry) on evo trajectories, plus evo's APE.

Devkit rules (REFERENCE section 5): segments start every 10 frames of the ground truth; for each nominal
length 100, 200, .., 800 m, a segment ends at the first frame whose ground-truth path length exceeds the
start's by more than the length. Error pose ``E = inv(inv(Pe_f) Pe_l) (inv(Pg_f) Pg_l)``;
``t_err = |t_E| / length``, ``r_err = acos(clamp((tr R_E - 1) / 2, -1, 1)) / length``. t_rel and r_rel are
means over ALL segments of all lengths pooled, reported in % and deg per 100 m.

As in the devkit, path lengths are accumulated in float32 (this decides which frame ends a segment) and the
per-segment errors are taken from the error pose in float32 (the relative poses themselves are float64); the
means over segments are float64. Poses are 4 x 4 camera-0 poses in the first camera frame (KITTI ``poses/XX.txt``).

evo does not compute this metric (its RPE pairs, steps and normalises differently); this module computes it on
evo's :class:`~evo.core.trajectory.PosePath3D`, aligns with evo's Umeyama (``PosePath3D.align``) and takes the
absolute trajectory error from evo's :class:`~evo.core.metrics.APE`. Timestamped trajectories (TUM files) are
paired with the ground truth by evo's own association (:func:`evo.core.sync.associate_trajectories`, nearest
time within ``max_diff`` after ``offset``, as ``evo_ape``), see :func:`associate_by_time`. Several sequences are
pooled as the devkit pools them (:func:`pool_sequences`): over all segments of all sequences.

The module is pure: arrays and evo types in, results out; the files are read by
:mod:`pipeline.eval.odometry_files`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Mapping, Optional, Sequence

import numpy as np
from evo.core import metrics, sync
from evo.core.geometry import GeometryException
from evo.core.trajectory import PosePath3D, PoseTrajectory3D

from pipeline.errors import DataError

LENGTHS_M = (100, 200, 300, 400, 500, 600, 700, 800)
STEP_FRAMES = 10
ALIGNMENTS = ("none", "se3", "sim3")


@dataclass(frozen=True)
class SegmentErrors:
    """Errors of every evaluated segment (S segments).

    Attributes:
        first_frame: (S,) ground-truth frame index where the segment starts.
        last_frame: (S,) ground-truth frame index where it ends.
        length_m: (S,) nominal length [m].
        t_err: (S,) translation error per metre (fraction; x100 for %).
        r_err: (S,) rotation error per metre [rad/m].
    """

    first_frame: np.ndarray
    last_frame: np.ndarray
    length_m: np.ndarray
    t_err: np.ndarray
    r_err: np.ndarray

    def __len__(self) -> int:
        return int(self.t_err.size)


@dataclass(frozen=True)
class LengthErrors:
    """Mean errors of the segments of one nominal length (NaN when there are none)."""

    t_rel_pct: float
    r_rel_deg_per_100m: float
    segments: int


@dataclass(frozen=True)
class OdometryResult:
    """Result of :func:`evaluate_odometry`.

    Attributes:
        t_rel_pct: mean translation error over all segments [%].
        r_rel_deg_per_100m: mean rotation error over all segments [deg / 100 m].
        ape_rmse_m: evo's APE (translation part) RMSE after the alignment [m].
        per_length: nominal length [m] -> :class:`LengthErrors`.
        segments: every segment's errors.
        align: the alignment applied to the estimate (none, se3, sim3).
        scale: the Sim(3) scale applied (1 unless ``align == "sim3"``).
        poses: number of estimated poses scored.
    """

    t_rel_pct: float
    r_rel_deg_per_100m: float
    ape_rmse_m: float
    per_length: dict
    segments: SegmentErrors
    align: str
    scale: float
    poses: int

    def as_report(self) -> dict:
        """JSON layout of ``pipeline eval odometry`` (non-finite values become None)."""
        def f(x):
            return float(x) if np.isfinite(x) else None
        return {
            "t_rel_pct": f(self.t_rel_pct), "r_rel_deg_per_100m": f(self.r_rel_deg_per_100m),
            "ape_rmse_m": f(self.ape_rmse_m),
            "per_length": {str(k): {"t_rel_pct": f(v.t_rel_pct), "r_rel_deg_per_100m": f(v.r_rel_deg_per_100m),
                                    "segments": int(v.segments)} for k, v in self.per_length.items()},
        }


# A wrong array shape or argument is a caller's error (ValueError); what a user's pose files can hold (non-finite
# values, pose counts or frame indices that do not fit the ground truth, too few poses) is a DataError, which
# pipeline.eval.odometry_files ties to the estimate's file.
def _check_poses(poses: np.ndarray, name: str) -> np.ndarray:
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise ValueError(f"{name} must be (N, 4, 4) poses, got {poses.shape}")
    if not np.isfinite(poses).all():
        raise DataError(f"{name} hold non-finite values")
    return poses


def trajectory_distances(positions_m: np.ndarray) -> np.ndarray:
    """Cumulative path length [m] at each frame, accumulated in float32 exactly as the devkit does."""
    p = np.asarray(positions_m, dtype=np.float64)
    step = (p[:-1] - p[1:]).astype(np.float32)
    sq = (step[:, 0] * step[:, 0] + step[:, 1] * step[:, 1]) + step[:, 2] * step[:, 2]
    d = np.zeros(p.shape[0], dtype=np.float32)
    if p.shape[0] > 1:
        d[1:] = np.add.accumulate(np.sqrt(sq, dtype=np.float32), dtype=np.float32)
    return d


def segment_errors(poses_gt: np.ndarray, poses_est: np.ndarray, est_frames: Optional[np.ndarray] = None,
                   lengths_m=LENGTHS_M, step: int = STEP_FRAMES) -> SegmentErrors:
    """The devkit's per-segment errors.

    Args:
        poses_gt: (N, 4, 4) ground-truth poses, one per frame.
        poses_est: (M, 4, 4) estimated poses; M == N unless ``est_frames`` is given.
        est_frames: (M,) increasing ground-truth frame index of each estimated pose (for estimates that skip
            frames); a segment is scored only when the estimate has both its first and last frame.
        lengths_m: nominal segment lengths [m].
        step: frames between segment starts.
    """
    gt = _check_poses(poses_gt, "ground-truth poses")
    est = _check_poses(poses_est, "estimated poses")
    n = gt.shape[0]
    if est_frames is None:
        if est.shape[0] != n:
            raise ValueError(f"{est.shape[0]} estimated poses for {n} ground-truth poses")
        lookup = np.arange(n)
    else:
        est_frames = np.asarray(est_frames, dtype=np.int64)
        if est_frames.shape != (est.shape[0],):
            raise ValueError(f"est_frames must be ({est.shape[0]},), got {est_frames.shape}")
        if est_frames.size and (est_frames.min() < 0 or est_frames.max() >= n or np.any(np.diff(est_frames) <= 0)):
            raise ValueError(f"estimated frame indices must be increasing and within 0..{n - 1}")
        lookup = np.full(n, -1, np.int64)
        lookup[est_frames] = np.arange(est_frames.size)
    dist = trajectory_distances(gt[:, :3, 3])
    first = np.arange(0, n, step)
    lengths = np.asarray(lengths_m, dtype=np.float64)
    f = np.repeat(first, lengths.size)
    ln = np.tile(lengths, first.size)
    limit = dist[f] + ln.astype(np.float32)  # float32, as the devkit
    last = np.searchsorted(dist, limit, side="right")  # first frame with dist > limit
    keep = (last < n) & (lookup[f] >= 0) & (lookup[np.minimum(last, n - 1)] >= 0)
    f, last, ln = f[keep], last[keep], ln[keep]
    inv = np.linalg.inv
    d_gt = inv(gt[f]) @ gt[last]
    d_est = inv(est[lookup[f]]) @ est[lookup[last]]
    err = inv(d_est) @ d_gt
    t_err, r_err = _devkit_errors(err, ln)
    return SegmentErrors(f, last, ln, t_err, r_err)


def _devkit_errors(err: np.ndarray, length_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-metre translation and rotation errors of (S, 4, 4) error poses, in the devkit's float32 arithmetic
    (it casts the double error pose to float; near zero, acos in float32 is coarse, and this is what it reports)."""
    f32 = np.float32
    e = err.astype(f32)
    dx, dy, dz = e[:, 0, 3], e[:, 1, 3], e[:, 2, 3]
    t = np.sqrt(dx * dx + dy * dy + dz * dz, dtype=f32)
    tr = (e[:, 0, 0] + e[:, 1, 1]) + e[:, 2, 2]  # float sum; then 0.5 * (tr - 1.0) in double, stored as float
    d = (0.5 * (tr.astype(np.float64) - 1.0)).astype(f32)
    r = np.arccos(np.clip(d, f32(-1.0), f32(1.0)), dtype=f32)
    ln = length_m.astype(f32)
    return (t / ln).astype(np.float64), (r / ln).astype(np.float64)


def _to_array(traj: PosePath3D) -> np.ndarray:
    return np.asarray(traj.poses_se3, dtype=np.float64).reshape(-1, 4, 4)


def align_trajectory(traj_est: PosePath3D, traj_ref: PosePath3D, align: str) -> tuple[PosePath3D, float]:
    """A copy of ``traj_est`` aligned to ``traj_ref`` (same number of poses) with evo's Umeyama alignment:
    ``none``, ``se3`` (rotation + translation) or ``sim3`` (+ scale). Returns the copy and the scale."""
    if align not in ALIGNMENTS:
        raise ValueError(f"alignment must be one of {', '.join(ALIGNMENTS)}, got {align!r}")
    out = copy.deepcopy(traj_est)
    if align == "none":
        return out, 1.0
    if traj_est.num_poses != traj_ref.num_poses:
        raise ValueError(f"cannot align {traj_est.num_poses} poses to {traj_ref.num_poses}")
    if traj_est.num_poses < 3:
        raise DataError("alignment needs at least 3 poses")
    try:
        _, _, s = out.align(traj_ref, correct_scale=(align == "sim3"))
    except GeometryException as e:
        raise DataError(f"{align} alignment is not possible: {e}") from None
    return out, float(s)


def ape_rmse(traj_ref: PosePath3D, traj_est: PosePath3D) -> float:
    """evo's APE (translation part) RMSE [m] of two trajectories with the same number of poses."""
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((traj_ref, traj_est))
    return float(ape.get_statistic(metrics.StatisticsType.rmse))


def evaluate_odometry(traj_gt: PosePath3D, traj_est: PosePath3D, align: str = "none",
                      est_frames: Optional[np.ndarray] = None) -> OdometryResult:
    """Devkit t_rel / r_rel, per-length errors and evo APE of an estimated trajectory.

    Args:
        traj_gt: ground truth, one pose per frame.
        traj_est: estimate; one pose per ground-truth frame, or one per entry of ``est_frames``.
        align: ``none`` (the devkit's convention), ``se3`` or ``sim3`` alignment of the estimate to the ground
            truth at the estimated frames (evo's Umeyama); applied before every metric.
        est_frames: ground-truth frame index of each estimated pose, for estimates that skip frames.

    The inputs are not modified.
    """
    return evaluate_and_align(traj_gt, traj_est, align, est_frames)[0]


def evaluate_and_align(traj_gt: PosePath3D, traj_est: PosePath3D, align: str = "none",
                       est_frames: Optional[np.ndarray] = None) -> tuple[OdometryResult, PosePath3D, PosePath3D]:
    """:func:`evaluate_odometry`, also returning the ground truth at the estimated frames and the aligned copy of
    the estimate (for plots)."""
    gt = _to_array(traj_gt)
    if est_frames is None:
        if traj_est.num_poses != traj_gt.num_poses:
            raise DataError(f"{traj_est.num_poses} estimated poses for {traj_gt.num_poses} ground-truth poses")
        ref = traj_gt
    else:
        est_frames = np.asarray(est_frames, dtype=np.int64)
        if est_frames.shape != (traj_est.num_poses,):
            raise ValueError(f"{traj_est.num_poses} estimated poses but {est_frames.size} frame indices")
        if est_frames.size and (est_frames.min() < 0 or est_frames.max() >= gt.shape[0]):
            raise DataError(f"estimated frame indices must lie within 0..{gt.shape[0] - 1}")
        ref = PosePath3D(poses_se3=list(gt[est_frames]))
    aligned, scale = align_trajectory(traj_est, ref, align)
    seg = segment_errors(gt, _to_array(aligned), est_frames)
    per_length = {}
    for L in LENGTHS_M:
        sel = seg.length_m == L
        k = int(sel.sum())
        per_length[L] = LengthErrors(
            float(seg.t_err[sel].mean() * 100.0) if k else float("nan"),
            float(np.degrees(seg.r_err[sel].mean()) * 100.0) if k else float("nan"), k)
    if len(seg):
        t_rel = float(seg.t_err.mean() * 100.0)
        r_rel = float(np.degrees(seg.r_err.mean()) * 100.0)
    else:
        t_rel = r_rel = float("nan")
    result = OdometryResult(t_rel, r_rel, ape_rmse(ref, aligned), per_length, seg, align, scale, aligned.num_poses)
    return result, ref, aligned


# ----------------------------------------------------------------------------------------- timestamps
def associate_by_time(traj_gt: PoseTrajectory3D, traj_est: PoseTrajectory3D, max_diff_s: float = 0.01,
                      offset_s: float = 0.0) -> tuple[PosePath3D, np.ndarray]:
    """Pair a timestamped estimate with the ground truth's frames as ``evo_ape`` does.

    evo's :func:`~evo.core.sync.associate_trajectories` (nearest time, ``max_diff`` [s], ``offset_2`` [s] added
    to the estimate's stamps; the defaults are ``evo_ape``'s ``--t_max_diff`` and ``--t_offset``) keeps the
    poses that have a partner; each kept estimated pose is then tied to the index of its partner among the
    ground truth's frames, which the devkit's segments need.

    Args:
        traj_gt: ground truth, one pose per frame, timestamps increasing.
        traj_est: estimate with timestamps (e.g. only the tracked frames).

    Returns:
        The associated estimated poses (M,) as a path and (M,) increasing ground-truth frame indices.
        A :class:`DataError` when nothing associates or two estimated poses take the same frame. The inputs are
        not modified.
    """
    for traj, name in ((traj_gt, "ground-truth"), (traj_est, "estimated")):
        if not isinstance(traj, PoseTrajectory3D):
            raise ValueError(f"the {name} trajectory needs timestamps (a PoseTrajectory3D)")
    stamps_gt = np.asarray(traj_gt.timestamps, dtype=np.float64)
    if stamps_gt.size > 1 and not np.all(np.diff(stamps_gt) > 0):
        raise DataError("ground-truth timestamps must increase")
    try:
        ref, est = sync.associate_trajectories(traj_gt, traj_est, max_diff=float(max_diff_s),
                                               offset_2=float(offset_s))
    except sync.SyncException as e:
        raise DataError(f"no estimated pose associates with a ground-truth timestamp: {e}") from None
    # evo returns copies reduced to the matched poses: the reference keeps the ground truth's own stamps
    frames = np.searchsorted(stamps_gt, np.asarray(ref.timestamps, dtype=np.float64))
    if np.any(np.diff(frames) <= 0):
        dup = int(frames[1:][np.diff(frames) <= 0][0])
        raise DataError(f"two estimated poses associate with ground-truth frame {dup} "
                        f"(max_diff {max_diff_s} s); use a smaller max_diff")
    return PosePath3D(poses_se3=list(np.asarray(est.poses_se3)), name=traj_est.name), frames.astype(np.int64)


# ----------------------------------------------------------------------------------------- sequences
@dataclass(frozen=True)
class SequenceSetResult:
    """Several sequences scored together, as the devkit's ``evaluate_odometry`` does for a results folder.

    Attributes:
        sequences: sequence name -> its :class:`OdometryResult` (the sequences that had an estimate).
        missing: ground-truth sequences with no estimate (reported, not scored).
        t_rel_pct: mean translation error over all segments of all scored sequences [%] (the devkit's
            average: a sequence weighs by its number of segments; NaN when there is none).
        r_rel_deg_per_100m: the same for the rotation error [deg / 100 m].
        segments: number of segments pooled.
    """

    sequences: Mapping[str, OdometryResult]
    missing: tuple[str, ...]
    t_rel_pct: float
    r_rel_deg_per_100m: float
    segments: int

    def as_report(self) -> dict:
        """JSON layout of ``pipeline eval odometry --gt-dir``: per sequence :meth:`OdometryResult.as_report`
        plus ``segments`` and ``poses``, the missing sequences and the pooled ``total``."""
        def f(x):
            return float(x) if np.isfinite(x) else None
        return {
            "sequences": {k: {**v.as_report(), "segments": len(v.segments), "poses": v.poses, "align": v.align,
                              "scale": v.scale} for k, v in self.sequences.items()},
            "missing": list(self.missing),
            "total": {"t_rel_pct": f(self.t_rel_pct), "r_rel_deg_per_100m": f(self.r_rel_deg_per_100m),
                      "segments": self.segments, "sequences": len(self.sequences),
                      "average": "over all segments of all sequences (the devkit's)"},
        }


def pool_sequences(results: Mapping[str, OdometryResult], missing: Sequence[str] = ()) -> SequenceSetResult:
    """The devkit's average over sequences: the mean over every segment of every sequence pooled (so a sequence
    weighs by its number of segments, not 1 / sequences). ``results`` is kept in its order."""
    t = [r.segments.t_err for r in results.values()]
    r = [r.segments.r_err for r in results.values()]
    t_all = np.concatenate(t) if t else np.zeros(0)
    r_all = np.concatenate(r) if r else np.zeros(0)
    if t_all.size:
        t_rel, r_rel = float(t_all.mean() * 100.0), float(np.degrees(r_all.mean()) * 100.0)
    else:
        t_rel = r_rel = float("nan")
    return SequenceSetResult(dict(results), tuple(missing), t_rel, r_rel, int(t_all.size))
