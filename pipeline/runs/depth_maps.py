"""Depth maps for the downstream consumers, made in one place: sparse, pseudo, dense, dense + PP and dcu.

Detection (object frames) and SLAM (odometry frames) both need, per frame of camera 2, the sparse depth of the
scan, IP-Basic's pseudo depth, DenseLiDAR's prediction without / with post-processing and, as a baseline, the
single DCU's prediction. This module makes them once, as KITTI depth PNGs (metres x 256), through
:class:`pipeline.stages.FrameStage` caches. The maps come in four groups, each its own stage and folder below
the caller's root:

- ``sparse/sparse/<key>.png``: the scan projected into camera 2 (nearest return per pixel);
- ``pseudo/pseudo/<key>.png``: the pseudo depth of that sparse depth;
- ``completion/{dense,dense_pp}/<key>.png``: the DenseLiDAR unit's prediction and its post-processed version
  (one network pass gives both; the stage's identity holds the weights' sha256 and the PP settings);
- ``dcu/dcu/<key>.png``: the single-DCU baseline's prediction (all three of DenseLiDAR's designs off: raw sparse
  depth in, depth out, no post-processing), from its own checkpoint.

Each group's identity also holds the data root and the code version; each frame's record the fingerprint of
the files it read (scan, calibration, and the image for the network), so another tree, a re-rendered world or
other weights never reuse a map.

The completion checkpoint is chosen by :func:`completion_weights`: ``--weights`` of the command, else the
config's ``completion.weights``, else the shipped ``pipeline/weights/completion_default.pt``; the baseline's by
:func:`dcu_weights` (``completion.dcu_weights``, else the shipped ``pipeline/weights/completion_dcu.pt``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from pipeline.config.completion import CompletionConfig
from pipeline.errors import DataError
from pipeline.stages import FrameStage, Shard

DEPTH_KINDS = ("sparse", "pseudo", "dense", "dense_pp", "dcu")
COMPLETION_KINDS = ("dense", "dense_pp")
"""The kinds made by the DenseLiDAR unit."""
NETWORK_KINDS = (*COMPLETION_KINDS, "dcu")
"""The kinds made by a network (the DenseLiDAR unit or the single-DCU baseline)."""
GROUPS = {"sparse": ("sparse",), "pseudo": ("pseudo",), "completion": COMPLETION_KINDS, "dcu": ("dcu",)}
GROUP_OF = {k: g for g, kinds in GROUPS.items() for k in kinds}
NETWORK_GROUPS = ("completion", "dcu")
"""The groups made by a network pass over the image and the sparse depth."""
SHIPPED_COMPLETION_WEIGHTS = Path(__file__).resolve().parents[1] / "weights" / "completion_default.pt"
SHIPPED_DCU_WEIGHTS = SHIPPED_COMPLETION_WEIGHTS.with_name("completion_dcu.pt")


def completion_weights(cfg: CompletionConfig, override: Optional[Path] = None, *, must_exist: bool = True) -> Path:
    """The completion checkpoint: ``override`` (a command's ``--weights``), else ``cfg.weights``, else the shipped
    default; DataError naming it when it does not exist (and ``must_exist``)."""
    if override is not None:
        path = Path(override)
    elif cfg.weights:
        path = Path(cfg.weights)
    else:
        path = SHIPPED_COMPLETION_WEIGHTS
    if must_exist and not path.is_file():
        raise DataError("completion weights not found (train with `pipeline train completion` and pass --weights or "
                        "set completion.weights)", path)
    return path


def dcu_weights(cfg: CompletionConfig, *, must_exist: bool = True) -> Path:
    """The single-DCU baseline's checkpoint: ``cfg.dcu_weights``, else the shipped one; DataError naming it when
    it does not exist (and ``must_exist``)."""
    path = Path(cfg.dcu_weights) if cfg.dcu_weights else SHIPPED_DCU_WEIGHTS
    if must_exist and not path.is_file():
        raise DataError("single-DCU baseline weights not found (train them with `pipeline run ablation --variants "
                        "baseline` and set completion.dcu_weights)", path)
    return path


def network_weights(kind: str, cfg: CompletionConfig, override: Optional[Path] = None, *,
                    must_exist: bool = True) -> Path:
    """The checkpoint whose predictions are the maps of ``kind`` (one of :data:`NETWORK_KINDS`): the DenseLiDAR
    unit for ``dense`` / ``dense_pp`` (``override``: a command's ``--weights``), the baseline for ``dcu``."""
    if kind == "dcu":
        return dcu_weights(cfg, must_exist=must_exist)
    if kind in COMPLETION_KINDS:
        return completion_weights(cfg, override, must_exist=must_exist)
    raise ValueError(f"{kind!r} is not made by a network; those are {list(NETWORK_KINDS)}")


# ----------------------------------------------------------------------------------------- one frame
@dataclass(frozen=True)
class DepthItem:
    """One camera-2 frame: its output name, image, scan and calibration (``object`` or ``odometry`` file)."""

    key: str
    image: str
    scan: str
    calib: str
    calib_format: str  # "object" | "odometry"


def sparse_depth(item: DepthItem, shape: Optional[tuple[int, int]] = None) -> np.ndarray:
    """The scan of ``item`` projected into camera 2, (H, W) [m], 0 where no return (image size from its PNG)."""
    from pipeline.kitti.calib import read_frame_calib
    from pipeline.kitti.files import read_png_info, read_velodyne
    from pipeline.kitti.geometry import sparse_depth_from_scan

    if shape is None:
        info = read_png_info(item.image)
        shape = (info.height, info.width)
    calib = read_frame_calib(item.calib, item.calib_format)
    return sparse_depth_from_scan(read_velodyne(item.scan), calib, shape, cam=2)


@dataclass(frozen=True)
class DepthMapJob:
    """Write one group's maps of a frame (picklable for worker processes)."""

    root: str
    group: str
    weights: Optional[str] = None
    device: str = "auto"
    pp_mode: str = "dynamic"
    pp_threshold_m: float = 1.0

    @property
    def stage_dir(self) -> Path:
        return Path(self.root) / self.group

    def path(self, kind: str, key: str) -> Path:
        return map_folder(self.root, kind) / f"{key}.png"

    def key(self, item: DepthItem) -> str:
        return item.key

    def inputs(self, item: DepthItem) -> list[Path]:
        files = [Path(item.scan), Path(item.calib)]
        return files + [Path(item.image)] if self.group in NETWORK_GROUPS else files

    def outputs(self, item: DepthItem) -> list[Path]:
        return [self.path(k, item.key) for k in GROUPS[self.group]]

    def __call__(self, item: DepthItem) -> dict:
        """Compute and write this group's maps of ``item``; returns each map's density (share of pixels > 0)."""
        from pipeline.kitti.files import read_image, write_depth_png

        if self.group in NETWORK_GROUPS:
            from pipeline.completion.backends import cached_completer
            from pipeline.completion.postprocess import pp_threshold

            dense_pp = self.group == "completion"  # the baseline's maps are not post-processed
            rgb = read_image(item.image)
            res = cached_completer(self.weights, "torch", self.device)(
                rgb, sparse_depth(item, rgb.shape[:2]),
                pp_threshold=pp_threshold(self.pp_mode, self.pp_threshold_m) if dense_pp else None)
            maps = {"dense": res.dense, "dense_pp": res.dense_pp} if dense_pp else {"dcu": res.dense}
        elif self.group == "pseudo":
            from pipeline.completion.pseudo_depth import pseudo_depth

            maps = {"pseudo": pseudo_depth(sparse_depth(item))}
        else:
            maps = {"sparse": sparse_depth(item)}
        for kind, depth in maps.items():
            write_depth_png(self.path(kind, item.key), depth)
        return {kind: float((depth > 0).mean()) for kind, depth in maps.items()}


# ----------------------------------------------------------------------------------------- the stages
def map_folder(root: Path, kind: str) -> Path:
    """The folder below ``root`` that holds the maps of ``kind`` (``<group>/<kind>/<key>.png``)."""
    return Path(root) / GROUP_OF[kind] / kind


@dataclass(frozen=True)
class DepthMaps:
    """Where the maps of each kind lie once made: ``folder(kind) / <key>.png``; ``complete`` over all frames."""

    root: Path
    complete: bool
    density: dict

    def folder(self, kind: str) -> Path:
        return map_folder(self.root, kind)

    def path(self, kind: str, key: str) -> Path:
        return self.folder(kind) / f"{key}.png"


def depth_map_stage(group: str, root: Path, data_root: Path, cfg: CompletionConfig,
                    weights: Optional[Path] = None) -> tuple[FrameStage, DepthMapJob]:
    """The :class:`FrameStage` and job of one group of maps below ``root`` for the tree ``data_root``."""
    if group not in GROUPS:
        raise ValueError(f"unknown depth-map group {group!r}")
    if group in NETWORK_GROUPS:
        w = network_weights(GROUPS[group][0], cfg, weights)
        pp = (cfg.pp_mode, cfg.pp_threshold_m) if group == "completion" else ()
        job = DepthMapJob(str(root), group, str(w), cfg.device, *pp)
        settings = {"device": cfg.device, **({"pp": list(pp)} if pp else {})}
        return FrameStage(f"depth-{group}", job.stage_dir, data_root, weights=[w], settings=settings), job
    job = DepthMapJob(str(root), group)
    return FrameStage(f"depth-{group}", job.stage_dir, data_root), job


def ensure_depth_maps(items: Sequence[DepthItem], kinds: Sequence[str], root: Path, data_root: Path,
                      cfg: CompletionConfig, *, weights: Optional[Path] = None, workers: int = 1,
                      shard: Shard = Shard(), desc: str = "depth") -> DepthMaps:
    """Make the maps of ``kinds`` for ``items`` below ``root`` (cached; this shard's frames only).

    Returns where they lie, whether every frame of every asked group is done, and the mean density per kind.
    """
    bad = [k for k in kinds if k not in DEPTH_KINDS]
    if bad:
        raise ValueError(f"unknown depth kinds {bad}")
    groups = [g for g in GROUPS if any(GROUP_OF[k] == g for k in kinds)]
    complete, density = True, {}
    for g in groups:
        stage, job = depth_map_stage(g, Path(root), data_root, cfg, weights)
        res = stage.run(job, list(items), key=job.key, inputs=job.inputs, outputs=job.outputs, workers=workers,
                        shard=shard, desc=f"{desc} ({', '.join(GROUPS[g])})")
        complete &= res.complete
        for kind in GROUPS[g]:
            vals = [r[kind] for r in res.records.values()]
            density[kind] = float(np.mean(vals)) if vals else None
    return DepthMaps(Path(root), complete, density)


__all__ = ["COMPLETION_KINDS", "DEPTH_KINDS", "NETWORK_KINDS", "DepthItem", "DepthMapJob", "DepthMaps",
           "completion_weights", "dcu_weights", "depth_map_stage", "ensure_depth_maps", "map_folder",
           "network_weights", "sparse_depth"]
