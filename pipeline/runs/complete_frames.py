"""Complete one's own frames (``pipeline complete``): one frame, or every frame of a KITTI tree, into depth PNGs.

Four depth maps per frame, each a KITTI uint16 depth PNG (metres x 256, 0 = no value), written atomically:
``sparse`` (the scan projected into camera 2 with :func:`pipeline.kitti.geometry.project_scan`, or the sparse PNG
given), ``pseudo`` (IP-Basic's pseudo depth of it), ``dense`` and ``dense_pp`` (the DenseLiDAR unit's prediction
without / with post-processing against the pseudo depth, the paper's dynamic thresholds). ``sparse`` and
``pseudo`` need no network; the unit is loaded (once per process, through
:func:`pipeline.completion.backends.load_completer`) only when ``dense`` or ``dense_pp`` is asked for.

Output layouts below ``out``:

- one frame: ``<out>/{sparse,pseudo,dense,dense_pp}.png``;
- object split (``training`` / ``testing``): ``<out>/<split>/{sparse,pseudo,dense,dense_pp}/<id>.png``;
- odometry sequence: ``<out>/sequences/<XX>/{sparse,pseudo,dense,dense_pp}/<NNNNNN>.png``;
- depth-completion drive (its ``proj_depth/velodyne_raw/image_02`` PNGs are the sparse input):
  ``<out>/<drive>/proj_depth/{velodyne_raw,pseudo,dense,dense_pp}/image_02/<frame>.png``, KITTI's own layout
  (``velodyne_raw`` is the sparse map re-written);
- KITTI raw drive (``<date>/<date>_drive_<NNNN>_sync/{image_02,velodyne_points}/data/``, the calibration
  ``calib_{cam_to_cam,velo_to_cam}.txt`` in the date folder or the drive folder): the same depth-completion layout,
  ``velodyne_raw`` being the scan projected with P_rect_02 @ R_rect_00 @ Tr_velo_to_cam as the benchmark's. Frames
  with an image but no scan (or the reverse) are skipped and counted in :attr:`TreeResult.skipped`.

A tree goes through two :class:`~pipeline.stages.FrameStage` caches in ``<out>/.complete/{lidar,network}/``
(``lidar``: sparse and pseudo; ``network``: dense and dense_pp, whose identity holds the weights' sha256, the
backend and the device). A rerun skips every frame whose record matches its input files and whose outputs exist;
a killed run leaves only complete PNGs (and hidden temporaries, removed by the next run).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from pipeline.errors import DataError
from pipeline.stages import FrameStage, Shard

KINDS = ("sparse", "pseudo", "dense", "dense_pp")
NETWORK_KINDS = ("dense", "dense_pp")
STAGE_GROUPS = {"lidar": ("sparse", "pseudo"), "network": NETWORK_KINDS}
STAGES_DIR = ".complete"
OBJECT_SPLITS = {"training": "trainval", "testing": "test"}  # folder -> the ObjectLayout split that reads it
DRIVE_SPLITS = ("train", "val")


# ----------------------------------------------------------------------------------------- one frame's files
@dataclass(frozen=True)
class FrameSpec:
    """One frame to complete: its image, where its sparse depth comes from, where its maps go.

    The sparse depth is either ``scan`` (Velodyne ``.bin``) projected with ``calib`` (``calib_format``: object or
    odometry file; ``raw``: ``calib`` is ``calib_cam_to_cam.txt`` and ``calib_velo_to_cam`` its partner), or the
    depth PNG ``sparse``. The map of ``kind`` goes to ``out_dir / rel`` with ``{kind}``
    replaced by the kind's folder name (``sparse_name`` for the sparse map).
    """

    key: str
    image: str
    out_dir: str
    rel: str
    scan: Optional[str] = None
    calib: Optional[str] = None
    calib_format: str = "object"
    sparse: Optional[str] = None
    sparse_name: str = "sparse"
    calib_velo_to_cam: Optional[str] = None

    def output(self, kind: str) -> Path:
        return Path(self.out_dir) / self.rel.replace("{kind}", self.sparse_name if kind == "sparse" else kind)

    def sources(self) -> list[Path]:
        """The files the frame's maps are made from (image first)."""
        rest = [self.sparse] if self.sparse is not None else [self.scan, self.calib]
        if self.sparse is None and self.calib_velo_to_cam is not None:
            rest.append(self.calib_velo_to_cam)
        return [Path(self.image)] + [Path(p) for p in rest]


