"""``pipeline data check``: recognise a KITTI layout and open every file it lists, cheaply.

Cheap means: scans by size (a multiple of 16 bytes), PNGs by their header (size, bit depth, channels),
calibration by its keys, labels by their columns, poses and times by their rows. Nothing is decoded in full.
Split ids without files are counted, not reported as errors; folders the layout does not name are ignored.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional, TypeVar

from pipeline.errors import DataError
from pipeline.fsutil import list_files
from pipeline.kitti import calib as kcalib
from pipeline.kitti import files as kfiles
from pipeline.kitti import layouts

PathLike = os.PathLike | str
T = TypeVar("T")

@dataclass
class CheckReport:
    """What a check found: the layout, counts by name, problems as (path, message), and notes; ``dataset``
    names the layout's family in the first line (``pipeline.nyu.check`` reports NYUv2 layouts with it)."""

    root: Path
    kind: str
    counts: dict[str, int] = field(default_factory=dict)
    problems: list[tuple[str, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    dataset: str = "KITTI"

    @property
    def ok(self) -> bool:
        return not self.problems

    def add(self, key: str, n: int = 1) -> None:
        self.counts[key] = self.counts.get(key, 0) + n

    def attempt(self, fn: Callable[[], T]) -> Optional[T]:
        """Run one file check; record its DataError as a problem. Returns its value, None when it failed."""
        try:
            return fn()
        except DataError as e:
            self.problems.append((e.path or str(self.root), e.message))
            return None

    def lines(self) -> list[str]:
        out = [f"{self.root}: {self.dataset} {self.kind.replace('_', '-')} layout"]
        out += [f"  {k}: {v}" for k, v in self.counts.items()]
        out += [f"  note: {n}" for n in self.notes]
        out += [f"{p}: {m}" for p, m in self.problems]
        out.append("OK" if self.ok else f"{len(self.problems)} problem(s)")
        return out


def _png(path: Path, bit_depth: int, channels: Optional[tuple[int, ...]] = None) -> kfiles.PngInfo:
    info = kfiles.read_png_info(path)
    if info.bit_depth != bit_depth or (channels is not None and info.channels not in channels):
        raise DataError(f"expected a {bit_depth}-bit PNG with {channels} channel(s), got {info.bit_depth}-bit "
                        f"with {info.channels}", path)
    return info


def _velodyne_size(path: Path) -> None:
    if not path.is_file():
        raise DataError("file not found", path)
    size = path.stat().st_size
    if size % 16 or size == 0:
        raise DataError(f"size {size} bytes is not a positive multiple of 16 (4 float32 a point): truncated?", path)


def _check_object(root: Path, rep: CheckReport) -> None:
    lay = layouts.ObjectLayout(root)
    for split in ("train", "val", "trainval", "test"):
        split_file = lay.split_file(split)
        subset = root / lay.SUBSETS[split]
        if not split_file.is_file() or not subset.is_dir():
            continue
        listed = rep.attempt(lambda s=split: lay.split_ids(s))
        if listed is None:
            continue
        have = {f.frame_id for f in lay.frames(split)}
        rep.counts[f"{split}: frames with files"] = sum(1 for i in listed if i in have)
        rep.counts[f"{split}: listed without files"] = sum(1 for i in listed if i not in have)
    for subset in ("training", "testing"):
        if not (root / subset).is_dir():
            continue
        split = "train" if subset == "training" else "test"
        ids = lay.ids_on_disk(split)
        rep.counts[f"{subset}: frames on disk"] = len(ids)
        for fid in ids:
            f = lay.frame(split, fid)
            rep.attempt(lambda f=f: kcalib.read_object_calib(f.calib))
            rep.attempt(lambda f=f: _velodyne_size(f.velodyne))
            info = rep.attempt(lambda f=f: _png(f.image_2, 8, (3, 4)))
            size = (info.width, info.height) if info else None
            if f.image_3.exists():
                rep.attempt(lambda f=f, size=size: _same_size(f.image_3, size))
            if f.label_2 is not None:
                if f.label_2.is_file():
                    rep.attempt(lambda f=f: kfiles.read_labels(f.label_2, allow_score=False))
                else:
                    rep.problems.append((str(f.label_2), "label file missing"))
    det_dir = root / "rgb_detections"
    if det_dir.is_dir():
        for det in list_files(det_dir, "*.txt"):
            dets = rep.attempt(lambda det=det: kfiles.read_rgb_detections(det))
            if dets is not None:
                rep.counts[f"2D detections in {det.name}"] = len(dets)


def _same_size(path: Path, size: Optional[tuple[int, int]], bit_depth: int = 8,
               channels: Optional[tuple[int, ...]] = (3, 4)) -> None:
    info = _png(path, bit_depth, channels)
    if size is not None and (info.width, info.height) != size:
        raise DataError(f"size {info.width}x{info.height} differs from its frame's {size[0]}x{size[1]}", path)


def _check_depth(root: Path, rep: CheckReport) -> None:
    lay = layouts.DepthCompletionLayout(root)
    for split in lay.SPLITS:
        if not (root / split).is_dir():
            continue
        frames = rep.attempt(lambda s=split: lay.frames(s))
        if frames is None:
            continue
        rep.counts[f"{split}: frames"] = len(frames)
        rep.counts[f"{split}: with groundtruth"] = sum(f.groundtruth is not None for f in frames)
        calibs = set()
        for f in frames:
            try:
                info = _png(f.sparse, 16, (1,))
            except DataError as e:
                rep.problems.append((e.path or str(f.sparse), e.message))
                continue
            size = (info.width, info.height)
            for p in (f.groundtruth, f.dense):
                if p is not None:
                    rep.attempt(lambda p=p, size=size: _same_size(p, size, 16, (1,)))
            rep.attempt(lambda f=f, size=size: _same_size(f.rgb, size))
            if f.calib is not None:
                calibs.add(f.calib)
        for c2c, v2c in sorted(calibs):
            rep.attempt(lambda c2c=c2c, v2c=v2c: kcalib.read_raw_calib(c2c, v2c))


def _check_poses(path: Path, expected: Optional[int]) -> None:
    pf = kfiles.read_poses(path)
    if expected is not None and pf.frame_ids[-1] + 1 != expected:
        raise DataError(f"{len(pf.poses)} poses (last frame {pf.frame_ids[-1]}) but the sequence has {expected} "
                        "frames", path)


def _check_odometry(root: Path, rep: CheckReport) -> None:
    lay = layouts.OdometryLayout(root)
    seqs = lay.sequences()
    rep.counts["sequences"] = len(seqs)
    frames_per_seq: dict[str, int] = {}
    for seq in seqs:
        sq = rep.attempt(lambda seq=seq: lay.sequence(seq))
        if sq is None:
            continue
        rep.attempt(lambda sq=sq: kcalib.read_odometry_calib(sq.calib))
        n = sq.frame_count(2) or sq.frame_count(0)
        frames_per_seq[seq] = n
        rep.counts[f"sequence {seq}: frames"] = n
        if sq.times.is_file():
            rep.attempt(lambda sq=sq, n=n: _times_rows(sq.times, n))
        else:
            rep.problems.append((str(sq.times), "times.txt missing"))
        for cam in (2, 3):
            d = sq.image_dir(cam)
            if d.is_dir():
                pngs = list_files(d, "*.png")
                if len(pngs) != n:
                    rep.problems.append((str(d), f"{len(pngs)} images, expected {n}"))
                if pngs:
                    rep.attempt(lambda p=pngs[0]: _png(p, 8, (1, 3, 4)))
        if sq.velodyne_dir.is_dir():
            for b in list_files(sq.velodyne_dir, "*.bin"):
                rep.attempt(lambda b=b: _velodyne_size(b))
    poses = lay.pose_files()
    rep.counts["pose files"] = len(poses)
    for p in poses:
        expected = frames_per_seq.get(p.stem) or None
        rep.attempt(lambda p=p, e=expected: _check_poses(p, e))


def _times_rows(path: Path, n: int) -> None:
    t = kfiles.read_times(path)
    if n and len(t) != n:
        raise DataError(f"{len(t)} timestamps, expected {n} (one per frame)", path)


def _check_raw(root: Path, rep: CheckReport) -> None:
    """Each drive's calibration pair by its keys, scans by size, images by their header (one size per drive);
    frames with an image but no scan (or the reverse) are counted and noted, not problems."""
    lay = layouts.RawLayout(root)
    drives = lay.drives()
    rep.counts["drives"] = len(drives)
    for drive in drives:
        frames = rep.attempt(lambda d=drive: lay.frames(d))
        if frames is None:
            continue
        rep.attempt(lambda d=drive: kcalib.read_raw_calib(*lay.calib(d)))
        rep.counts[f"{drive.name}: frames"] = len(frames)
        no_scan = [f for f in frames if not f.velodyne.is_file()]
        no_image = [f for f in frames if not f.image.is_file()]
        if no_scan or no_image:
            rep.counts[f"{drive.name}: without a scan"] = len(no_scan)
            rep.counts[f"{drive.name}: without an image"] = len(no_image)
            rep.notes.append(f"{drive.name}: {len(no_scan) + len(no_image)} frame(s) lack an image or a scan "
                             f"(e.g. {(no_scan or no_image)[0].missing[0]}); pipeline complete skips them")
        size = None
        for f in frames:
            if f.velodyne.is_file():
                rep.attempt(lambda f=f: _velodyne_size(f.velodyne))
            if f.image.is_file():
                if size is None:
                    info = rep.attempt(lambda f=f: _png(f.image, 8, (1, 3, 4)))
                    size = (info.width, info.height) if info else None
                else:
                    rep.attempt(lambda f=f, size=size: _same_size(f.image, size, 8, (1, 3, 4)))


CHECKERS = {"object": _check_object, "depth_completion": _check_depth, "odometry": _check_odometry,
            "raw": _check_raw}


def check_tree(path: PathLike) -> list[CheckReport]:
    """Check the KITTI tree at ``path``: one layout, or a root holding several (``object/``, ...)."""
    root = Path(path)
    if not root.is_dir():
        raise DataError("not a folder", root)
    try:
        kinds = [(layouts.detect_layout(root), root)]
    except DataError:
        kinds = []
        for kind in CHECKERS:
            sub = root / kind
            if sub.is_dir():
                kinds.append((layouts.detect_layout(sub), sub))
        if not kinds:
            raise
    reports = []
    for kind, p in kinds:
        rep = CheckReport(root=p, kind=kind)
        CHECKERS[kind](p, rep)
        reports.append(rep)
    return reports
