"""KITTI dataset trees: list frames and return their paths. Nothing here reads file contents.

Four layouts, as KITTI ships them:

- **object**: ``training|testing/{image_2,image_3,velodyne,calib,label_2}/NNNNNN.*`` and
  ``ImageSets/{train,val,trainval,test}.txt``;
- **depth completion**: ``{train,val}/<drive>_sync/proj_depth/{velodyne_raw,groundtruth}/image_02/*.png``, and
  ``val_selection_cropped/{velodyne_raw,groundtruth_depth,image,intrinsics}``. RGB and calibration come from
  KITTI raw: looked up in the drive folder itself (``<drive>_sync/image_02/data/``,
  ``<drive>_sync/calib_{cam_to_cam,velo_to_cam}.txt``), then in ``<root>/raw/<date>/``. The synthetic world
  also writes the fully dense truth to ``proj_depth/dense/image_02/``;
- **odometry**: ``sequences/XX/{image_2,image_3,velodyne,calib.txt,times.txt}`` and ``poses/XX.txt``;
- **raw** (synced drives as downloaded): ``<date>/<date>_drive_<NNNN>_sync/{image_02,velodyne_points}/data/
  <10-digit>.{png,bin}`` with ``<date>/calib_{cam_to_cam,velo_to_cam}.txt`` (or those inside the drive folder);
  the root is one drive folder, one date folder or a folder of date folders.

A missing folder or file that a layout needs raises :class:`~pipeline.errors.DataError` naming it.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Optional

from pipeline.errors import DataError
from pipeline.fsutil import is_listed, list_files
from pipeline.kitti.files import read_id_list

PathLike = os.PathLike | str
LayoutKind = Literal["object", "depth_completion", "odometry", "raw"]
RAW_DATE = re.compile(r"\d{4}_\d{2}_\d{2}")  # a raw date folder, e.g. 2011_09_26


def _require_dir(path: Path, what: str) -> Path:
    if not path.is_dir():
        raise DataError(f"{what} folder not found", path)
    return path


# ----------------------------------------------------------------------------------------- object
@dataclass(frozen=True)
class ObjectFrame:
    """Paths of one object-benchmark frame (``label_2`` is None for the testing set)."""

    frame_id: str
    image_2: Path
    image_3: Path
    velodyne: Path
    calib: Path
    label_2: Optional[Path]


class ObjectLayout:
    """A KITTI 3D-object tree (``training``/``testing`` and ``ImageSets``)."""

    SUBSETS = {"train": "training", "val": "training", "trainval": "training", "test": "testing"}

    def __init__(self, root: PathLike):
        self.root = Path(root)
        _require_dir(self.root, "object dataset")
        if not any((self.root / s).is_dir() for s in ("training", "testing")):
            raise DataError("object dataset has neither a training/ nor a testing/ folder", self.root)

    def subset_dir(self, split: str) -> Path:
        if split not in self.SUBSETS:
            raise DataError(f"unknown object split {split!r} (known: {', '.join(self.SUBSETS)})")
        return _require_dir(self.root / self.SUBSETS[split], f"{self.SUBSETS[split]}")

    def split_file(self, split: str) -> Path:
        return self.root / "ImageSets" / f"{split}.txt"

    def split_ids(self, split: str) -> list[str]:
        """Frame ids listed for ``split`` in ImageSets; all frames on disk when the file is absent."""
        f = self.split_file(split)
        if f.is_file():
            return read_id_list(f)
        return self.ids_on_disk(split)

    def ids_on_disk(self, split: str) -> list[str]:
        """Frame ids that have a calib file in the split's subset folder."""
        calib = self.subset_dir(split) / "calib"
        _require_dir(calib, "calib")
        return [p.stem for p in list_files(calib, "*.txt")]

    def frame(self, split: str, frame_id: str) -> ObjectFrame:
        d = self.subset_dir(split)
        return ObjectFrame(
            frame_id=frame_id,
            image_2=d / "image_2" / f"{frame_id}.png",
            image_3=d / "image_3" / f"{frame_id}.png",
            velodyne=d / "velodyne" / f"{frame_id}.bin",
            calib=d / "calib" / f"{frame_id}.txt",
            label_2=None if split == "test" else d / "label_2" / f"{frame_id}.txt",
        )

    def frames(self, split: str) -> list[ObjectFrame]:
        """Frames of ``split`` whose calib, scan and left image exist (split ids without files are skipped)."""
        present = set(self.ids_on_disk(split))
        out = []
        for fid in self.split_ids(split):
            if fid not in present:
                continue
            f = self.frame(split, fid)
            if f.velodyne.is_file() and f.image_2.is_file():
                out.append(f)
        return out

    def missing_ids(self, split: str) -> list[str]:
        """Split ids listed in ImageSets for which the frame's files are not on disk."""
        have = {f.frame_id for f in self.frames(split)}
        return [i for i in self.split_ids(split) if i not in have]


