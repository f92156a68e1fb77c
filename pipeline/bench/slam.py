"""ORB-SLAM3 tracking rates at KITTI's image size (1242 x 375) in the three modes.

The input is generated, not read: a procedurally textured wall 12 m ahead over a textured ground plane
(:mod:`slam.planar`), seen by a KITTI-like rig (ORB-SLAM2's KITTI 00-02 intrinsics and baseline) driving
0.1 m a frame forward (and 0.03 m sideways, 0.1 deg a frame of yaw), 60 frames, rendered with exact depth. The vocabulary is the project's own (k 10, L 4) built once from other
procedural textures and cached in ``results/cache/slam``. Each mode runs once in its child process, without
pacing (frames are fed as fast as ORB-SLAM takes them, local mapping running alongside on the same cores).
A figure is 1 / mean track time over the frames after the first (the map is created on the first),
``None`` when the run failed. Target (issue 7): at least 10 Hz, KITTI's frame rate, for RGB-D.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

WIDTH, HEIGHT = 1242, 375
N_FRAMES = 60
CACHE = Path(__file__).resolve().parents[2] / "results" / "cache" / "slam"


def _vocabulary_images():
    from slam.planar import procedural_texture

    return [procedural_texture(WIDTH, HEIGHT, seed=100 + i) for i in range(8)]


def measure() -> dict[str, float | None]:
    from slam.orbslam import run_orbslam, sequence_frames
    from slam.planar import ideal_kitti_calib, lateral_trajectory, street_scene, write_planar_sequence
    from slam.settings import settings_from_calib, write_settings
    from slam.vocabulary import default_vocabulary

    voc = default_vocabulary(CACHE, _vocabulary_images, key="procedural-textures-v1", k=10, levels=4)
    calib = ideal_kitti_calib()
    figures: dict[str, float | None] = {}
    with tempfile.TemporaryDirectory(prefix="bench_slam_") as tmp:
        root = Path(tmp)
        poses = lateral_trajectory(N_FRAMES, step_m=0.03, forward_m=0.1)
        seq = write_planar_sequence(root, "00", street_scene(calib), calib, poses, WIDTH, HEIGHT)
        settings = write_settings(root / "orbslam.yaml", settings_from_calib(calib, WIDTH, HEIGHT))
        for mode in ("rgbd", "stereo", "mono"):
            run = run_orbslam(mode, sequence_frames(seq, mode), settings, voc, root / f"run_{mode}", WIDTH, HEIGHT,
                              timeout_s=600, max_lost_frac=0.5)
            t = run.track_time_s[1:]
            t = t[np.isfinite(t)]
            figures[f"orbslam_fps_{mode}"] = None if run.failed or not t.size else float(1.0 / t.mean())
            figures[f"orbslam_tracked_frac_{mode}"] = float(run.tracked_frac)
    return figures
