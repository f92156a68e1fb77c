"""``pipeline data check`` for NYUv2: recognise the labelled .mat or Ma's .h5 tree, check every file cheaply.

Cheap means: each HDF5 file is opened and its datasets' keys, shapes and dtypes read from metadata; no frame
is decoded. Counts are frames per split (and scenes for Ma's layout); problems are one line per bad file.
"""

from __future__ import annotations

import os
from pathlib import Path

from pipeline.kitti.check import CheckReport
from pipeline.nyu import files
from pipeline.nyu.layouts import NyuLayout, detect_nyu_layouts, labelled_split

PathLike = os.PathLike | str


def _check_labelled(lay: NyuLayout, rep: CheckReport) -> None:
    n = rep.attempt(lambda: files.labelled_frame_count(rep.root))
    if n is None:
        return
    rep.counts["frames"] = n
    for split, idx in labelled_split(n).items():
        rep.counts[f"{split}: frames"] = len(idx)


def _check_ma(lay: NyuLayout, rep: CheckReport) -> None:
    for split in lay.splits:
        frames = lay.frames(split)
        rep.counts[f"{split}: frames"] = len(frames)
        rep.counts[f"{split}: scenes"] = len({f.name.split("/")[0] for f in frames})
        for f in frames:
            rep.attempt(lambda f=f: files.check_ma_frame(f.path))
        stray = lay.unlisted(split)
        if stray:
            rep.notes.append(f"{split}: {len(stray)} .h5 file(s) without a numeric name ignored, e.g. {stray[0]}")


def is_nyu_layout(path: PathLike) -> bool:
    """True when ``path`` holds a NYUv2 layout (by names only; see :func:`detect_nyu_layouts`)."""
    return bool(detect_nyu_layouts(path))


def check_nyu(path: PathLike) -> list[CheckReport]:
    """Check the NYUv2 layout(s) at ``path``: one report per layout found (a folder may hold both)."""
    p = Path(path)
    reports = []
    for kind in detect_nyu_layouts(p) or [None]:
        lay = NyuLayout(p, kind)  # kind None: raises the "no NYUv2 layout recognised" error
        rep = CheckReport(root=lay.mat or lay.root, kind=lay.kind, dataset="NYUv2")
        (_check_labelled if lay.kind == "labelled" else _check_ma)(lay, rep)
        reports.append(rep)
    return reports
