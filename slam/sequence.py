"""Export a KITTI odometry sequence as an RGB-D sequence, for ORB-SLAM and other RGB-D tools.

Input: an odometry sequence folder ``sequences/XX`` (``image_2/NNNNNN.png``, ``calib.txt``, ``times.txt``)
and a depth source for camera 2: a callable ``depth(frame_index) -> (H, W) float32 metres`` (0 = no value),
or a folder of KITTI depth PNGs ``NNNNNN.png`` (uint16, metres x 256), one per frame.

Output folder (KITTI-style, plus the TUM RGB-D lists)::

    image_2/NNNNNN.png      the colour images (symbolic links to the sequence's files, or copies)
    depth_2/NNNNNN.png      16-bit depth PNGs, metres = value / 256, 0 = no value
    calib.txt, times.txt    copies of the sequence's files (times.txt whole: line i is frame i)
    rgb.txt, depth.txt      TUM lists: "timestamp path" (seconds, paths relative to the folder)
    associations.txt        TUM associations: "t_rgb rgb_path t_depth depth_path", one line per frame
    orbslam.yaml            ORB-SLAM3 settings for the sequence (slam.settings; DepthMapFactor 256)

Every file is written atomically; bad input raises :class:`DataError` naming what is missing before
anything is written.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from pipeline.errors import DataError
from pipeline.fsutil import atomic_path, write_text_atomic
from pipeline.kitti.calib import read_odometry_calib
from pipeline.kitti.files import read_png_info, read_times, write_depth_png
from slam.settings import OrbSlamSettings, settings_from_calib, write_settings

PathLike = os.PathLike | str
DepthSource = Callable[[int], np.ndarray] | PathLike

SETTINGS_FILE = "orbslam.yaml"


@dataclass(frozen=True)
class RgbdSequence:
    """An exported RGB-D sequence (see the module doc for the layout)."""

    root: Path
    frame_ids: np.ndarray
    times_s: np.ndarray
    settings: OrbSlamSettings

    @property
    def calib(self) -> Path:
        return self.root / "calib.txt"

    @property
    def settings_path(self) -> Path:
        return self.root / SETTINGS_FILE

    def rgb(self, index: int) -> Path:
        return self.root / "image_2" / f"{index:06d}.png"

    def depth(self, index: int) -> Path:
        return self.root / "depth_2" / f"{index:06d}.png"


def _names(indices: Sequence[int], limit: int = 5) -> str:
    shown = ", ".join(f"{i:06d}.png" for i in indices[:limit])
    return shown + (f", ... ({len(indices)} in all)" if len(indices) > limit else "")


def check_depth_pngs(folder: Path, ids: Sequence[int], width: int, height: int) -> None:
    """``DataError`` unless ``folder/NNNNNN.png`` of every frame in ``ids`` is a 16-bit single-channel PNG of
    ``width`` x ``height`` (headers only; the files must exist)."""
    for i in ids:
        p = Path(folder) / f"{int(i):06d}.png"
        info = read_png_info(p)
        if info.bit_depth != 16 or info.channels != 1:
            raise DataError(f"depth PNG must be 16-bit single-channel, got {info.bit_depth}-bit with "
                            f"{info.channels} channel(s)", p)
        if (info.width, info.height) != (width, height):
            raise DataError(f"depth PNG is {info.width}x{info.height}, the images are {width}x{height}", p)


def _sequence_inputs(seq_dir: Path) -> tuple[Path, np.ndarray]:
    if not seq_dir.is_dir():
        raise DataError("sequence folder not found", seq_dir)
    calib = seq_dir / "calib.txt"
    if not calib.is_file():
        raise DataError("sequence folder has no calib.txt", calib)
    times = seq_dir / "times.txt"
    if not times.is_file():
        raise DataError("sequence folder has no times.txt", times)
    return calib, read_times(times)


def tum_lists(frame_ids: Sequence[int], times_s: np.ndarray) -> dict[str, str]:
    """Text of ``rgb.txt``, ``depth.txt`` and ``associations.txt`` pairing frame i's image and depth."""
    rgb = ["# color images", "# timestamp filename"]
    depth = ["# depth maps (uint16 PNG, metres = value / 256)", "# timestamp filename"]
    assoc = []
    for i, t in zip(frame_ids, np.asarray(times_s, dtype=np.float64)):
        ts = f"{t:.6f}"
        rgb.append(f"{ts} image_2/{int(i):06d}.png")
        depth.append(f"{ts} depth_2/{int(i):06d}.png")
        assoc.append(f"{ts} image_2/{int(i):06d}.png {ts} depth_2/{int(i):06d}.png")
    return {"rgb.txt": "\n".join(rgb) + "\n", "depth.txt": "\n".join(depth) + "\n",
            "associations.txt": "\n".join(assoc) + "\n"}