def frame_calib(spec: FrameSpec):
    """The :class:`~pipeline.kitti.calib.Calib` of a frame: its one calib file, or a raw drive's pair."""
    from pipeline.kitti.calib import read_frame_calib, read_raw_calib

    if spec.calib_format == "raw":
        return read_raw_calib(spec.calib, spec.calib_velo_to_cam)
    return read_frame_calib(spec.calib, spec.calib_format)


def image_shape(path: os.PathLike | str) -> tuple[int, int]:
    """(H, W) of an image: from a PNG's header (no decoding), else by decoding it."""
    from pipeline.kitti.files import read_image, read_png_info

    if Path(path).suffix.lower() == ".png":
        info = read_png_info(path)
        return info.height, info.width
    return read_image(path).shape[:2]


def frame_sparse(spec: FrameSpec, shape: tuple[int, int]) -> np.ndarray:
    """The frame's sparse depth (H, W) float32 [m] for an image of ``shape`` (DataError naming a file that
    disagrees)."""
    from pipeline.kitti.files import read_depth_png, read_velodyne
    from pipeline.kitti.geometry import project_scan

    if spec.sparse is not None:
        sparse = read_depth_png(spec.sparse)
        if sparse.shape != tuple(shape):
            raise DataError(f"sparse depth is {sparse.shape[1]}x{sparse.shape[0]} but the image {spec.image} is "
                            f"{shape[1]}x{shape[0]}", spec.sparse)
        return sparse
    if spec.scan is None or spec.calib is None:
        raise ValueError("a frame needs a sparse PNG, or a scan and its calibration")
    return project_scan(read_velodyne(spec.scan), frame_calib(spec), shape)


def frame_maps(spec: FrameSpec, kinds: Sequence[str], completer=None, K: Optional[np.ndarray] = None
               ) -> dict[str, np.ndarray]:
    """The maps of ``kinds`` of one frame, (H, W) float32 [m]; ``completer`` (needed for dense / dense_pp) is
    called with ``K`` through ``complete(rgb, sparse, K)`` when ``K`` is given."""
    from pipeline.kitti.files import read_image

    network = any(k in NETWORK_KINDS for k in kinds)
    if network and completer is None:
        raise ValueError("dense / dense_pp need a completer")
    rgb = read_image(spec.image) if network else None
    sparse = frame_sparse(spec, rgb.shape[:2] if rgb is not None else image_shape(spec.image))
    maps = {"sparse": sparse}
    if network:
        res = completer.complete(rgb, sparse, K) if K is not None else completer(rgb, sparse)
        maps.update(pseudo=res.inputs.pseudo, dense=res.dense, dense_pp=res.dense_pp)
    elif "pseudo" in kinds:
        from pipeline.completion.pseudo_depth import pseudo_depth

        maps["pseudo"] = pseudo_depth(sparse)
    return {k: maps[k] for k in kinds}


# ----------------------------------------------------------------------------------------- the unit
def resolve_weights(weights: Optional[os.PathLike | str], backend: str = "torch") -> Path:
    """``weights``, or the shipped checkpoint (``completion_default.pt``; ``.onnx`` beside it for onnxruntime);
    DataError naming it when it does not exist."""
    from pipeline.runs.depth_maps import SHIPPED_COMPLETION_WEIGHTS

    if weights is not None:
        path = Path(weights)
    else:
        path = SHIPPED_COMPLETION_WEIGHTS if backend == "torch" else SHIPPED_COMPLETION_WEIGHTS.with_suffix(".onnx")
    if not path.is_file():
        raise DataError("completion weights not found (give --weights FILE)", path)
    return path