# ----------------------------------------------------------------------------------------- depth completion
@dataclass(frozen=True)
class DepthFrame:
    """Paths of one depth-completion frame.

    ``name`` is unique within a split (``<drive>/<frame>`` or the cropped file stem); ``calib`` holds the raw
    calibration pair (cam_to_cam, velo_to_cam) or None; ``intrinsics`` a 3x3 K text file (cropped set) or None.
    """

    name: str
    sparse: Path
    groundtruth: Optional[Path]
    rgb: Path
    dense: Optional[Path] = None
    calib: Optional[tuple[Path, Path]] = None
    intrinsics: Optional[Path] = None

    @property
    def file_name(self) -> str:
        """The GT / prediction PNG file name (predictions are written under the same name)."""
        return (self.groundtruth or self.sparse).name

    @property
    def pred_name(self) -> str:
        """A flat, unique PNG name for this frame's prediction (drive and frame, as KITTI's cropped names)."""
        return self.name.replace("/", "_") + ("" if self.name.endswith(".png") else ".png")


class DepthCompletionLayout:
    """A KITTI depth-completion tree (``train``, ``val``, ``val_selection_cropped``)."""

    SPLITS = ("train", "val", "val_selection_cropped")

    def __init__(self, root: PathLike, camera: str = "image_02"):
        self.root = Path(root)
        self.camera = camera
        _require_dir(self.root, "depth-completion dataset")
        if not any((self.root / s).is_dir() for s in self.SPLITS):
            raise DataError("depth-completion dataset has none of train/, val/, val_selection_cropped/", self.root)

    def drives(self, split: str) -> list[Path]:
        d = _require_dir(self.root / split, split)
        return sorted(p for p in d.iterdir() if is_listed(p) and (p / "proj_depth").is_dir())

    def _find_raw(self, drive: Path, rel: str) -> Optional[Path]:
        date = drive.name[:10]
        for cand in (drive / rel, self.root / "raw" / date / drive.name / rel):
            if cand.exists():
                return cand
        return None

    def _find_calib(self, drive: Path) -> Optional[tuple[Path, Path]]:
        date = drive.name[:10]
        for base in (drive, self.root / "raw" / date):
            c2c, v2c = base / "calib_cam_to_cam.txt", base / "calib_velo_to_cam.txt"
            if c2c.is_file() and v2c.is_file():
                return c2c, v2c
        return None

    def frames(self, split: str) -> list[DepthFrame]:
        """Every frame of ``split`` that has a sparse input; GT, dense truth and calib where present."""
        if split == "val_selection_cropped":
            return self._cropped_frames()
        out = []
        for drive in self.drives(split):
            sparse_dir = drive / "proj_depth" / "velodyne_raw" / self.camera
            gt_dir = drive / "proj_depth" / "groundtruth" / self.camera
            dense_dir = drive / "proj_depth" / "dense" / self.camera
            rgb_dir = self._find_raw(drive, f"{self.camera}/data")
            calib = self._find_calib(drive)
            if not sparse_dir.is_dir():
                continue
            for sp in list_files(sparse_dir, "*.png"):
                if rgb_dir is None:
                    raise DataError(f"no RGB folder {self.camera}/data for drive {drive.name} "
                                    f"(looked in the drive folder and in {self.root / 'raw'})", drive)
                gt = gt_dir / sp.name
                dense = dense_dir / sp.name
                out.append(DepthFrame(
                    name=f"{drive.name}/{sp.stem}", sparse=sp, groundtruth=gt if gt.is_file() else None,
                    rgb=rgb_dir / sp.name, dense=dense if dense.is_file() else None, calib=calib,
                ))
        return out

    def _cropped_frames(self) -> list[DepthFrame]:
        base = _require_dir(self.root / "val_selection_cropped", "val_selection_cropped")
        sparse_dir = _require_dir(base / "velodyne_raw", "velodyne_raw")
        out = []
        for sp in list_files(sparse_dir, "*.png"):
            if "_velodyne_raw_" not in sp.name:
                continue
            gt = base / "groundtruth_depth" / sp.name.replace("_velodyne_raw_", "_groundtruth_depth_")
            rgb = base / "image" / sp.name.replace("_velodyne_raw_", "_image_")
            k = base / "intrinsics" / (sp.stem.replace("_velodyne_raw_", "_image_") + ".txt")
            out.append(DepthFrame(name=sp.stem.replace("_velodyne_raw_", "_"), sparse=sp,
                                  groundtruth=gt if gt.is_file() else None, rgb=rgb,
                                  intrinsics=k if k.is_file() else None))
        return out