def read_associations(path: PathLike) -> list[tuple[float, str, float, str]]:
    """Read a TUM ``associations.txt``: ``(t_rgb, rgb_path, t_depth, depth_path)`` per line."""
    path = Path(path)
    if not path.is_file():
        raise DataError("associations file not found", path)
    out = []
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip() or line.startswith("#"):
            continue
        cols = line.split()
        if len(cols) != 4:
            raise DataError(f"line {n} must be 't_rgb rgb t_depth depth', got {len(cols)} fields", path)
        try:
            out.append((float(cols[0]), cols[1], float(cols[2]), cols[3]))
        except ValueError:
            raise DataError(f"line {n} has a timestamp that is not a number", path) from None
    return out


def _place_rgb(src: Path, dst: Path, link: bool) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    if link:
        tmp = dst.with_name(f".{dst.name}.lnk")
        tmp.unlink(missing_ok=True)
        try:
            tmp.symlink_to(src.resolve())
            os.replace(tmp, dst)
            return
        except OSError:
            tmp.unlink(missing_ok=True)
    with atomic_path(dst) as t:
        shutil.copyfile(src, t)


def export_rgbd_sequence(seq_dir: PathLike, out_dir: PathLike, depth: DepthSource, link_rgb: bool = True,
                         frames: Optional[Sequence[int]] = None, **settings_overrides) -> RgbdSequence:
    """Export an odometry sequence with a camera-2 depth source as an RGB-D sequence.

    Args:
        seq_dir: ``sequences/XX`` with ``image_2/``, ``calib.txt`` and ``times.txt``.
        out_dir: the output folder (created; existing files are replaced).
        depth: ``depth(i) -> (H, W)`` metres for frame i, or a folder of depth PNGs ``NNNNNN.png``.
        link_rgb: symbolic links to the sequence's images (True) or copies.
        frames: frame indices to export (default: every frame of ``times.txt``).
        settings_overrides: fields of :class:`slam.settings.OrbSlamSettings` (th_depth, n_features, ...).

    Returns:
        The exported sequence.

    Raises:
        DataError: no calib.txt / times.txt, images or depth PNGs missing for some frames (named), a depth
            PNG that is not 16-bit or not the image size, a depth map of the wrong shape.
    """
    seq_dir, out = Path(seq_dir), Path(out_dir)
    calib_path, times = _sequence_inputs(seq_dir)
    ids = list(range(times.shape[0])) if frames is None else [int(i) for i in frames]
    if not ids:
        raise DataError("no frames to export", seq_dir)
    bad = [i for i in ids if not 0 <= i < times.shape[0]]
    if bad:
        raise DataError(f"frame indices beyond times.txt ({times.shape[0]} frames): {bad[:5]}", seq_dir)
    rgb_dir = seq_dir / "image_2"
    missing_rgb = [i for i in ids if not (rgb_dir / f"{i:06d}.png").is_file()]
    if missing_rgb:
        raise DataError(f"colour images missing for {len(missing_rgb)} of {len(ids)} frames: "
                        f"{_names(missing_rgb)}", rgb_dir)
    info = read_png_info(rgb_dir / f"{ids[0]:06d}.png")
    width, height = info.width, info.height

    depth_dir: Optional[Path] = None
    if not callable(depth):
        depth_dir = Path(depth)
        if not depth_dir.is_dir():
            raise DataError("depth folder not found", depth_dir)
        missing = [i for i in ids if not (depth_dir / f"{i:06d}.png").is_file()]
        if missing:
            raise DataError(f"depth PNGs missing for {len(missing)} of {len(ids)} frames: {_names(missing)}",
                            depth_dir)
        check_depth_pngs(depth_dir, ids, width, height)

    settings = settings_from_calib(read_odometry_calib(calib_path), width, height, **settings_overrides)
    for i in ids:
        dst = out / "depth_2" / f"{i:06d}.png"
        if depth_dir is not None:
            with atomic_path(dst) as t:
                shutil.copyfile(depth_dir / f"{i:06d}.png", t)
        else:
            d = np.asarray(depth(i))
            if d.shape != (height, width):
                raise DataError(f"depth source gave {d.shape} for frame {i}, expected ({height}, {width})", dst)
            write_depth_png(dst, d)
        _place_rgb(rgb_dir / f"{i:06d}.png", out / "image_2" / f"{i:06d}.png", link_rgb)
    with atomic_path(out / "calib.txt") as t:
        shutil.copyfile(calib_path, t)
    with atomic_path(out / "times.txt") as t:
        shutil.copyfile(seq_dir / "times.txt", t)
    for name, text in tum_lists(ids, times[ids]).items():
        write_text_atomic(out / name, text)
    write_settings(out / SETTINGS_FILE, settings)
    return RgbdSequence(root=out, frame_ids=np.array(ids, dtype=np.int64), times_s=times[ids], settings=settings)
