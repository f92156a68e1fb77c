"""The two NYUv2 layouts users hold: which one a path is, and its frames per split.

- ``labelled``: ``nyu_depth_v2_labeled.mat`` (1449 frames), given as the file itself (any ``.mat``) or as a
  folder holding it. Its splits are the paper's 2:1: ``train`` the first two thirds of the frames (in file
  order), ``test`` the last third (:func:`labelled_split`);
- ``ma_h5``: Ma's ``nyudepthv2/`` folder, holding ``train/`` and / or ``val/``, each with ``<scene>/<n>.h5``
  files; its splits are those folders, frames sorted by scene name, then by the number ``n``.

Listing reads names only, except the labelled file's frame count (its datasets' shapes).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Literal, Optional

from pipeline.errors import DataError
from pipeline.fsutil import is_listed, list_files
from pipeline.nyu import files

PathLike = os.PathLike | str
NyuLayoutKind = Literal["labelled", "ma_h5"]

LABELLED_NAME = "nyu_depth_v2_labeled.mat"
MA_SPLITS = ("train", "val")
LABELLED_SPLITS = ("train", "test")


@dataclass(frozen=True)
class NyuFrame:
    """One NYUv2 frame: ``name`` unique within its split (``<scene>/<n>`` or the 0-based ``<index>`` padded to
    4 digits), the file holding it, and its ``index`` in that file (labelled .mat) or None (Ma's .h5)."""

    split: str
    name: str
    path: Path
    index: Optional[int] = None

    def read(self) -> files.RgbDepth:
        """RGB (480, 640, 3) uint8 and depth (480, 640) float32 m of this frame."""
        return files.read_frame(self.path, self.index)


def labelled_split(n_frames: int) -> dict[str, range]:
    """The paper's 2:1 split of ``n_frames`` labelled frames: ``train`` the first floor(2 n / 3), ``test`` the
    rest (966 / 483 of 1449), as 0-based frame indices."""
    if n_frames < 0:
        raise ValueError(f"n_frames must be >= 0, got {n_frames}")
    n_train = (2 * n_frames) // 3
    return {"train": range(0, n_train), "test": range(n_train, n_frames)}


def _ma_scene_files(split_dir: Path) -> tuple[list[tuple[str, int, Path]], list[Path]]:
    """``<scene>/<n>.h5`` files of a split folder as (scene, n, path), and the .h5 files not so named."""
    frames, other = [], []
    for scene in sorted(p for p in split_dir.iterdir() if p.is_dir() and is_listed(p)):
        for h5 in list_files(scene, "*.h5"):
            if h5.stem.isdigit():
                frames.append((scene.name, int(h5.stem), h5))
            else:
                other.append(h5)
    frames.sort(key=lambda t: (t[0], t[1]))
    return frames, other


def _has_ma_frame(split_dir: Path) -> bool:
    if not split_dir.is_dir():
        return False
    return any(h5.stem.isdigit() for h5 in split_dir.glob("*/*.h5"))


def detect_nyu_layouts(path: PathLike) -> list[NyuLayoutKind]:
    """Which NYUv2 layouts ``path`` holds (names only): ``labelled`` for a ``.mat`` file or a folder holding
    ``nyu_depth_v2_labeled.mat``; ``ma_h5`` for a folder whose ``train/`` or ``val/`` holds ``<scene>/<n>.h5``.
    Empty when none (a KITTI depth-completion tree, with its own ``train/`` and ``val/``, holds no .h5)."""
    p = Path(path)
    if p.is_file():
        return ["labelled"] if p.suffix.lower() == ".mat" else []
    if not p.is_dir():
        return []
    kinds: list[NyuLayoutKind] = []
    if (p / LABELLED_NAME).is_file():
        kinds.append("labelled")
    if any(_has_ma_frame(p / s) for s in MA_SPLITS):
        kinds.append("ma_h5")
    return kinds


class NyuLayout:
    """A NYUv2 layout at ``path``; ``kind`` picks one where a folder holds both."""

    def __init__(self, path: PathLike, kind: Optional[NyuLayoutKind] = None):
        p = Path(path)
        kinds = detect_nyu_layouts(p)
        if not kinds:
            raise DataError(f"no NYUv2 layout recognised (expected a .mat file, a folder holding {LABELLED_NAME}, "
                            "or train/ or val/ with <scene>/<n>.h5 files)", p)
        if kind is None:
            if len(kinds) > 1:
                raise DataError(f"holds both NYUv2 layouts ({', '.join(kinds)}): choose one", p)
            kind = kinds[0]
        elif kind not in kinds:
            raise DataError(f"no NYUv2 {kind} layout here", p)
        self.kind: NyuLayoutKind = kind
        self.root = p
        self.mat: Optional[Path] = None
        if kind == "labelled":
            self.mat = p if p.is_file() else p / LABELLED_NAME

    @property
    def splits(self) -> tuple[str, ...]:
        """``("train", "test")`` for the labelled file; those of ``train/``, ``val/`` present for Ma's."""
        if self.kind == "labelled":
            return LABELLED_SPLITS
        return tuple(s for s in MA_SPLITS if (self.root / s).is_dir())

    @cached_property
    def labelled_frames(self) -> int:
        """Frame count of the labelled file (its shapes checked; DataError for a bad file)."""
        if self.mat is None:
            raise ValueError("not a labelled layout")
        return files.labelled_frame_count(self.mat)

    def frames(self, split: str) -> list[NyuFrame]:
        """Frames of ``split``: the labelled file's 2:1 part in file order, or Ma's by scene, then number."""
        if split not in self.splits:
            raise DataError(f"no split '{split}' (this {self.kind} layout has: {', '.join(self.splits)})",
                            self.root)
        if self.kind == "labelled":
            n = self.labelled_frames
            return [NyuFrame(split, f"{i:04d}", Path(self.mat), i) for i in labelled_split(n)[split]]
        found, _ = _ma_scene_files(self.root / split)
        return [NyuFrame(split, f"{scene}/{h5.stem}", h5) for scene, _, h5 in found]

    def unlisted(self, split: str) -> list[Path]:
        """Ma's layout: the .h5 files in ``split``'s scene folders whose name is not a number (not frames)."""
        if self.kind != "ma_h5" or split not in self.splits:
            return []
        return _ma_scene_files(self.root / split)[1]