# ----------------------------------------------------------------------------------------- odometry
@dataclass(frozen=True)
class OdometrySequence:
    """Paths of one odometry sequence; ``poses`` is None where no ground truth exists (sequences 11-21)."""

    seq: str
    root: Path
    calib: Path
    times: Path
    poses: Optional[Path]

    def image_dir(self, cam: int) -> Path:
        return self.root / f"image_{cam}"

    @property
    def velodyne_dir(self) -> Path:
        return self.root / "velodyne"

    def image(self, cam: int, index: int) -> Path:
        return self.image_dir(cam) / f"{index:06d}.png"

    def frame_count(self, cam: int = 2) -> int:
        d = self.image_dir(cam)
        return len(list_files(d, "*.png")) if d.is_dir() else 0


class OdometryLayout:
    """A KITTI odometry tree (``sequences/XX`` and ``poses/XX.txt``)."""

    def __init__(self, root: PathLike):
        self.root = Path(root)
        _require_dir(self.root, "odometry dataset")
        if not (self.root / "sequences").is_dir() and not (self.root / "poses").is_dir():
            raise DataError("odometry dataset has neither a sequences/ nor a poses/ folder", self.root)

    def sequences(self) -> list[str]:
        d = self.root / "sequences"
        return sorted(p.name for p in d.iterdir() if p.is_dir() and is_listed(p)) if d.is_dir() else []

    def pose_files(self) -> list[Path]:
        d = self.root / "poses"
        return list_files(d, "*.txt") if d.is_dir() else []

    def sequence(self, seq: str) -> OdometrySequence:
        """The sequence ``seq`` (e.g. ``00``); its folder and ``calib.txt`` must exist."""
        d = _require_dir(self.root / "sequences" / seq, f"sequence {seq}")
        calib = d / "calib.txt"
        if not calib.is_file():
            raise DataError("sequence has no calib.txt", calib)
        poses = self.root / "poses" / f"{seq}.txt"
        return OdometrySequence(seq=seq, root=d, calib=calib, times=d / "times.txt",
                                poses=poses if poses.is_file() else None)


# ----------------------------------------------------------------------------------------- raw
@dataclass(frozen=True)
class RawFrame:
    """Paths of one KITTI raw frame: camera image and Velodyne scan (either may be absent on disk), and the drive's
    calibration pair (cam_to_cam, velo_to_cam). ``name`` is ``<drive>/<frame>``, unique across dates."""

    name: str
    image: Path
    velodyne: Path
    calib: tuple[Path, Path]

    @property
    def drive(self) -> str:
        return self.name.split("/", 1)[0]

    @property
    def frame(self) -> str:
        return self.name.split("/", 1)[1]

    @property
    def missing(self) -> list[Path]:
        """The frame's image and scan files that are not on disk."""
        return [p for p in (self.image, self.velodyne) if not p.is_file()]


