"""ORB-SLAM3 tracking rates at KITTI's image size (1242 x 375) in the three modes.

The input is the embedded synthetic world's sequence 00 when it has been rendered (``data/synth/default-seed0``
or ``$DENSELIDAR_DATA_DIR``; its first 100 frames, RGB-D fed with the IP-Basic pseudo depth of the Velodyne
scans); otherwise a generated scene: a procedurally textured wall 12 m ahead over a textured ground plane
(:mod:`slam.planar`), seen by a KITTI-like rig (ORB-SLAM2's KITTI 00-02 intrinsics and baseline) driving
0.1 m a frame forward (and 0.03 m sideways, 0.1 deg a frame of yaw), 60 frames, rendered with exact depth.
``orbslam_bench_synth_world`` says which (1 = the synthetic world, 0 = the generated scene). The vocabulary
is the project's own (k 10, L 6, as the runs use) built once from procedural textures and cached in ``results/cache/slam``.
Each mode runs once in its child process, without pacing (frames are fed as fast as ORB-SLAM takes them,
local mapping running alongside on the same cores). A figure is 1 / mean track time over the frames after
the first (the map is created on the first), ``None`` when the run failed. Target (issue 7): at least 10 Hz,
KITTI's frame rate, for RGB-D.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Optional

import numpy as np

WIDTH, HEIGHT = 1242, 375
N_FRAMES = 60
N_FRAMES_SYNTH = 100
REPO = Path(__file__).resolve().parents[2]
CACHE = REPO / "results" / "cache" / "slam"


def _vocabulary_images():
    from slam.planar import procedural_texture

    return [procedural_texture(WIDTH, HEIGHT, seed=100 + i) for i in range(8)]


def synth_sequence(n_frames: int = N_FRAMES_SYNTH) -> Optional[Path]:
    """Sequence 00 of the rendered embedded world if it has ``n_frames`` frames at 1242 x 375, else None."""
    from pipeline.kitti.files import read_png_info
    from pipeline.synth.presets import embedded_root

    root = embedded_root()
    root = root if root.is_absolute() else REPO / root
    seq = root / "odometry" / "sequences" / "00"
    needed = [seq / "calib.txt", seq / "times.txt"] + [
        seq / sub / f"{i:06d}{ext}" for i in range(n_frames)
        for sub, ext in (("image_2", ".png"), ("image_3", ".png"), ("velodyne", ".bin"))]
    if not all(p.is_file() for p in needed):
        return None
    info = read_png_info(seq / "image_2" / "000000.png")
    return seq if (info.width, info.height) == (WIDTH, HEIGHT) else None


def _pseudo_depth_source(seq: Path):
    from pipeline.completion.pseudo_depth import pseudo_depth
    from pipeline.kitti.calib import read_odometry_calib
    from pipeline.kitti.files import read_velodyne
    from pipeline.kitti.geometry import sparse_depth_from_scan

    calib = read_odometry_calib(seq / "calib.txt")

    def depth(i: int) -> np.ndarray:
        scan = read_velodyne(seq / "velodyne" / f"{i:06d}.bin")
        return pseudo_depth(sparse_depth_from_scan(scan, calib, (HEIGHT, WIDTH), cam=2))

    return depth


def measure() -> dict[str, float | None]:
    from pipeline.kitti.calib import read_odometry_calib
    from slam.orbslam import run_orbslam, sequence_frames
    from slam.planar import ideal_kitti_calib, lateral_trajectory, street_scene, write_planar_sequence
    from slam.sequence import export_rgbd_sequence
    from slam.settings import settings_from_calib, write_settings
    from slam.vocabulary import DEFAULT_K, DEFAULT_LEVELS, default_vocabulary

    voc = default_vocabulary(CACHE, _vocabulary_images, key="procedural-textures-v2", k=DEFAULT_K,
                             levels=DEFAULT_LEVELS)
    figures: dict[str, float | None] = {}
    synth = synth_sequence()
    with tempfile.TemporaryDirectory(prefix="bench_slam_") as tmp:
        root = Path(tmp)
        if synth is not None:
            calib = read_odometry_calib(synth / "calib.txt")
            rgbd = export_rgbd_sequence(synth, root / "rgbd", _pseudo_depth_source(synth),
                                        frames=range(N_FRAMES_SYNTH)).root
            seq, ids = synth, np.arange(N_FRAMES_SYNTH)
        else:
            calib = ideal_kitti_calib()
            poses = lateral_trajectory(N_FRAMES, step_m=0.03, forward_m=0.1)
            seq = write_planar_sequence(root, "00", street_scene(calib), calib, poses, WIDTH, HEIGHT)
            rgbd, ids = seq, np.arange(N_FRAMES)
        settings = write_settings(root / "orbslam.yaml", settings_from_calib(calib, WIDTH, HEIGHT))
        for mode in ("rgbd", "stereo", "mono"):
            frames = sequence_frames(rgbd if mode == "rgbd" else seq, mode, frames=ids)
            run = run_orbslam(mode, frames, settings, voc, root / f"run_{mode}", WIDTH, HEIGHT,
                              timeout_s=600, max_lost_frac=0.5)
            t = run.track_time_s[1:]
            t = t[np.isfinite(t)]
            figures[f"orbslam_fps_{mode}"] = None if run.failed or not t.size else float(1.0 / t.mean())
            figures[f"orbslam_tracked_frac_{mode}"] = float(run.tracked_frac)
    figures["orbslam_bench_synth_world"] = 1.0 if synth is not None else 0.0
    return figures
