"""Readers for NYUv2's two HDF5 layouts (h5py); frames as RGB (480, 640, 3) uint8 and depth (480, 640) float32 m.

As the files store them (REFERENCE "NYUv2 layouts"):

- the labelled ``nyu_depth_v2_labeled.mat`` is MATLAB v7.3, an HDF5 file. MATLAB writes column-major, so h5py
  sees every array with its axes reversed: ``images`` as (N, 3, 640, 480) uint8 (frame, channel, column,
  row) and ``depths`` as (N, 640, 480) float32 metres (frame, column, row). Frame i is read alone (a few MB),
  never the 1449 frames at once;
- Ma's ``<split>/<scene>/<n>.h5`` files each hold ``rgb`` (3, 480, 640) uint8 (channel, row, column) and
  ``depth`` (480, 640) float32 metres.

Depth 0 means "no value". Every reader checks the keys, shapes and dtypes from the file's metadata before it
reads any data, and raises :class:`~pipeline.errors.DataError` naming the file, in one line, for a file
that is missing, not HDF5, truncated, lacks a dataset, or holds one of the wrong shape or dtype.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import NamedTuple, Optional

import h5py
import numpy as np

from pipeline.errors import DataError

PathLike = os.PathLike | str

HEIGHT, WIDTH = 480, 640
"""Size [px] of a NYUv2 frame (the Kinect colour camera)."""

MATLAB_V5_HEADER = b"MATLAB 5.0 MAT-file"
MATLAB_V73_HEADER = b"MATLAB 7.3 MAT-file"


class RgbDepth(NamedTuple):
    """One NYUv2 frame in the colour camera's image frame: ``rgb`` (480, 640, 3) uint8, ``depth_m`` (480, 640)
    float32 metres (0: no value)."""

    rgb: np.ndarray
    depth_m: np.ndarray


# ----------------------------------------------------------------------------------------- opening
def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _not_hdf5_reason(path: Path) -> str:
    """Why ``path`` does not open as HDF5, from its first bytes (HDF5 may sit behind a 512-byte user block)."""
    with open(path, "rb") as f:
        head = f.read(2048)
    if head.startswith(MATLAB_V73_HEADER):
        return f"a MATLAB v7.3 header without the HDF5 data behind it: truncated ({len(head)} bytes)?"
    if head.startswith(MATLAB_V5_HEADER):
        return "a MATLAB v5 .mat file, not v7.3 (HDF5): re-save it in MATLAB with save(..., '-v7.3')"
    if not head:
        return "empty file, not HDF5"
    return "not an HDF5 file"


def open_hdf5(path: PathLike) -> h5py.File:
    """Open ``path`` read-only as HDF5 (a MATLAB v7.3 .mat included); DataError for a missing, truncated or
    non-HDF5 file."""
    path = Path(path)
    if not path.is_file():
        raise DataError("file not found", path)
    try:
        return h5py.File(path, "r")
    except OSError as e:
        msg = str(e)
        if "truncated" in msg:
            m = re.search(r"stored_eof = (\d+)", msg)
            expected = f", its header says {m.group(1)} bytes" if m else ""
            raise DataError(f"truncated HDF5 file: {path.stat().st_size} bytes on disk{expected}", path) from None
        if "signature" in msg or "not an hdf5" in msg.lower():
            raise DataError(_not_hdf5_reason(path), path) from None
        raise DataError(f"cannot open as HDF5: {_one_line(msg)}", path) from None


def _dataset(f: h5py.File, key: str, path: Path) -> h5py.Dataset:
    if key not in f:
        keys = ", ".join(sorted(k for k in f.keys() if not k.startswith("#"))) or "none"
        raise DataError(f"dataset '{key}' missing (the file holds: {keys})", path)
    ds = f[key]
    if not isinstance(ds, h5py.Dataset):
        raise DataError(f"'{key}' is a group, expected a dataset", path)
    return ds


def _require(ds: h5py.Dataset, key: str, shape: tuple[Optional[int], ...], dtype: type, layout_hint: str,
             path: Path) -> None:
    """Check a dataset's shape (None: any length) and dtype from its metadata, reading no data."""
    if len(ds.shape) != len(shape) or any(s is not None and d != s for d, s in zip(ds.shape, shape)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise DataError(f"dataset '{key}' has shape {tuple(ds.shape)}, expected {want} ({layout_hint})", path)
    if ds.dtype != np.dtype(dtype):
        raise DataError(f"dataset '{key}' has dtype {ds.dtype}, expected {np.dtype(dtype)} ({layout_hint})", path)


def _read(ds: h5py.Dataset, index, path: Path) -> np.ndarray:
    try:
        return ds[index]
    except OSError as e:  # a damaged chunk shows only when it is read
        raise DataError(f"cannot read dataset '{ds.name.lstrip('/')}': {_one_line(e)}", path) from None


# ----------------------------------------------------------------------------------------- labelled .mat
_IMAGES_HINT = "MATLAB column-major: frame, channel, column, row, uint8"
_DEPTHS_HINT = "MATLAB column-major: frame, column, row, float32 metres"


class LabelledFile:
    """The labelled ``nyu_depth_v2_labeled.mat``, open for reading frame by frame.

    Opening checks ``images`` (N, 3, 640, 480) uint8 and ``depths`` (N, 640, 480) float32 and that both hold
    the same N, from metadata only. Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, path: PathLike):
        self.path = Path(path)
        self._f = open_hdf5(self.path)
        try:
            self._images = _dataset(self._f, "images", self.path)
            self._depths = _dataset(self._f, "depths", self.path)
            _require(self._images, "images", (None, 3, WIDTH, HEIGHT), np.uint8, _IMAGES_HINT, self.path)
            _require(self._depths, "depths", (None, WIDTH, HEIGHT), np.float32, _DEPTHS_HINT, self.path)
            n_img, n_dep = self._images.shape[0], self._depths.shape[0]
            if n_img != n_dep:
                raise DataError(f"'images' holds {n_img} frames but 'depths' {n_dep}", self.path)
            if n_img == 0:
                raise DataError("'images' and 'depths' hold no frames", self.path)
        except BaseException:
            self._f.close()
            raise

    def __len__(self) -> int:
        return int(self._depths.shape[0])

    def read(self, i: int) -> RgbDepth:
        """Frame ``i`` (0-based, MATLAB's i + 1) as RGB (480, 640, 3) uint8 and depth (480, 640) float32 m."""
        n = len(self)
        if not 0 <= i < n:
            raise IndexError(f"frame {i} out of range: the file holds {n} frames")
        img = _read(self._images, i, self.path)  # (3, 640, 480): channel, column, row
        dep = _read(self._depths, i, self.path)  # (640, 480): column, row
        return RgbDepth(np.ascontiguousarray(img.transpose(2, 1, 0)), np.ascontiguousarray(dep.T))

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> LabelledFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def labelled_frame_count(path: PathLike) -> int:
    """Number of frames in a labelled .mat, after checking its datasets' shapes and dtypes (no data read)."""
    with LabelledFile(path) as f:
        return len(f)


# ----------------------------------------------------------------------------------------- Ma's .h5
_RGB_HINT = "channel, row, column, uint8"
_DEPTH_HINT = "row, column, float32 metres"


def _ma_datasets(f: h5py.File, path: Path) -> tuple[h5py.Dataset, h5py.Dataset]:
    rgb = _dataset(f, "rgb", path)
    depth = _dataset(f, "depth", path)
    _require(rgb, "rgb", (3, HEIGHT, WIDTH), np.uint8, _RGB_HINT, path)
    _require(depth, "depth", (HEIGHT, WIDTH), np.float32, _DEPTH_HINT, path)
    return rgb, depth


def check_ma_frame(path: PathLike) -> None:
    """Check one of Ma's ``<n>.h5`` files: its ``rgb`` and ``depth`` datasets' shapes and dtypes (no data read)."""
    path = Path(path)
    with open_hdf5(path) as f:
        _ma_datasets(f, path)


def read_ma_frame(path: PathLike) -> RgbDepth:
    """One of Ma's ``<n>.h5`` files as RGB (480, 640, 3) uint8 and depth (480, 640) float32 m."""
    path = Path(path)
    with open_hdf5(path) as f:
        rgb, depth = _ma_datasets(f, path)
        img = _read(rgb, (), path)  # (3, 480, 640): channel, row, column
        dep = _read(depth, (), path)
    return RgbDepth(np.ascontiguousarray(img.transpose(1, 2, 0)), np.ascontiguousarray(dep))


# ----------------------------------------------------------------------------------------- either layout
def read_frame(path: PathLike, index: Optional[int] = None) -> RgbDepth:
    """Frame ``index`` of a labelled .mat, or (``index`` None) the frame of one of Ma's .h5 files.

    Opens the file for this one frame; to read many frames of the labelled file keep a :class:`LabelledFile`.
    """
    if index is None:
        return read_ma_frame(path)
    with LabelledFile(path) as f:
        return f.read(index)
