"""Writers of small NYUv2 files for the tests: arrays go to disk exactly as given (storage order), with h5py.

The labelled file gets MATLAB v7.3's 512-byte user block and header text, as MATLAB writes it; tests place
pixel values by storage index (frame, channel, column, row) so that the readers' transposes are checked
against an independent layout, not against a writer that shares their code.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

H, W = 480, 640
MATLAB_HEADER = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 ."


def labelled_storage(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Zero ``images`` (n, 3, 640, 480) uint8 and ``depths`` (n, 640, 480) float32 in MATLAB's storage order."""
    return np.zeros((n, 3, W, H), np.uint8), np.zeros((n, W, H), np.float32)


def write_labelled(path: Path, images: np.ndarray | None, depths: np.ndarray | None, extra: bool = True) -> Path:
    """A labelled .mat (HDF5 behind MATLAB's user block) with the given datasets (None: left out)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w", userblock_size=512) as f:
        if images is not None:
            f.create_dataset("images", data=images)
        if depths is not None:
            f.create_dataset("depths", data=depths)
        if extra:  # the real file holds more (labels, names, scenes, ...), which the readers ignore
            n = 0 if depths is None else depths.shape[0]
            f.create_dataset("labels", data=np.zeros((n, 4, 4), np.uint16))
    with open(path, "r+b") as fh:
        fh.write(MATLAB_HEADER.ljust(116) + b"\0" * 8 + b"\x00\x02IM")
    return path


def write_ma(path: Path, rgb: np.ndarray | None, depth: np.ndarray | None) -> Path:
    """One of Ma's ``<n>.h5`` files with ``rgb`` and ``depth`` as given (None: left out)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w") as f:
        if rgb is not None:
            f.create_dataset("rgb", data=rgb)
        if depth is not None:
            f.create_dataset("depth", data=depth)
    return path


def ma_frame(mark: float) -> tuple[np.ndarray, np.ndarray]:
    """``rgb`` (3, 480, 640) uint8 and ``depth`` (480, 640) float32, the depth at (row 7, column 9) = ``mark``."""
    rgb = np.zeros((3, H, W), np.uint8)
    depth = np.ones((H, W), np.float32)
    depth[7, 9] = mark
    return rgb, depth


def make_ma_tree(root: Path, frames: dict[str, dict[str, list[str]]]) -> dict[str, float]:
    """Ma's ``<split>/<scene>/<n>.h5`` tree: ``frames[split][scene]`` lists file stems; each file's marker depth
    (see :func:`ma_frame`) is distinct, returned by ``<split>/<scene>/<stem>``."""
    marks = {}
    k = 0
    for split, scenes in frames.items():
        for scene, stems in scenes.items():
            for stem in stems:
                k += 1
                write_ma(root / split / scene / f"{stem}.h5", *ma_frame(float(k)))
                marks[f"{split}/{scene}/{stem}"] = float(k)
    return marks