class RawLayout:
    """KITTI raw synced drives (``<date>_drive_<NNNN>_sync``): one drive folder, one date folder, or a folder of
    date folders (named ``YYYY_MM_DD``). Each drive's calibration files are looked up in the drive folder, then in the folder above it."""

    CALIB_FILES = ("calib_cam_to_cam.txt", "calib_velo_to_cam.txt")
    SCANS = "velodyne_points/data"

    def __init__(self, root: PathLike, camera: str = "image_02"):
        self.root = Path(root)
        self.camera = camera
        _require_dir(self.root, "raw dataset")
        if not self.drives():
            raise DataError(f"raw dataset has no drive folder (<date>_drive_<NNNN>_sync with {self.camera}/data or "
                            f"{self.SCANS})", self.root)

    @classmethod
    def is_drive(cls, path: PathLike, camera: str = "image_02") -> bool:
        """A raw drive folder: image or scan ``data`` folders, and no ``proj_depth`` (a depth-completion drive)."""
        p = Path(path)
        return (not (p / "proj_depth").is_dir() and is_listed(p)
                and ((p / cls.SCANS).is_dir() or (p / camera / "data").is_dir()))

    def _drives_in(self, folder: Path) -> list[Path]:
        return sorted(d for d in folder.glob("*_sync") if self.is_drive(d, self.camera))

    def drives(self) -> list[Path]:
        """The drive folders: the root itself, the root's ``*_sync`` folders, or those of its date folders."""
        if self.is_drive(self.root, self.camera):
            return [self.root]
        found = self._drives_in(self.root)
        if found:
            return found
        dates = sorted(d for d in self.root.iterdir() if d.is_dir() and RAW_DATE.fullmatch(d.name))
        return [d for date in dates for d in self._drives_in(date)]

    @property
    def base(self) -> Path:
        """The folder holding the date folders: the same for a drive, its date folder and the folder of dates."""
        return self.drives()[0].parent.parent

    def calib(self, drive: PathLike) -> tuple[Path, Path]:
        """The drive's (cam_to_cam, velo_to_cam) files; DataError naming the first one found in neither place."""
        drive = Path(drive)
        out = []
        for name in self.CALIB_FILES:
            cands = (drive / name, drive.parent / name)
            found = next((c for c in cands if c.is_file()), None)
            if found is None:
                raise DataError(f"raw calibration file not found (looked in the drive folder {drive.name} and the "
                                "folder above it)", cands[1])
            out.append(found)
        return out[0], out[1]

    def frames(self, drive: PathLike) -> list[RawFrame]:
        """Every frame of ``drive`` that has an image or a scan (sorted by frame number); check ``missing``."""
        drive = Path(drive)
        image_dir, scan_dir = drive / self.camera / "data", drive / self.SCANS
        stems = set()
        for d, pattern in ((image_dir, "*.png"), (scan_dir, "*.bin")):
            if d.is_dir():
                stems.update(p.stem for p in list_files(d, pattern))
        calib = self.calib(drive)
        return [RawFrame(f"{drive.name}/{s}", image_dir / f"{s}.png", scan_dir / f"{s}.bin", calib)
                for s in sorted(stems)]


# ----------------------------------------------------------------------------------------- detection
def detect_layout(path: PathLike) -> LayoutKind:
    """Which KITTI layout ``path`` holds: ``object``, ``depth_completion``, ``odometry`` or ``raw`` (a drive folder,
    a date folder of drives or a folder of date folders: a few ``is_dir`` calls)."""
    p = Path(path)
    if not p.is_dir():
        raise DataError("not a folder", p)
    if (p / "training").is_dir() or (p / "testing").is_dir():
        return "object"
    if any((p / s).is_dir() for s in DepthCompletionLayout.SPLITS):
        return "depth_completion"
    if (p / "sequences").is_dir() or (p / "poses").is_dir():
        return "odometry"
    try:
        RawLayout(p)
        return "raw"
    except DataError:
        pass
    raise DataError("no KITTI layout recognised (expected training/ or testing/, train/ or val/, "
                    "sequences/ or poses/, or raw <date>_drive_<NNNN>_sync folders)", p)


def find_layout(root: PathLike, kind: LayoutKind) -> Path:
    """The folder of layout ``kind`` under a KITTI root: ``root`` itself if it is one, else ``root/<kind>``."""
    p = Path(root)
    try:
        if detect_layout(p) == kind:
            return p
    except DataError:
        pass
    sub = p / kind
    if sub.is_dir() and detect_layout(sub) == kind:
        return sub
    raise DataError(f"no {kind.replace('_', '-')} dataset here or in {kind}/", p)
