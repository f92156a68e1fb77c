"""Fixtures of the SLAM tests: a short textured-wall sequence in KITTI's odometry layout and a vocabulary."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.kitti.calib import read_object_calib
from pipeline.kitti.files import read_image
from slam.planar import lateral_trajectory, wall_scene, write_planar_sequence
from slam.vocabulary import build_vocabulary_from_images, write_vocabulary

WIDTH, HEIGHT = 1242, 375
N_FRAMES = 12


@pytest.fixture(scope="session")
def real_calib(kitti_samples: Path):
    """The real 2011_09_26 calibration of object frame 000001 (same rectification as odometry 00-02)."""
    return read_object_calib(kitti_samples / "object/training/calib/000001.txt")


@pytest.fixture(scope="session")
def planar_root(tmp_path_factory, kitti_samples: Path, real_calib) -> Path:
    """``<root>/sequences/00`` of a wall 8 m ahead, textured with a real KITTI image, seen by a rig that
    drives 0.1 m a frame sideways (plus 0.02 m forward and a 0.1 deg/frame yaw); ``poses/00.txt`` is the
    camera-0 truth and ``sequences/00/depth_2`` the exact camera-2 depth."""
    root = tmp_path_factory.mktemp("planar")
    texture = read_image(kitti_samples / "object/training/image_2/000001.png")
    write_planar_sequence(root, "00", wall_scene(texture, real_calib), real_calib,
                          lateral_trajectory(N_FRAMES), WIDTH, HEIGHT)
    return root


@pytest.fixture(scope="session")
def planar_seq(planar_root: Path) -> Path:
    return planar_root / "sequences" / "00"


@pytest.fixture(scope="session")
def small_vocab(tmp_path_factory, kitti_samples: Path) -> Path:
    """A k 4, L 3 vocabulary (64 words) built from the six real object images."""
    images = sorted((kitti_samples / "object/training/image_2").glob("*.png"))
    voc = build_vocabulary_from_images(images, k=4, levels=3, seed=0)
    return write_vocabulary(tmp_path_factory.mktemp("voc") / "voc_k4_L3.txt", voc)