def check_kinds(kinds: Sequence[str]) -> tuple[str, ...]:
    bad = [k for k in kinds if k not in KINDS]
    if bad or not kinds:
        raise ValueError(f"kinds must be a non-empty subset of {', '.join(KINDS)}, got {list(kinds)}")
    return tuple(k for k in KINDS if k in kinds)  # canonical order, no repeats


def write_maps(spec: FrameSpec, maps: dict[str, np.ndarray]) -> dict[str, float]:
    """Write each map atomically; return each map's density (share of pixels > 0)."""
    from pipeline.kitti.files import write_depth_png

    for kind, depth in maps.items():
        write_depth_png(spec.output(kind), depth)
    return {kind: float((depth > 0).mean()) for kind, depth in maps.items()}


# ----------------------------------------------------------------------------------------- one frame
@dataclass(frozen=True)
class FrameResult:
    """What :func:`complete_frame` wrote: each kind's PNG and density, and the intrinsics K (3, 3) [px] or None."""

    paths: dict
    density: dict
    K: Optional[np.ndarray]


def complete_frame(image: os.PathLike | str, out: os.PathLike | str, kinds: Sequence[str] = KINDS, *,
                   scan: Optional[os.PathLike | str] = None, sparse: Optional[os.PathLike | str] = None,
                   calib: Optional[os.PathLike | str] = None, calib_format: str = "object",
                   K: Optional[np.ndarray] = None, weights: Optional[os.PathLike | str] = None,
                   backend: str = "torch", device: str = "auto") -> FrameResult:
    """Complete one frame into ``<out>/<kind>.png``.

    The sparse depth is ``scan`` projected into camera 2 with ``calib``, or the depth PNG ``sparse``. ``K`` (3, 3)
    comes from ``calib``'s P2 or is given (a camera without KITTI calibration); the unit does not use it (see
    :meth:`pipeline.completion.infer.Completer.complete`). No network is loaded unless ``kinds`` holds dense or
    dense_pp.
    """
    kinds = check_kinds(kinds)
    if (scan is None) == (sparse is None):
        raise DataError("give one sparse source: a scan (with its calibration) or a sparse depth PNG")
    if scan is not None and calib is None:
        raise DataError("a scan needs its calibration (--calib) to be projected into the image", scan)
    if calib is not None and K is not None:
        raise DataError("give the calibration or the intrinsics, not both", calib)
    if calib is not None:
        from pipeline.kitti.calib import read_frame_calib

        K = read_frame_calib(calib, calib_format).P[2][:, :3].copy()
    spec = FrameSpec("frame", str(image), str(out), "{kind}.png", scan=None if scan is None else str(scan),
                     calib=None if calib is None else str(calib), calib_format=calib_format,
                     sparse=None if sparse is None else str(sparse))
    for p in spec.sources():
        if not p.is_file():
            raise DataError("file not found", p)
    completer = None
    if any(k in NETWORK_KINDS for k in kinds):
        from pipeline.completion.backends import cached_completer

        completer = cached_completer(resolve_weights(weights, backend), backend, device)
    maps = frame_maps(spec, kinds, completer, K)
    density = write_maps(spec, maps)
    return FrameResult({k: spec.output(k) for k in kinds}, density, K)


# ----------------------------------------------------------------------------------------- trees
@dataclass(frozen=True)
class Tree:
    """The frames of a KITTI tree to complete: which layout, the layout's root (in the stages' identity, so that a
    tree and one of its folders share one cache), the frames, and for each frame left out because its image or scan
    is missing the first missing file."""

    layout: str
    root: Path
    frames: list
    skipped: tuple = ()


