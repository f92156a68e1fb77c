"""``pipeline train detection`` and ``pipeline run detection``: F-PointNet on sparse LiDAR vs completed depth.

The paper's section VI-B as commands, on a KITTI object tree (default: the embedded synthetic world):

- ``train detection --input sparse|dense|dense_pp|pseudo|dcu``: frustums of the ``train`` split's ground-truth 2D
  boxes (jittered, ``detection.augment_per_box`` per box), F-PointNet v1 trained on them; the model is written to
  ``<out>/detection/weights/<input>.pt`` (training state and ``last.pt`` in ``<out>/detection/train/<input>/``).
  On the embedded world, ``data.extra_train_worlds`` adds the train frames of those ``trainworld`` renders (their
  depth maps and frustums in ``<out>/detection/trainworlds/<world>/``; the held-out frames stay the tree's own).
- ``run detection --split val``: for every input, frustums of the split's 2D detections (``--detections``,
  default ``<object>/rgb_detections/rgb_detection_<split>.txt``), the input's detector (``--weights DIR`` holding
  ``<input>.pt``; default the shipped ``pipeline/weights/detection``; ``--train`` trains them first), KITTI result
  files ``<out>/detection/<split>/<input>/data/NNNNNN.txt`` (an empty file for a frame without detections), AP of
  the object devkit (R40) in ``summary.json`` / ``summary.md`` (the paper's Table 5 layout, with the paper's KITTI
  numbers beside) and bird's-eye figures.

Inputs: ``sparse`` is the LiDAR scan; ``dense`` and ``dense_pp`` are DenseLiDAR's depth without / with
post-processing, ``pseudo`` the IP-Basic pseudo depth, ``dcu`` the single-DCU baseline's depth (all three of
DenseLiDAR's designs off; ``completion.dcu_weights``, default the shipped ``pipeline/weights/completion_dcu.pt``),
all for image_2, computed from the scan's sparse depth and the left image by
:class:`pipeline.completion.infer.Completer` (``completion.weights``, default the shipped
``pipeline/weights/completion_default.pt``). Depth maps are made by :mod:`pipeline.runs.depth_maps` and cached
per frame as KITTI depth PNGs in ``<out>/detection/depth/<group>/<kind>/<id>.png`` (``pseudo/pseudo``,
``completion/dense``, ``completion/dense_pp``, ``dcu/dcu``). Depth inputs take their points with ``detection.dense_policy``
(default the paper's: the scan's points first, filled up to N with depth-map points).

Stages: depth maps and frustums (``<out>/detection/frustums/<split>/<input>/``, one ``.npz`` per frame, then one
shard) are per-frame stages (:class:`pipeline.stages.FrameStage`): another tree, re-rendered files, other
weights or settings, or another code version never reuse them, and a killed run resumes. Training runs are
cached stages with manifests. ``run detection`` honours ``--workers`` and ``--shard i/N`` for the depth maps
(with a shard, only that shard's maps are computed and the command stops there: rerun without ``--shard`` to
finish); ``train detection`` takes ``--workers``.

Detection files: rows naming a frame that is neither listed in ``ImageSets/<split>.txt`` nor on disk are an error;
rows for listed frames whose files are absent are skipped (the split is scored on the frames present).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Mapping, Optional, Sequence

import numpy as np

from pipeline.config import ExperimentConfig, load_config
from pipeline.config.detection import DETECTION_INPUTS, DetectionConfig
from pipeline.errors import DataError
from pipeline.fsutil import write_text_atomic
from pipeline.kitti.layouts import ObjectFrame, ObjectLayout
from pipeline.runs.common import (
    TRAIN_WORLD_PRESET,
    DataSource,
    World,
    add_run_args,
    refuse_seen_worlds,
    resolve_data,
    resolve_training_data,
)
from pipeline.runs.depth_maps import (
    NETWORK_KINDS,
    DepthItem,
    DepthMaps,
    ensure_depth_maps,
    map_folder,
    network_weights,
)
from pipeline.runs.detection_figures import write_figures
from pipeline.runs.detection_report import CLASSES, DetectionSummary, ap_block, markdown_summary
from pipeline.stages import Shard

if TYPE_CHECKING:
    from detection.frustum import FrustumSet

log = logging.getLogger("pipeline")

WEIGHTS_ROOT = Path(__file__).resolve().parents[1] / "weights"
DEFAULT_WEIGHTS_DIR = WEIGHTS_ROOT / "detection"
DEFAULT_N_STUDY_DIR = WEIGHTS_ROOT / "detection_n1024"


# ----------------------------------------------------------------------------------------- CLI
def register(groups) -> None:
    t = groups["train"].add_parser(
        "detection", help="train F-PointNet v1 on frustums of one input (sparse, dense, dense_pp, pseudo, dcu)",
        description="Train F-PointNet v1 on frustums of the train split's ground-truth boxes for one input; "
        "writes <out>/detection/weights/<input>.pt.")
    add_run_args(t, per_frame=False)  # training is not per-frame work: no --shard
    t.add_argument("--workers", type=int, default=1,
                   help="worker processes for the depth maps and frustums it needs first (default 1)")
    t.add_argument("--input", required=True, choices=DETECTION_INPUTS, help="point source of the frustums")
    t.add_argument("--seed", type=int, default=None,
                   help="train this training seed only (default: every seed of detection.seeds, one after another)")
    t.add_argument("--export-pickle", action="store_true",
                   help="also write the training frustums in F-PointNet's own pickle layout")
    t.set_defaults(func=run_train)

    r = groups["run"].add_parser(
        "detection", help="F-PointNet on sparse LiDAR vs completed depth: results, AP tables, figures",
        description="Frustums of a split's 2D detections per input, F-PointNet inference, KITTI result files, "
        "the object devkit's AP (R40) as the paper's Table 5, bird's-eye figures.")
    add_run_args(r)
    r.add_argument("--split", default="val", help="object split (default val)")
    r.add_argument("--inputs", default=None, metavar="LIST",
                   help="comma-separated inputs among sparse,dense,dense_pp,pseudo,dcu (default: detection.inputs)")
    r.add_argument("--detections", type=Path, default=None, metavar="FILE",
                   help="2D detections in F-PointNet's format (default <object>/rgb_detections/"
                   "rgb_detection_<split>.txt)")
    r.add_argument("--weights", type=Path, default=None, metavar="DIR",
                   help="folder with <input>/seed<k>.pt for every seed of detection.seeds (or one <input>.pt) "
                   "per input (default: the shipped weights)")
    r.add_argument("--train", action="store_true",
                   help="train each input's detector on the train split first (cached) and use those weights")
    r.add_argument("--export-pickle", action="store_true",
                   help="also write the frustums in F-PointNet's own pickle layout")
    r.add_argument("--worlds", default=None, metavar="SEEDS",
                   help="also score on the val splits of synthetic worlds rendered apart from the training world "
                   "(preset valworld, these seeds, e.g. 1,2; rendered on first use) and report the spread over "
                   "them (worlds.json / worlds.md); embedded data only")
    r.set_defaults(func=run_predict)


def parse_inputs(text: Optional[str], default: Sequence[str]) -> tuple[str, ...]:
    """``sparse,dense`` -> ("sparse", "dense"); DataError for an unknown or repeated name."""
    if text is None:
        return tuple(default)
    names = tuple(s.strip() for s in text.split(",") if s.strip())
    bad = [n for n in names if n not in DETECTION_INPUTS]
    if bad or not names:
        raise DataError(f"--inputs must list some of {', '.join(DETECTION_INPUTS)}; got {text!r}")
    if len(set(names)) != len(names):
        raise DataError(f"--inputs names an input twice: {text!r}")
    return names


def experiment_config(args: argparse.Namespace) -> ExperimentConfig:
    return load_config(ExperimentConfig, args.config, args.overrides)


def data_for(args: argparse.Namespace, cfg: ExperimentConfig, training: bool = False) -> DataSource:
    """The object tree of ``--data`` (or ``data.root``, or the embedded world); for a ``training`` also the extra
    train worlds (:func:`pipeline.runs.common.resolve_training_data`)."""
    if training:
        return resolve_training_data(args.data or cfg.data.root, "object", cfg.data.synth_preset,
                                     cfg.data.synth_seed, cfg.data.extra_train_worlds, getattr(args, "workers", 1))
    return resolve_data(args.data or cfg.data.root, "object", cfg.data.synth_preset, cfg.data.synth_seed,
                        getattr(args, "workers", 1))


def input_source(name: str, cfg: DetectionConfig) -> tuple[str, str]:
    """(frustum source, policy) of an input: the scan alone for ``sparse``, else the depth map with the policy."""
    return ("sparse", "pure") if name == "sparse" else (name, cfg.dense_policy)


# ----------------------------------------------------------------------------------------- depth maps
def depth_items(frames: Sequence[ObjectFrame]) -> list[DepthItem]:
    """The camera-2 depth-map items of object frames (keyed by frame id)."""
    return [DepthItem(f.frame_id, str(f.image_2), str(f.velodyne), str(f.calib), "object") for f in frames]


def ensure_depth(frames: Sequence[ObjectFrame], kinds: Sequence[str], cfg: ExperimentConfig, out: Path,
                 data_root: Path, workers: int = 1, shard: Shard = Shard(), desc: str = "depth") -> DepthMaps:
    """The depth maps of ``kinds`` for ``frames`` of the tree ``data_root``, cached in ``<out>/detection/depth``
    (:mod:`pipeline.runs.depth_maps`; only this shard's frames are computed)."""
    return ensure_depth_maps(depth_items(frames), kinds, out / "detection" / "depth", data_root, cfg.completion,
                             workers=workers, shard=shard, desc=desc)


# ----------------------------------------------------------------------------------------- frustums
@dataclass(frozen=True)
class FrustumJob:
    """Per-frame frustum extraction for one input (picklable); one ``.npz`` per frame in ``frames_dir``."""

    source: str
    policy: str
    n_points: int
    depth_dir: Optional[str]
    labelled: bool
    jitter: float
    augment: int
    min_height: float
    min_points: int
    seed: int
    frames_dir: str = ""
    detections_file: Optional[str] = None

    def settings(self) -> dict:
        """What changes the bytes of a frame's frustums (paths excluded: the files' fingerprints count)."""
        return {k: v for k, v in asdict(self).items() if k not in ("depth_dir", "frames_dir", "detections_file")}

    def key(self, item) -> str:
        return item[0].frame_id

    def depth_path(self, frame: ObjectFrame) -> Path:
        return Path(self.depth_dir) / f"{frame.frame_id}.png"

    def inputs(self, item) -> list[Path]:
        frame = item[0]
        files = [frame.calib, frame.image_2]
        if self.source == "sparse" or self.policy == "sparse_fill":
            files.append(frame.velodyne)
        if self.source != "sparse":
            files.append(self.depth_path(frame))
        if self.labelled and frame.label_2 is not None:
            files.append(frame.label_2)
        if self.detections_file is not None:
            files.append(Path(self.detections_file))
        return files

    def output(self, frame: ObjectFrame) -> Path:
        return Path(self.frames_dir) / f"{frame.frame_id}.npz"

    def outputs(self, item) -> list[Path]:
        return [self.output(item[0])]

    def __call__(self, item) -> int:
        from detection.export import write_shard

        fs = frustum_frame(self, item)
        write_shard(self.output(item[0]), fs)
        return len(fs)


def frustum_frame(job: FrustumJob, item: tuple[ObjectFrame, object]):
    """One frame's frustums: from its ground-truth boxes (``labelled``) or from its rows of 2D detections."""
    from detection.frustum import FramePoints, detection_frustums, training_frustums
    from pipeline.kitti.calib import read_object_calib
    from pipeline.kitti.files import read_depth_png, read_labels, read_png_info, read_velodyne

    frame, dets = item
    calib = read_object_calib(frame.calib)
    info = read_png_info(frame.image_2)
    depth = None
    if job.source != "sparse":
        depth = read_depth_png(job.depth_path(frame))
        if depth.shape != (info.height, info.width):
            raise DataError(f"depth map is {depth.shape[1]}x{depth.shape[0]} but image_2 is "
                            f"{info.width}x{info.height}", job.depth_path(frame))
    scan = read_velodyne(frame.velodyne) if job.source == "sparse" or job.policy == "sparse_fill" else None
    fp = FramePoints.build(calib, (info.height, info.width), scan, depth)
    fid = int(frame.frame_id)
    rng = np.random.default_rng([job.seed, fid, 1 if job.labelled else 2])
    if job.labelled:
        if frame.label_2 is None or not frame.label_2.is_file():
            raise DataError("training needs label_2 ground truth", frame.label_2 or frame.calib)
        return training_frustums(fid, fp, read_labels(frame.label_2, allow_score=False), source=job.source,
                                 policy=job.policy, n_points=job.n_points, augment=job.augment, jitter=job.jitter,
                                 min_height=job.min_height, rng=rng)
    return detection_frustums(fid, fp, dets, source=job.source, policy=job.policy, n_points=job.n_points,
                              min_height=job.min_height, min_points=job.min_points, rng=rng)


def frustum_dir(out: Path, split: str, name: str, n_points: int, dc: DetectionConfig) -> Path:
    """Folder of the frustum stage: ``<out>/detection/frustums/<split>/<input>`` at the configured N, with an
    ``_n<N>`` suffix at another N (the N study), so that two sizes never evict each other's cache."""
    leaf = name if n_points == dc.n_points else f"{name}_n{n_points}"
    return out / "detection" / "frustums" / split / leaf


def frustum_stage(split: str, name: str, frames: Sequence[ObjectFrame], cfg: ExperimentConfig, out: Path,
                  data_root: Path, *, n_points: int, detections=None, detections_path: Optional[Path] = None,
                  workers: int = 1, export_pickle: bool = False):
    """The frustums of ``split`` for input ``name``: a per-frame stage (one ``.npz`` per frame), then one shard
    ``<split>_<source>.npz`` of them all; returns the FrustumSet.

    Without ``detections`` the frustums come from the ground-truth boxes (training frustums, jittered).
    """
    from detection.export import read_shard, shard_path, write_fpointnet_pickle, write_shard
    from detection.frustum import FrustumSet
    from pipeline.stages import FrameStage

    dc = cfg.detection
    source, policy = input_source(name, dc)
    labelled = detections is None
    stage_dir = frustum_dir(out, split, name, int(n_points), dc)
    depth_dir = None if source == "sparse" else map_folder(out / "detection" / "depth", source)
    job = FrustumJob(source, policy, int(n_points), None if depth_dir is None else str(depth_dir), labelled,
                     dc.jitter, dc.augment_per_box, dc.min_box_height_px, dc.min_points, dc.seed,
                     frames_dir=str(stage_dir / "frames"),
                     detections_file=None if detections_path is None else str(detections_path))
    stage = FrameStage(f"frustums-{split}-{name}", stage_dir, data_root, settings=job.settings())
    if labelled:
        items = [(f, None) for f in frames]
    else:
        items = [(f, detections.select(detections.frame_ids == int(f.frame_id))) for f in frames]
    res = stage.run(job, items, key=job.key, inputs=job.inputs, outputs=job.outputs, workers=workers,
                    desc=f"frustums {split} {name}")
    if not res.complete:  # pragma: no cover - every frame runs here (no shard)
        raise DataError(f"{res.missing} frames have no frustums", stage_dir)
    shard_file = shard_path(stage_dir, split, source, policy)
    listed = stage_dir / "shard_frames.json"
    ids = json.dumps([f.frame_id for f in frames])
    if res.computed or not shard_file.is_file() or not listed.is_file() or listed.read_text() != ids:
        sets = [read_shard(job.output(f)) for f in frames]
        fs = FrustumSet.concat(sets) if sets else FrustumSet.empty(n_points, labelled, source, policy)
        write_shard(shard_file, fs)
        write_text_atomic(listed, ids)
    fs = read_shard(shard_file)
    if export_pickle:
        pk = shard_file.with_suffix(".pickle")
        if not pk.is_file() or pk.stat().st_mtime_ns < shard_file.stat().st_mtime_ns:
            write_fpointnet_pickle(pk, fs)
    return fs


# ----------------------------------------------------------------------------------------- training
def train_config(dc: DetectionConfig, seed: int):
    """The trainer's settings for training seed ``seed`` of the detection section."""
    from detection.train import TrainConfig

    return TrainConfig(width=dc.width, n_points=dc.n_points, n_object_points=dc.m_points, epochs=dc.epochs,
                       batch_size=dc.batch_size, lr=dc.lr, lr_decay=dc.lr_decay, decay_every=dc.decay_every,
                       min_lr=dc.min_lr, weight_decay=dc.weight_decay, flip=dc.flip, shift=dc.shift,
                       dropout=dc.dropout, seed=int(seed), device=dc.device, classes=CLASSES,
                       class_balance=dc.class_balance, patience=dc.patience, min_delta=dc.min_delta,
                       min_epochs=dc.min_epochs, smooth=dc.smooth_epochs, stop_on=dc.stop_on,
                       fill_dropout=dc.fill_dropout, fill_dropout_min_points=dc.min_points)


TRAIN_KEYS = ("width", "n_points", "m_points", "epochs", "batch_size", "lr", "lr_decay", "decay_every", "min_lr",
              "weight_decay", "flip", "shift", "dropout", "jitter", "augment_per_box", "min_box_height_px",
              "max_train_frames", "seed", "dense_policy", "class_balance", "holdout_frames", "patience",
              "min_delta", "min_epochs", "smooth_epochs", "stop_on", "fill_dropout", "min_points")
"""The detection keys a training stage depends on (the training seed enters as the stage's extra)."""


def split_holdout_frames(frames: Sequence[ObjectFrame], k: int) -> tuple[list[ObjectFrame], list[ObjectFrame]]:
    """(training frames, held-out frames): the last ``k`` train frames by id are held out (a block of a drive,
    so that no held-out object is seen from a neighbouring training frame but at the block's edge)."""
    frames = sorted(frames, key=lambda f: f.frame_id)
    if k <= 0:
        return frames, []
    if k >= len(frames):
        raise DataError(f"holdout_frames {k} leaves nothing to train on: the train split has {len(frames)} frames")
    return frames[:-k], frames[-k:]


WORLD_ID_BASE = 1_000_000
"""Frustums of an extra train world carry frame ids ``(seed + 1) * WORLD_ID_BASE + id`` (KITTI ids have six
digits), so that ids stay unique across the worlds of one training set."""


def world_frame_ids(frame_ids: np.ndarray, seed: int) -> np.ndarray:
    """The frame ids of extra train world ``seed``'s frustums in a joined training set (:data:`WORLD_ID_BASE`)."""
    ids = np.asarray(frame_ids, np.int64)
    if ids.size and (ids.min() < 0 or ids.max() >= WORLD_ID_BASE):
        raise DataError(f"frame ids must lie in [0, {WORLD_ID_BASE}) to be joined across worlds")
    return (int(seed) + 1) * WORLD_ID_BASE + ids


def world_frustums(world: World, name: str, cfg: ExperimentConfig, out: Path, *, workers: int = 1,
                   export_pickle: bool = False) -> tuple[FrustumSet, int]:
    """The training frustums of input ``name`` on the train frames of extra train world ``world`` (all of them:
    held-out frames and ``max_train_frames`` concern the main tree), with :func:`world_frame_ids`, and the number
    of those frames; depth maps and frustums are cached under ``<out>/detection/trainworlds/<world>/`` (its own
    ids, its own folders)."""
    dc = cfg.detection
    frames = ObjectLayout(world.root).frames("train")
    if not frames:
        raise DataError("no train frames with a scan and an image", ObjectLayout(world.root).split_file("train"))
    wout = world_out(out, world)
    source, _ = input_source(name, dc)
    if source != "sparse":
        ensure_depth(frames, (source,), cfg, wout, world.root, workers=workers, desc=f"depth train {world.name}")
    fs = frustum_stage("train", name, frames, cfg, wout, world.root, n_points=dc.n_points, workers=workers,
                       export_pickle=export_pickle)
    return replace(fs, frame_ids=world_frame_ids(fs.frame_ids, world.seed)), len(frames)


def world_out(out: Path, world: World) -> Path:
    """The output root of an extra train world's depth maps and frustums."""
    return out / "detection" / "trainworlds" / world.name


def detector_name(seed: int) -> str:
    """The file stem of training seed ``seed``'s detector: ``seed<k>``."""
    return f"seed{int(seed)}"


@dataclass(frozen=True)
class TrainedDetector:
    """A trained detector of one input and seed: weights file, held-out and final losses, what it saw."""

    input: str
    seed: int
    weights: Path
    final_loss: Optional[float]
    frustums: int
    frames: int
    best_epoch: Optional[int] = None
    epochs: int = 0
    stop_reason: str = ""


def train_input(name: str, cfg: ExperimentConfig, src: DataSource, out: Path, *, seed: Optional[int] = None,
                workers: int = 1, export_pickle: bool = False,
                progress: Optional[Callable[[str], None]] = None) -> TrainedDetector:
    """Train input ``name``'s detector with training seed ``seed`` (default the first of ``detection.seeds``) on
    the train split, less its held-out frames (cached); weights ``<out>/detection/weights/<input>/seed<k>.pt``."""
    from detection.export import shard_path
    from detection.train import save_checkpoint, train
    from pipeline.stages import Stage, run_stage
    from pipeline.torchutil import dist_env

    dc = cfg.detection
    seed = dc.seeds[0] if seed is None else int(seed)
    frames = ObjectLayout(src.root).frames("train")
    if dc.max_train_frames is not None:
        frames = frames[: dc.max_train_frames]
    if not frames:
        raise DataError("no train frames with a scan and an image", ObjectLayout(src.root).split_file("train"))
    train_frames, held = split_holdout_frames(frames, dc.holdout_frames)
    source, policy = input_source(name, dc)
    if source != "sparse":
        ensure_depth(frames, (source,), cfg, out, src.root, workers=workers, desc="depth train")
    fs_all = frustum_stage("train", name, frames, cfg, out, src.root, n_points=dc.n_points, workers=workers,
                           export_pickle=export_pickle)
    held_ids = np.array([int(f.frame_id) for f in held], np.int64)
    is_held = np.isin(fs_all.frame_ids, held_ids)
    fs, holdout = fs_all.select(~is_held), fs_all.select(is_held)
    if src.train_worlds:  # the extra train worlds' frustums join the training set, never the held-out one
        from detection.frustum import FrustumSet

        world_sets = [world_frustums(w, name, cfg, out, workers=workers, export_pickle=export_pickle)
                      for w in src.train_worlds]
        n_frames = len(train_frames) + sum(n for _, n in world_sets)
        fs = FrustumSet.concat([fs, *(s for s, _ in world_sets)])
    else:
        n_frames = len(train_frames)
    if len(fs) < 2:
        raise DataError(f"only {len(fs)} training frustums for input {name!r}: too few to train",
                        frustum_dir(out, "train", name, dc.n_points, dc))
    tcfg = train_config(dc, seed)
    stem = detector_name(seed)
    train_dir = out / "detection" / "train" / name / stem
    weights = out / "detection" / "weights" / name / f"{stem}.pt"
    worlds = src.extra_worlds_record()
    shards = [shard_path(frustum_dir(o, "train", name, dc.n_points, dc), "train", source, policy)
              for o in (out, *(world_out(out, w) for w in src.train_worlds))]
    stage = Stage(f"train-detection-{name}-{stem}", train_dir, dc, TRAIN_KEYS, inputs=shards,
                  extra={"input": name, "source": source, "policy": policy, "weights": str(weights),
                         "train_seed": seed, **worlds})
    extra = {"input": name, "source": source, "policy": policy, "data": src.train_label, "frustums": len(fs),
             "holdout_frustums": len(holdout), "frames": n_frames, "holdout_frames": len(held),
             "train_seed": seed, **worlds}
    if src.world is not None:
        extra["train_worlds"] = src.trained_worlds_json()
    if source in NETWORK_KINDS:  # which network made the training depth maps
        w = network_weights(source, cfg.completion)
        extra["completion_weights"] = {"path": str(w), "sha256": hashlib.sha256(w.read_bytes()).hexdigest()}

    def work(d: Path) -> dict:
        # resumes last.pt only if made with these settings and frustums; keeps the best held-out epoch
        res = train(fs, tcfg, d, holdout_set=holdout if len(holdout) else None, log=progress)
        kept = res.best_epoch if res.best_epoch is not None else len(res.history) - 1
        if dist_env().is_main:  # under torchrun, rank 0 exports the weights
            save_checkpoint(weights, res.model, None, kept, tcfg, res.history,
                            {**extra, "best_epoch": kept, "stop_reason": res.stop_reason}, data=res.data)
        last = res.history[kept] if res.history else {}
        return {"weights": str(weights), "final_loss": last.get("total"), "holdout_loss": last.get("holdout_loss"),
                "best_epoch": kept, "epochs": len(res.history), "stop_reason": res.stop_reason,
                "frustums": len(fs), "frames": n_frames, "data": src.train_label}

    m = run_stage(stage, work)
    r = m.get("results", {})
    if not weights.is_file() and dist_env().is_main:  # stage complete, exported weights removed: export again
        from detection.train import epoch_checkpoint, frustum_digest, load_model

        kept = r.get("best_epoch")
        kept_file = epoch_checkpoint(train_dir, kept) if kept is not None else train_dir / "last.pt"
        model, meta = load_model(kept_file)
        save_checkpoint(weights, model, None, int(meta["epoch"]), tcfg, list(meta.get("history", [])),
                        {**extra, "best_epoch": int(meta["epoch"]), "stop_reason": r.get("stop_reason", "")},
                        data=frustum_digest(fs))
    return TrainedDetector(name, seed, weights, r.get("final_loss"), len(fs), n_frames, r.get("best_epoch"),
                           int(r.get("epochs") or 0), str(r.get("stop_reason") or ""))


def run_train(args: argparse.Namespace) -> int:
    from pipeline.stages import setup_run_log

    cfg = experiment_config(args)
    src = data_for(args, cfg, training=True)
    seeds = cfg.detection.seeds if args.seed is None else (args.seed,)
    for seed in seeds:
        log_path = setup_run_log(args.out / "detection" / "train" / args.input / detector_name(seed))
        res = train_input(args.input, cfg, src, args.out, seed=seed, workers=args.workers,
                          export_pickle=args.export_pickle, progress=lambda m: print(m, flush=True))
        loss = None if res.final_loss is None else round(res.final_loss, 4)
        print(f"input {res.input}, seed {seed}: {res.frustums} training frustums from {res.frames} frames "
              f"({src.train_label}); kept epoch {res.best_epoch} of {res.epochs} ({res.stop_reason or 'done'}), "
              f"loss {loss}")
        print(f"weights: {res.weights} (log {log_path})")
    return 0


# ----------------------------------------------------------------------------------------- detections
def default_detections(root: Path, split: str) -> Path:
    return root / "rgb_detections" / f"rgb_detection_{split}.txt"


def load_detections(path: Path, layout: ObjectLayout, split: str):
    """The 2D detections of ``path``; DataError naming the file when a row names a frame the tree lacks."""
    from pipeline.kitti.files import read_rgb_detections

    dets = read_rgb_detections(path)
    known = {int(i) for i in layout.split_ids(split)} | {int(i) for i in layout.ids_on_disk(split)}
    unknown = sorted(set(int(v) for v in dets.frame_ids) - known)
    if unknown:
        names = ", ".join(f"{v:06d}" for v in unknown[:3]) + (" ..." if len(unknown) > 3 else "")
        raise DataError(f"names frame {names}, which is neither in {layout.split_file(split)} nor on disk in "
                        f"{layout.subset_dir(split)}", path)
    return dets


@dataclass(frozen=True)
class Detector:
    """One trained detector of an input: its label (``seed<k>``; empty for a single ``<input>.pt``), model, meta
    and file."""

    label: str
    model: object
    meta: dict
    path: Path

    def results_dir(self, run_dir: Path, name: str) -> Path:
        """Where its KITTI result files go: ``<run>/<input>/seed<k>/data`` (``<run>/<input>/data`` for a single
        detector file)."""
        return run_dir / name / self.label / "data" if self.label else run_dir / name / "data"


def detector_files(name: str, weights_dir: Path, cfg: DetectionConfig) -> list[Path]:
    """The checkpoints of input ``name`` in ``weights_dir``: ``<name>/seed<k>.pt`` for every seed of
    ``detection.seeds`` when the folder ``<name>/`` exists, else the single file ``<name>.pt``.

    DataError naming the first missing file.
    """
    folder = weights_dir / name
    if folder.is_dir():
        paths = [folder / f"{detector_name(k)}.pt" for k in cfg.seeds]
        missing = [q for q in paths if not q.is_file()]
        if missing:
            raise DataError(f"no checkpoint for input {name!r}, training seed {missing[0].stem[4:]} (train it with "
                            f"`pipeline train detection --input {name} --seed {missing[0].stem[4:]}`, or set "
                            "detection.seeds to the seeds present)", missing[0])
        return paths
    single = weights_dir / f"{name}.pt"
    if not single.is_file():
        raise DataError(f"no checkpoint for input {name!r} (neither {folder}/seed<k>.pt nor {single.name}; train it "
                        f"with `pipeline train detection --input {name}`, or run with --train)", single)
    return [single]


def present_detector_files(name: str, weights_dir: Path) -> list[Path]:
    """The checkpoints of input ``name`` that ``weights_dir`` holds, whatever their seeds: every
    ``<name>/seed<k>.pt`` in seed order, else ``<name>.pt``; empty when there is neither."""
    seeded = [(int(p.stem[4:]), p) for p in (weights_dir / name).glob("seed*.pt") if p.stem[4:].isdigit()]
    if seeded:
        return [p for _, p in sorted(seeded)]
    single = weights_dir / f"{name}.pt"
    return [single] if single.is_file() else []


def load_detectors(name: str, weights_dir: Path, cfg: DetectionConfig, device: str,
                   paths: Optional[Sequence[Path]] = None) -> list[Detector]:
    """Every detector of input ``name`` (``paths``, default :func:`detector_files`), in eval mode on ``device``."""
    from detection.train import load_model
    from pipeline.torchutil import device_for

    out = []
    for path in (detector_files(name, weights_dir, cfg) if paths is None else paths):
        model, meta = load_model(path, CLASSES, map_location=device_for(device))
        extra = dict(meta.get("extra", {}))
        src_pol = input_source(name, cfg)
        if extra.get("input") not in (None, name):
            log.warning("%s was trained for input %r, used here for %r", path, extra.get("input"), name)
        if "policy" in extra and (extra.get("source"), extra.get("policy")) != src_pol:
            log.warning("%s was trained on %s/%s frustums, evaluated on %s/%s", path, extra.get("source"),
                        extra.get("policy"), *src_pol)
        out.append(Detector(path.stem if path.parent.name == name else "", model, meta, path))
    return out


def detections_as_labels(dets, frame_ids: Sequence[int]) -> list:
    """The 2D detections of each frame as result labels (2D box and score; no 3D box, alpha -10), to score the 2D
    detector's own AP_2D."""
    from pipeline.kitti.files import Labels

    out = []
    for fid in frame_ids:
        sel = np.nonzero(dets.frame_ids == fid)[0]
        n = sel.size
        far = np.stack([np.arange(n) * 10.0, np.zeros(n), np.full(n, 1e4)], axis=1)  # 3D boxes that overlap nothing
        out.append(Labels(type=dets.classes[sel].astype("<U16"), truncated=np.full(n, -1.0),
                          occluded=np.full(n, -1, np.int64), alpha=np.full(n, -10.0),
                          bbox=dets.boxes[sel].astype(np.float64), dimensions=np.ones((n, 3)), location=far,
                          rotation_y=np.zeros(n), score=dets.scores[sel].astype(np.float64)))
    return out


# ----------------------------------------------------------------------------------------- run
@dataclass(frozen=True)
class DetectionRunResult:
    """What ``run detection`` produced: the summary (summary.json's content) and where it lies."""

    summary: dict
    summary_path: Optional[Path]
    complete: bool


def _mean_objects(per_seed: list[dict]) -> dict:
    """Mean over seeds of :meth:`ObjectMatches.summary` values (the object count is the same for every seed)."""
    out: dict = {"objects": per_seed[0]["objects"]}
    for k in ("matched_share", "median_best_iou_3d", "median_centre_error_m"):
        vals = [d[k] for d in per_seed if d[k] is not None]
        out[k] = float(np.mean(vals)) if vals else None
    return out


def n_study_block(cfg: ExperimentConfig, inputs: Sequence[str], detectors: Mapping[str, list[Detector]],
                  seeded: Mapping, stats: Mapping, fill: Mapping, gts: list, ids_int: list[int],
                  frustums: Callable, shipped: bool = True) -> Optional[dict]:
    """The N study of ``run detection``: the sparse / dense_pp detectors of ``detection.n_study_weights`` (default
    the shipped ``pipeline/weights/detection_n1024``; every seed it holds, :func:`present_detector_files`, which
    need not be this run's ``detection.seeds``) on their own frustums at their N, beside this run's detectors,
    with the paired bootstrap of AP_3D(their N) - AP_3D(this run's N). None when there are none, and, without
    ``detection.n_study_weights``, when this run's detectors are not the shipped ones (``shipped`` False: trained
    here or given with ``--weights``), which the shipped N-study detectors were not trained beside."""
    from detection.infer import labels_by_frame, predict
    from pipeline.eval.ap_bootstrap import paired_bootstrap
    from pipeline.eval.detection import evaluate_detection, frame_ap_statistics
    from pipeline.runs.detection_report import SeededAP

    dc = cfg.detection
    if not (dc.n_study_weights or shipped):
        return None
    study_dir = Path(dc.n_study_weights) if dc.n_study_weights else DEFAULT_N_STUDY_DIR
    study = {n: present_detector_files(n, study_dir) for n in ("sparse", "dense_pp") if n in inputs}
    study = {n: paths for n, paths in study.items() if paths}
    if not (dc.n_study and study):
        return None
    out: dict = {"weights": str(study_dir), "inputs": {}, "deltas": {}, "fill": {}, "seeds": {}}
    for name, paths in study.items():
        other = load_detectors(name, study_dir, dc, dc.device, paths)
        n_big, n_small = other[0].model.n_points, detectors[name][0].model.n_points
        if n_big == n_small:
            log.info("N study skipped for %s: its detectors in %s have this run's N (%d)", name, study_dir, n_big)
            continue
        fs = frustums(name, n_big)
        frames_by_seed = []
        for d in other:
            if d.model.n_points != n_big:
                raise DataError(f"the N-study detectors of {name!r} differ in N", d.path)
            per_frame = labels_by_frame(predict(d.model, fs, batch_size=dc.infer_batch_size,
                                                device=next(d.model.parameters()).device, classes=CLASSES,
                                                seed=dc.seed), ids_int)
            frames_by_seed.append([per_frame[i] for i in ids_int])
        big = SeededAP(tuple(ap_block(evaluate_detection(gts, df, CLASSES)) for df in frames_by_seed))
        out["inputs"][name] = {str(n_small): seeded[name].to_json(), str(n_big): big.to_json()}
        big_stats = [frame_ap_statistics(gts, df, CLASSES, "3d") for df in frames_by_seed]
        delta = paired_bootstrap(big_stats, stats[name], n_resamples=dc.bootstrap_resamples, seed=dc.seed,
                                 resample_seeds=True)
        out["deltas"][name] = {"n_points": [n_small, n_big], **{c: b.to_json() for c, b in delta.items()}}
        out["fill"][name] = {str(n_small): fill[name], str(n_big): fs.depth_fill()}
        out["seeds"][name] = {str(n_small): seeded[name].seeds, str(n_big): big.seeds}
    return out if out["inputs"] else None


def score_detectors(detectors: Mapping[str, list[Detector]], inputs: Sequence[str], frustums: Callable,
                    frames: Sequence[ObjectFrame], gts: list, run_dir: Path, dc: DetectionConfig, split: str
                    ) -> tuple[dict, dict, dict]:
    """Every input's detectors on every input's frustums: (cross, own, valid_gt).

    ``cross[d][f]``: the APBlocks of input d's detectors (one per seed) on input f's frustums; ``own[d]``: per
    seed, the detections of d's detectors on d's own frustums as the devkit reads them back from the KITTI
    result files written to ``<run>/<d>/seed<k>/data``; ``valid_gt``: valid ground-truth counts per class.
    """
    from detection.infer import labels_by_frame, predict
    from pipeline.eval.detection import evaluate_detection, format_table, read_detection_frames
    from pipeline.kitti.files import write_labels

    ids = [f.frame_id for f in frames]
    ids_int = [int(i) for i in ids]
    cross: dict[str, dict[str, list]] = {d: {f: [] for f in inputs} for d in inputs}
    own: dict[str, list] = {d: [] for d in inputs}
    valid_gt: dict = {}
    for name in inputs:
        for d in detectors[name]:
            for fr_name in inputs:
                fs = frustums(fr_name, d.model.n_points)
                pred = predict(d.model, fs, batch_size=dc.infer_batch_size, device=next(d.model.parameters()).device,
                               classes=CLASSES, seed=dc.seed)
                per_frame = labels_by_frame(pred, ids_int)
                if fr_name == name:  # the detector on its own input: KITTI result files, scored as written
                    data_dir = d.results_dir(run_dir, name)
                    data_dir.mkdir(parents=True, exist_ok=True)
                    for stale in data_dir.glob("*.txt"):
                        if stale.stem not in ids:
                            stale.unlink()
                    for fid in ids:
                        write_labels(data_dir / f"{fid}.txt", per_frame[int(fid)])
                    det_frames = read_detection_frames(frames[0].label_2.parent, data_dir, ids)[2]
                    own[name].append(det_frames)
                else:
                    det_frames = [per_frame[i] for i in ids_int]
                res = evaluate_detection(gts, det_frames, CLASSES)
                valid_gt = {c: [int(x) for x in res.num_gt[c]] for c in CLASSES}
                cross[name][fr_name].append(ap_block(res))
                if fr_name == name:
                    log.info("detection %s %s %s:\n%s", split, name, d.label, format_table(res, 40))
    return cross, own, valid_gt


def run_detection(cfg: ExperimentConfig, src: DataSource, out: Path, *, split: str = "val",
                  inputs: Sequence[str] = ("sparse", "dense", "dense_pp"), detections_path: Optional[Path] = None,
                  weights_dir: Optional[Path] = None, train_first: bool = False, workers: int = 1,
                  shard: Shard = Shard(), export_pickle: bool = False,
                  progress: Optional[Callable[[str], None]] = None) -> DetectionRunResult:
    """Depth maps, frustums, inference, result files, AP, the comparison protocol and reports for ``inputs``."""
    from pipeline.eval.ap_bootstrap import paired_bootstrap
    from pipeline.eval.detection import evaluate_detection, frame_ap_statistics
    from pipeline.eval.detection_objects import detections_profile, frustum_box_purity, match_objects
    from pipeline.kitti.files import read_labels
    from pipeline.runs.detection_figures import write_ap_figure, write_holdout_curves
    from pipeline.runs.detection_report import SeededAP, cross_checks, holdout_curve_rows, paper_claims

    dc = cfg.detection
    layout = ObjectLayout(src.root)
    frames = layout.frames(split)
    if not frames:
        raise DataError(f"no frames of split {split!r} with a scan and an image", layout.split_file(split))
    if any(f.label_2 is None or not f.label_2.is_file() for f in frames):
        missing = next(f for f in frames if f.label_2 is None or not f.label_2.is_file())
        raise DataError(f"split {split!r} needs label_2 ground truth to be scored", missing.label_2 or missing.calib)
    listed_missing = layout.missing_ids(split)
    if listed_missing:
        log.info("%d frames listed for %s are not on disk; scoring the %d present", len(listed_missing), split,
                 len(frames))
    det_path = Path(detections_path) if detections_path is not None else default_detections(src.root, split)
    dets = load_detections(det_path, layout, split)
    if not np.isin(dets.frame_ids, [int(f.frame_id) for f in frames]).any():
        log.warning("%s holds no detection for the %d frames of %s present: every result file will be empty",
                    det_path, len(frames), split)

    # detectors first: a missing checkpoint should fail before any long work
    detectors: dict[str, list[Detector]] = {}
    if not train_first:
        wdir = Path(weights_dir) if weights_dir is not None else (
            Path(dc.weights_dir) if dc.weights_dir else DEFAULT_WEIGHTS_DIR)
        for name in inputs:
            detectors[name] = load_detectors(name, wdir, dc, dc.device)
    kinds = [input_source(n, dc)[0] for n in inputs if n != "sparse"]
    maps = ensure_depth(frames, kinds, cfg, out, src.root, workers=workers, shard=shard, desc=f"depth {split}")
    if not shard.is_whole or not maps.complete:
        return DetectionRunResult({}, None, False)
    if train_first:
        for name in inputs:
            for seed in dc.seeds:
                t = train_input(name, cfg, src, out, seed=seed, workers=workers, export_pickle=export_pickle,
                                progress=progress)
            detectors[name] = load_detectors(name, t.weights.parent.parent, dc, dc.device)

    run_dir = out / "detection" / split
    ids = [f.frame_id for f in frames]
    ids_int = [int(i) for i in ids]
    gts = [read_labels(f.label_2) for f in frames]
    frustum_sets: dict = {}

    def frustums(name: str, n_points: int):
        if (name, n_points) not in frustum_sets:
            frustum_sets[(name, n_points)] = frustum_stage(
                split, name, frames, cfg, out, src.root, n_points=n_points, detections=dets,
                detections_path=det_path, workers=workers, export_pickle=export_pickle)
        return frustum_sets[(name, n_points)]

    cross, own, valid_gt = score_detectors(detectors, inputs, frustums, frames, gts, run_dir, dc, split)
    notes: dict[str, str] = {}
    for name in inputs:
        first = detectors[name][0]
        extra = dict(first.meta.get("extra", {}))
        notes[name] = (f"{len(detectors[name])} detector(s) {', '.join(str(d.path) for d in detectors[name])} "
                       f"(width {first.model.width:g}, N {first.model.n_points}, M {first.model.n_object_points}, "
                       f"trained on {extra.get('data', 'unknown data')})")

    seeded = {n: SeededAP(tuple(cross[n][n])) for n in inputs}
    cross_seeded = {d: {f: SeededAP(tuple(v)) for f, v in row.items()} for d, row in cross.items()} \
        if len(inputs) > 1 else {}
    boot = {"resamples": dc.bootstrap_resamples, "seed": dc.seed, "level": 0.95, "resample_seeds": True,
            "unit": "val frame"}
    stats = {n: [frame_ap_statistics(gts, df, CLASSES, "3d") for df in own[n]] for n in inputs}

    def bootstrap(a: str, b: str) -> dict:
        return paired_bootstrap(stats[a], stats[b], n_resamples=dc.bootstrap_resamples, seed=dc.seed,
                                resample_seeds=True)

    delta_objs = {n: bootstrap(n, "sparse") for n in inputs if n != "sparse"} if "sparse" in inputs else {}
    pp = bootstrap("dense_pp", "dense") if {"dense", "dense_pp"} <= set(inputs) else None
    claims = paper_claims(delta_objs, pp)
    # which frustums got depth-map points, and where the scan's and the filled points lie against the object
    # each frustum was cut for
    gt_by_id = dict(zip(ids_int, gts))
    fill = {}
    for n in inputs:
        fs = frustums(n, detectors[n][0].model.n_points)
        fill[n] = fs.depth_fill()
        purity = frustum_box_purity(fs.points_rect, fs.from_sparse, fs.types, fs.box2d, fs.frame_ids, gt_by_id)
        for c, v in purity.items():
            if c in fill[n]:
                fill[n][c].update({"matched_frustums": v.pop("frustums"), **v})
    objects = {n: {c: _mean_objects([match_objects(gts, df, c).summary() for df in own[n]]) for c in CLASSES}
               for n in inputs}
    shipped = not train_first and wdir.resolve() == DEFAULT_WEIGHTS_DIR.resolve()
    n_study = n_study_block(cfg, inputs, detectors, seeded, stats, fill, gts, ids_int, frustums, shipped=shipped)
    d2_frames = detections_as_labels(dets, ids_int)
    d2 = evaluate_detection(gts, d2_frames, CLASSES)
    detector_2d = {c: ap_block(d2)[c].ap_2d for c in CLASSES}
    d2_profile = {c: detections_profile(gts, d2_frames, c) for c in CLASSES}
    summary = DetectionSummary(
        src.label, split, len(frames), seeded, {n: len(frustums(n, detectors[n][0].model.n_points)) for n in inputs},
        cross=cross_seeded, deltas={n: {c: b.to_json() for c, b in v.items()} for n, v in delta_objs.items()},
        claims=claims, checks=cross_checks(cross_seeded), fill=fill, objects=objects, detector_2d=detector_2d,
        valid_gt=valid_gt, bootstrap=boot if delta_objs else None, n_study=n_study, detector_2d_profile=d2_profile)
    write_text_atomic(run_dir / "summary.json", json.dumps(summary.to_json(), indent=2) + "\n")
    write_text_atomic(run_dir / "summary.md", markdown_summary(summary, src.label, src.is_synthetic, notes))
    results_by_input = {n: dict(zip(ids_int, own[n][0])) for n in inputs}
    write_figures(run_dir / "figures", frames, {n: input_source(n, dc) for n in inputs}, results_by_input,
                  maps, dc)
    write_ap_figure(run_dir / "figures" / "ap3d_moderate.png", summary)
    # how each detector's training went, beside what it scores (the stopping rule's evidence)
    write_holdout_curves(run_dir / "holdout_curves.csv", run_dir / "figures" / "holdout_curves.png",
                         holdout_curve_rows({n: [d.meta for d in detectors[n]] for n in inputs}))
    return DetectionRunResult(summary.to_json(), run_dir / "summary.json", True)


def parse_world_seeds(text: Optional[str]) -> tuple[int, ...]:
    """``1,2`` -> (1, 2); DataError for anything but distinct non-negative integers."""
    if text is None:
        return ()
    try:
        seeds = tuple(int(t) for t in text.split(",") if t.strip())
    except ValueError:
        raise DataError(f"--worlds must list world seeds, e.g. 1,2; got {text!r}") from None
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise DataError(f"--worlds must list distinct world seeds >= 0, e.g. 1,2; got {text!r}")
    return seeds


WORLD_PRESET = "valworld"


def used_checkpoints(cfg: ExperimentConfig, inputs: Sequence[str], weights_dir: Optional[Path],
                     train_first: bool, out: Path) -> list[tuple[Path, dict]]:
    """(path, meta) of the checkpoints a ``run detection`` of ``inputs`` on the embedded world scores with: every
    detector (with ``train_first`` the ones it is about to train, as a meta naming the worlds of the config they
    will train on: the embedded world and ``data.extra_train_worlds``) and each completion unit (DenseLiDAR, the
    single DCU) whose depth maps an input needs. Nothing is rendered."""
    from detection.train import read_checkpoint
    from pipeline.torchutil import load_checkpoint

    dc = cfg.detection
    found: list[tuple[Path, dict]] = []
    if train_first:
        worlds = [World(cfg.data.synth_preset, cfg.data.synth_seed)]
        worlds += [World(TRAIN_WORLD_PRESET, k) for k in cfg.data.extra_train_worlds]
        found.append((out / "detection" / "weights", {"train_worlds": [w.to_json() for w in worlds]}))
    else:
        wdir = Path(weights_dir) if weights_dir is not None else (
            Path(dc.weights_dir) if dc.weights_dir else DEFAULT_WEIGHTS_DIR)
        found += [(p, read_checkpoint(p)["meta"]) for n in inputs for p in detector_files(n, wdir, dc)]
    units = {network_weights(s, cfg.completion) for s in (input_source(n, dc)[0] for n in inputs) if s in NETWORK_KINDS}
    found += [(w, load_checkpoint(w)["meta"]) for w in sorted(units)]
    return found


def run_worlds(cfg: ExperimentConfig, main: DetectionRunResult, seeds: Sequence[int], out: Path, *, split: str,
               inputs: Sequence[str], weights_dir: Optional[Path], workers: int, train_world: str) -> Path:
    """Score the same detectors on the val splits of worlds rendered apart (preset :data:`WORLD_PRESET`, these
    seeds) and write ``worlds.json`` / ``worlds.md`` beside the main summary; returns worlds.json's path."""
    from pipeline.runs.detection_report import markdown_worlds, world_spread

    summaries = {train_world: main.summary}
    unseen = []
    for k in seeds:
        name = f"{WORLD_PRESET}-seed{k}"
        wsrc = resolve_data(None, "object", WORLD_PRESET, k, workers)
        r = run_detection(cfg, wsrc, out / "detection" / "worlds" / name, split="val", inputs=inputs,
                          weights_dir=weights_dir, workers=workers)
        summaries[name] = r.summary
        unseen.append(name)
    spread = world_spread(summaries, unseen)
    run_dir = main.summary_path.parent
    write_text_atomic(run_dir / "worlds.json", json.dumps(spread, indent=2) + "\n")
    write_text_atomic(run_dir / "worlds.md", markdown_worlds(spread, split))
    return run_dir / "worlds.json"


def run_predict(args: argparse.Namespace) -> int:
    from pipeline.stages import setup_run_log

    cfg = experiment_config(args)
    inputs = parse_inputs(args.inputs, cfg.detection.inputs)
    worlds = parse_world_seeds(args.worlds)
    if worlds and (args.data not in (None, "embedded") or cfg.data.root is not None or args.split != "val"):
        raise DataError("--worlds scores the embedded synthetic default's val split on other synthetic worlds: "
                        "use it without --data (and data.root) and with --split val")
    if worlds:  # before any rendering or other long work: a world some checkpoint trained on is not unseen
        refuse_seen_worlds(worlds, used_checkpoints(cfg, inputs, args.weights, args.train, args.out))
    src = data_for(args, cfg, training=args.train)
    setup_run_log(args.out / "detection" / args.split)
    res = run_detection(cfg, src, args.out, split=args.split, inputs=inputs, detections_path=args.detections,
                        weights_dir=args.weights, train_first=args.train, workers=args.workers, shard=args.shard,
                        export_pickle=args.export_pickle, progress=lambda m: print(m, flush=True))
    if not res.complete:
        print(f"shard {args.shard}: depth maps done; rerun without --shard to detect and score")
        return 0
    print((res.summary_path.parent / "summary.md").read_text())
    print(f"summary: {res.summary_path}")
    if worlds:
        weights = args.weights if not args.train else args.out / "detection" / "weights"
        path = run_worlds(cfg, res, worlds, args.out, split=args.split, inputs=inputs, weights_dir=weights,
                          workers=args.workers, train_world=f"{cfg.data.synth_preset}-seed{cfg.data.synth_seed}")
        print(path.with_suffix(".md").read_text())
        print(f"worlds: {path}")
    return 0


__all__ = ["register", "run_detection", "train_input", "ensure_depth", "frustum_stage", "load_detections",
           "load_detectors", "detector_files", "markdown_summary", "Detector", "DetectionRunResult",
           "TrainedDetector"]
