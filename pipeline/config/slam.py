"""Config section ``slam``: ORB-SLAM runs on an odometry sequence (``pipeline run slam``, the paper's VI-C)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

from pipeline.errors import ConfigError

SLAM_MODES = ("mono", "stereo", "rgbd_sparse", "rgbd_pseudo", "rgbd_dense", "rgbd_dense_pp", "rgbd_dcu")
"""Every mode ``pipeline run slam`` knows: ORB-SLAM's monocular and stereo modes, and its RGB-D mode fed with
the camera-2 depth of one source (sparse LiDAR, IP-Basic pseudo depth, DenseLiDAR before / after PP, the
single-DCU baseline)."""

DEFAULT_MODES = ("mono", "stereo", "rgbd_sparse", "rgbd_dense", "rgbd_dense_pp")
"""The paper's Table 6 rows that this project can run (DeepLiDAR's depth is not part of it)."""


@dataclass(frozen=True)
class SlamConfig:
    """ORB-SLAM3 (``pyorbslam3``) on one KITTI odometry sequence.

    Attributes:
        vocabulary: a DBoW2 text vocabulary (e.g. ORB-SLAM's ``ORBvoc.txt``); None: ``$PYORBSLAM3_VOCAB`` if
            set, else the project's own, built once from the data's images (``vocab_*``) and cached.
            Nothing is ever downloaded.
        vocab_k, vocab_levels: branching factor and depth of the built vocabulary (k 10, L 6 as ORB-SLAM's own
            ORBvoc.txt). ORB-SLAM indexes features 4 levels above the words (its BoW matching, which
            monocular triangulation and relocalisation rely on, compares only features under one such node):
            with L <= 4 every feature falls under the root and monocular tracking is lost within frames.
        vocab_images: training images of the built vocabulary, taken evenly from the sequences other than the
            one evaluated (from the evaluated one when it is the only one).
        vocab_seed: seed of its k-means++ seeding.
        runs: independent runs per mode (ORB-SLAM is not deterministic; the paper used 25).
        modes: modes to run, in order (see :data:`SLAM_MODES`).
        max_lost_frac: a run fails when more than this share of frames is not tracked (state OK with tracked
            map points) or missing from the final trajectory.
        timeout_s: a run still going after this many seconds is killed and counts as failed.
        pace: feed frames at the sequence's rate (ORB-SLAM's KITTI examples) instead of as fast as tracked.
        pace_factor: with ``pace``, feed a frame every ``pace_factor`` frame periods (1: real time). ORB-SLAM's
            monocular mode inserts no keyframe while local mapping is busy, so on a slow or loaded machine it
            loses the map at real time; > 1 gives the mapping threads the time a faster machine would have.
            Applies to every mode alike; the timestamps ORB-SLAM sees are scaled by the same factor.
        n_features, scale_factor, n_levels, ini_th_fast, min_th_fast: ORB extractor (ORB-SLAM2's KITTI
            settings: 2000, 1.2, 8, 20, 7).
        th_depth: close / far depth threshold in baselines (``Stereo.ThDepth``; KITTI 35).
        th_far_points: ignore map points farther than this [m] (``System.thFarPoints``); None: not written.
        settings_file: an ORB-SLAM3 settings file to use instead of the one generated from ``calib.txt``.
        max_frames: only the first N frames of the sequence (quick looks); None: all.
    """

    vocabulary: Optional[str] = None
    vocab_k: int = field(default=10, metadata={"min": 2, "max": 20})
    vocab_levels: int = field(default=6, metadata={"min": 1, "max": 10})
    vocab_images: int = field(default=60, metadata={"min": 1})
    vocab_seed: int = field(default=0, metadata={"min": 0})
    runs: int = field(default=5, metadata={"min": 1, "max": 1000})
    modes: tuple[str, ...] = DEFAULT_MODES
    max_lost_frac: float = field(default=0.2, metadata={"min": 0, "max": 1})
    timeout_s: float = field(default=3600.0, metadata={"gt": 0})
    pace: bool = True
    pace_factor: float = field(default=1.0, metadata={"min": 1, "max": 100})
    n_features: int = field(default=2000, metadata={"min": 100, "max": 100000})
    scale_factor: float = field(default=1.2, metadata={"gt": 1, "max": 4})
    n_levels: int = field(default=8, metadata={"min": 1, "max": 32})
    ini_th_fast: int = field(default=20, metadata={"min": 1, "max": 255})
    min_th_fast: int = field(default=7, metadata={"min": 1, "max": 255})
    th_depth: float = field(default=35.0, metadata={"gt": 0})
    th_far_points: Optional[float] = field(default=None, metadata={"gt": 0})
    settings_file: Optional[str] = None
    max_frames: Optional[int] = field(default=None, metadata={"min": 2})

    def validate(self, prefix: str) -> None:
        key = (prefix + "." if prefix else "")
        if not self.modes:
            raise ConfigError("needs at least one mode", key + "modes")
        bad = [m for m in self.modes if m not in SLAM_MODES]
        if bad:
            raise ConfigError(f"unknown mode(s) {', '.join(bad)} (known: {', '.join(SLAM_MODES)})", key + "modes")
        if len(set(self.modes)) != len(self.modes):
            raise ConfigError(f"lists a mode twice: {', '.join(self.modes)}", key + "modes")
        if self.min_th_fast > self.ini_th_fast:
            raise ConfigError(f"must be <= ini_th_fast ({self.ini_th_fast}), got {self.min_th_fast}",
                              key + "min_th_fast")

    def settings_overrides(self) -> dict:
        """The :class:`slam.settings.OrbSlamSettings` fields this section sets."""
        return {"n_features": self.n_features, "scale_factor": self.scale_factor, "n_levels": self.n_levels,
                "ini_th_fast": self.ini_th_fast, "min_th_fast": self.min_th_fast, "th_depth": self.th_depth,
                "th_far_points": self.th_far_points}