def _split_list(splits: Optional[Sequence[str]], allowed: Optional[Sequence[str]], default: Sequence[str],
                what: str, path: Path) -> list[str]:
    if not splits:
        return list(default)
    if allowed is not None:
        bad = [s for s in splits if s not in allowed]
        if bad:
            raise DataError(f"unknown {what} {', '.join(bad)} (known: {', '.join(allowed)})", path)
    return list(splits)


def object_frames(root: Path, out: Path, splits: Optional[Sequence[str]] = None) -> list[FrameSpec]:
    """Every frame of the object tree's ``training`` / ``testing`` folders with a calib file, a scan and an image."""
    from pipeline.kitti.layouts import ObjectLayout

    lay = ObjectLayout(root)
    present = [s for s in OBJECT_SPLITS if (Path(root) / s).is_dir()]
    out_frames = []
    for folder in _split_list(splits, present, present, "object split", Path(root)):
        split = OBJECT_SPLITS[folder]
        for fid in lay.ids_on_disk(split):
            f = lay.frame(split, fid)
            if not (f.velodyne.is_file() and f.image_2.is_file()):
                continue
            out_frames.append(FrameSpec(f"{folder}/{fid}", str(f.image_2), str(out), f"{folder}/{{kind}}/{fid}.png",
                                        scan=str(f.velodyne), calib=str(f.calib), calib_format="object"))
    return out_frames


def odometry_frames(root: Path, out: Path, splits: Optional[Sequence[str]] = None) -> list[FrameSpec]:
    """Every camera-2 image of the sequences (all, or ``splits``), with its scan ``velodyne/<NNNNNN>.bin``."""
    from pipeline.fsutil import list_files
    from pipeline.kitti.layouts import OdometryLayout

    lay = OdometryLayout(root)
    out_frames = []
    for seq in _split_list(splits, None, lay.sequences(), "sequence", Path(root)):
        s = lay.sequence(seq)
        if not s.image_dir(2).is_dir():
            raise DataError("sequence has no image_2 folder", s.image_dir(2))
        for img in list_files(s.image_dir(2), "*.png"):
            out_frames.append(FrameSpec(f"{seq}/{img.stem}", str(img), str(out),
                                        f"sequences/{seq}/{{kind}}/{img.stem}.png",
                                        scan=str(s.velodyne_dir / f"{img.stem}.bin"), calib=str(s.calib),
                                        calib_format="odometry"))
    return out_frames


def drive_frames(root: Path, out: Path, splits: Optional[Sequence[str]] = None,
                 drive: Optional[str] = None) -> list[FrameSpec]:
    """Every frame of the depth-completion tree's drives (``train`` / ``val``; one ``drive`` if given)."""
    from pipeline.kitti.layouts import DepthCompletionLayout

    lay = DepthCompletionLayout(root)
    present = [s for s in DRIVE_SPLITS if (Path(root) / s).is_dir()]
    out_frames = []
    for split in _split_list(splits, DRIVE_SPLITS, present, "depth-completion split", Path(root)):
        for f in lay.frames(split):
            drive_name, frame = f.name.split("/", 1)
            if drive is not None and drive_name != drive:
                continue
            out_frames.append(FrameSpec(f"{split}/{f.name}", str(f.rgb), str(out),
                                        f"{drive_name}/proj_depth/{{kind}}/{lay.camera}/{frame}.png",
                                        sparse=str(f.sparse), sparse_name="velodyne_raw"))
    return out_frames


def _raw_drives(lay, splits: Optional[Sequence[str]], path: Path) -> list[Path]:
    """The raw drives to complete: all, or those of ``splits`` (folder names or 4-digit drive numbers)."""
    drives = lay.drives()
    if not splits:
        return drives
    chosen, bad = [], []
    for s in splits:
        hit = [d for d in drives if s in (d.name, _drive_number(d.name))]
        chosen += [d for d in hit if d not in chosen]
        if not hit:
            bad.append(s)
    if bad:
        raise DataError(f"unknown raw drive {', '.join(bad)} (known: {', '.join(d.name for d in drives)})", path)
    return sorted(chosen)


def _drive_number(name: str) -> Optional[str]:
    m = re.search(r"_drive_(\d{4})_sync$", name)
    return m.group(1) if m else None


def raw_frames(root: Path, out: Path, splits: Optional[Sequence[str]] = None
               ) -> tuple[list[FrameSpec], tuple[Path, ...]]:
    """Every frame of the raw drives below ``root`` (all, or ``splits``) with an image and a scan, into the
    depth-completion layout; and for each frame lacking one of them, the first missing file. Each drive's
    calibration is read once here, so that a missing file or key stops the run before any frame."""
    from pipeline.kitti.calib import read_raw_calib
    from pipeline.kitti.layouts import RawLayout

    lay = RawLayout(root)
    out_frames, skipped = [], []
    for drive in _raw_drives(lay, splits, Path(root)):
        c2c, v2c = lay.calib(drive)
        read_raw_calib(c2c, v2c)
        for f in lay.frames(drive):
            if f.missing:
                skipped.append(f.missing[0])
                continue
            out_frames.append(FrameSpec(f.name, str(f.image), str(out),
                                        f"{f.drive}/proj_depth/{{kind}}/{lay.camera}/{f.frame}.png",
                                        scan=str(f.velodyne), calib=str(c2c), calib_velo_to_cam=str(v2c),
                                        calib_format="raw", sparse_name="velodyne_raw"))
    return out_frames, tuple(skipped)


def find_tree(data: os.PathLike | str, out: os.PathLike | str, splits: Optional[Sequence[str]] = None) -> Tree:
    """The frames of ``data``: an object tree or one of its ``training`` / ``testing`` folders, an odometry tree or
    one ``sequences/XX`` folder, a depth-completion tree or one ``<split>/<drive>_sync`` folder, or KITTI raw: one
    ``<date>_drive_<NNNN>_sync`` folder, a date folder or a folder of date folders."""
    from pipeline.kitti.layouts import RawLayout, detect_layout

    p, out = Path(data), Path(out)
    if not p.is_dir():
        raise DataError("not a folder", p)

    def narrowed(one: str) -> list[str]:
        if splits and list(splits) != [one]:
            raise DataError(f"--data names {one} only; --split {','.join(splits)} does not match it", p)
        return [one]

    if (p / "proj_depth").is_dir():  # one drive of a depth-completion tree
        split = p.parent.name
        return Tree("depth_completion", p.parent.parent, drive_frames(p.parent.parent, out, narrowed(split), drive=p.name))
    if p.name in OBJECT_SPLITS and (p / "calib").is_dir():
        return Tree("object", p.parent, object_frames(p.parent, out, narrowed(p.name)))
    if p.parent.name == "sequences" and (p / "calib.txt").is_file():
        return Tree("odometry", p.parent.parent, odometry_frames(p.parent.parent, out, narrowed(p.name)))
    if RawLayout.is_drive(p):  # one raw drive
        if splits and any(s not in (p.name, _drive_number(p.name)) for s in splits):
            raise DataError(f"--data names {p.name} only; --split {','.join(splits)} does not match it", p)
        return Tree("raw", RawLayout(p).base, *raw_frames(p, out))
    layout = detect_layout(p)
    if layout == "raw":  # a date folder or a folder of dates; the root above the dates is the same for all three
        return Tree(layout, RawLayout(p).base, *raw_frames(p, out, splits))
    read = {"object": object_frames, "odometry": odometry_frames, "depth_completion": drive_frames}[layout]
    return Tree(layout, p, read(p, out, splits))


@dataclass(frozen=True)
class CompleteJob:
    """Compute and write one stage group's maps of a frame (picklable for worker processes)."""

    kinds: tuple
    weights: Optional[str] = None
    backend: str = "torch"
    device: str = "auto"

    def key(self, spec: FrameSpec) -> str:
        return spec.key

    def inputs(self, spec: FrameSpec) -> list[Path]:
        return spec.sources()

    def outputs(self, spec: FrameSpec) -> list[Path]:
        return [spec.output(k) for k in self.kinds]

    def __call__(self, spec: FrameSpec) -> dict:
        network = any(k in NETWORK_KINDS for k in self.kinds)
        from pipeline.completion.backends import cached_completer

        completer = cached_completer(self.weights, self.backend, self.device) if network else None
        return write_maps(spec, frame_maps(spec, self.kinds, completer))


@dataclass(frozen=True)
class TreeResult:
    """What :func:`complete_tree` did: the layout, the frame count (all shards), frames computed by this call per
    stage group, whether every frame of every asked map is done, each kind's mean density over done frames, and
    for each frame skipped because its image or scan is missing (raw drives), the first missing file."""

    layout: str
    out: Path
    frames: int
    computed: dict
    complete: bool
    density: dict
    skipped: tuple = ()


def complete_tree(data: os.PathLike | str, out: os.PathLike | str, kinds: Sequence[str] = KINDS, *,
                  splits: Optional[Sequence[str]] = None, weights: Optional[os.PathLike | str] = None,
                  backend: str = "torch", device: str = "auto", workers: int = 1, shard: Shard = Shard(),
                  progress: bool = True) -> TreeResult:
    """Complete every frame of the KITTI tree ``data`` into ``out`` (the layouts of the module docstring).

    Cached and resumable per frame; ``workers`` processes, this ``shard``'s frames only. The network is loaded
    (and the weights read) only when ``kinds`` holds dense or dense_pp.
    """
    from pipeline.fsutil import remove_stale_temporaries

    kinds = check_kinds(kinds)
    out = Path(out)
    tree = find_tree(data, out, splits)
    if not tree.frames:
        lacking = f" ({len(tree.skipped)} lack an image or a scan, e.g. {tree.skipped[0]})" if tree.skipped else ""
        raise DataError(f"no frames to complete in this {tree.layout.replace('_', '-')} tree{lacking}", data)
    remove_stale_temporaries(out)  # hidden temporaries a killed run left beside the maps
    computed, density, complete = {}, {}, True
    for group, members in STAGE_GROUPS.items():
        chosen = tuple(k for k in members if k in kinds)
        if not chosen:
            continue
        stage_dir = out / STAGES_DIR / group
        if group == "network":
            w = resolve_weights(weights, backend)
            job = CompleteJob(chosen, str(w), backend, device)
            stage = FrameStage(f"complete-{group}", stage_dir, tree.root, weights=[w],
                               settings={"backend": backend, "device": device, "pp": "dynamic"})
        else:
            job = CompleteJob(chosen)
            stage = FrameStage(f"complete-{group}", stage_dir, tree.root, settings={"cam": 2})
        res = stage.run(job, tree.frames, key=job.key, inputs=job.inputs, outputs=job.outputs, workers=workers,
                        shard=shard, desc=f"complete ({', '.join(chosen)})", progress=progress)
        computed[group] = res.computed
        complete &= res.complete
        for kind in chosen:
            vals = [r[kind] for r in res.records.values() if kind in r]
            density[kind] = float(np.mean(vals)) if vals else None
    return TreeResult(tree.layout, out, len(tree.frames), computed, complete, density, tree.skipped)


__all__ = ["KINDS", "NETWORK_KINDS", "CompleteJob", "FrameResult", "FrameSpec", "Tree", "TreeResult",
           "complete_frame", "complete_tree", "find_tree", "frame_calib", "frame_maps", "raw_frames", "resolve_weights"]
