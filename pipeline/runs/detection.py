"""``pipeline train detection`` and ``pipeline run detection``: F-PointNet on sparse LiDAR vs completed depth.

The paper's section VI-B as commands, on a KITTI object tree (default: the embedded synthetic world):

- ``train detection --input sparse|dense|dense_pp|pseudo``: frustums of the ``train`` split's ground-truth 2D
  boxes (jittered, ``detection.augment_per_box`` per box), F-PointNet v1 trained on them; the model is written to
  ``<out>/detection/weights/<input>.pt`` (training state and ``last.pt`` in ``<out>/detection/train/<input>/``).
- ``run detection --split val``: for every input, frustums of the split's 2D detections (``--detections``,
  default ``<object>/rgb_detections/rgb_detection_<split>.txt``), the input's detector (``--weights DIR`` holding
  ``<input>.pt``; default the shipped ``pipeline/weights/detection``; ``--train`` trains them first), KITTI result
  files ``<out>/detection/<split>/<input>/data/NNNNNN.txt`` (an empty file for a frame without detections), AP of
  the object devkit (R40) in ``summary.json`` / ``summary.md`` (the paper's Table 5 layout, with the paper's KITTI
  numbers beside) and bird's-eye figures.

Inputs: ``sparse`` is the LiDAR scan; ``dense`` and ``dense_pp`` are DenseLiDAR's depth without / with
post-processing, ``pseudo`` the IP-Basic pseudo depth, all for image_2, computed from the scan's sparse depth
and the left image by :class:`pipeline.completion.infer.Completer` (``completion.weights``, default the shipped
``pipeline/weights/completion_default.pt``). Depth maps are cached per frame as KITTI depth PNGs in
``<out>/detection/depth/<kind>/<id>.png`` (a frame is done when its PNGs exist; other completion weights or
post-processing settings discard the cache). Depth inputs take their points with ``detection.dense_policy``
(default the paper's: the scan's points first, filled up to N with depth-map points).

Stages: frustum shards (``<out>/detection/frustums/<split>/<input>/``) and training runs are cached stages with
manifests; depth maps are per-frame work that honours ``--workers`` and ``--shard i/N`` (with a shard, only that
shard's depth maps are computed and the command stops there: rerun without ``--shard`` to finish).

Detection files: rows naming a frame that is neither listed in ``ImageSets/<split>.txt`` nor on disk are an error;
rows for listed frames whose files are absent are skipped (the split is scored on the frames present).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import math
import shutil
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from pipeline.config import ExperimentConfig, load_config
from pipeline.config.detection import DETECTION_INPUTS, DetectionConfig
from pipeline.errors import DataError
from pipeline.fsutil import write_text_atomic
from pipeline.kitti.layouts import ObjectFrame, ObjectLayout
from pipeline.runs.common import DataSource, add_run_args, resolve_data
from pipeline.stages import Shard

log = logging.getLogger("pipeline")

WEIGHTS_ROOT = Path(__file__).resolve().parents[1] / "weights"
DEFAULT_WEIGHTS_DIR = WEIGHTS_ROOT / "detection"
DEFAULT_COMPLETION_WEIGHTS = WEIGHTS_ROOT / "completion_default.pt"
DEPTH_KINDS = ("pseudo", "dense", "dense_pp")
NETWORK_KINDS = ("dense", "dense_pp")
CLASSES = ("Car", "Pedestrian", "Cyclist")
DIFFS = ("Eas.", "Mod.", "Har.")
INPUT_LABELS = {"sparse": "Sparse LiDAR", "dense": "DenseLiDAR (w/o PP)", "dense_pp": "DenseLiDAR (w PP)",
                "pseudo": "Pseudo depth (IP-Basic)"}
PAPER_TABLE5 = {
    # The paper's Table 5: F-PointNet AP_3D (R40, %) on KITTI val; (easy, moderate, hard) per class.
    "Sparse LiDAR": {"Car": (83.83, 71.17, 63.28), "Pedestrian": (64.93, 55.61, 49.14),
                     "Cyclist": (76.20, 56.91, 53.07)},
    "DeepLiDAR": {"Car": (78.99, 62.13, 53.93), "Pedestrian": (63.98, 54.05, 46.73), "Cyclist": (62.42, 44.72, 41.53)},
    "DCU": {"Car": (78.43, 61.43, 51.39), "Pedestrian": (59.95, 50.74, 43.15), "Cyclist": (62.84, 43.39, 41.18)},
    "DenseLiDAR (w/o PP)": {"Car": (84.47, 68.92, 61.21), "Pedestrian": (67.22, 56.50, 48.92),
                            "Cyclist": (79.95, 55.75, 51.43)},
    "DenseLiDAR (w PP)": {"Car": (85.52, 72.33, 64.39), "Pedestrian": (69.88, 60.88, 52.36),
                          "Cyclist": (83.70, 60.16, 56.02)},
}
PAPER_ROW = {"sparse": "Sparse LiDAR", "dense": "DenseLiDAR (w/o PP)", "dense_pp": "DenseLiDAR (w PP)"}


# ----------------------------------------------------------------------------------------- CLI
def register(groups) -> None:
    t = groups["train"].add_parser(
        "detection", help="train F-PointNet v1 on frustums of one input (sparse, dense, dense_pp, pseudo)",
        description="Train F-PointNet v1 on frustums of the train split's ground-truth boxes for one input; "
        "writes <out>/detection/weights/<input>.pt.")
    add_run_args(t)
    t.add_argument("--input", required=True, choices=DETECTION_INPUTS, help="point source of the frustums")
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
                   help="comma-separated inputs among sparse,dense,dense_pp,pseudo (default: detection.inputs)")
    r.add_argument("--detections", type=Path, default=None, metavar="FILE",
                   help="2D detections in F-PointNet's format (default <object>/rgb_detections/"
                   "rgb_detection_<split>.txt)")
    r.add_argument("--weights", type=Path, default=None, metavar="DIR",
                   help="folder with one checkpoint <input>.pt per input (default: the shipped weights)")
    r.add_argument("--train", action="store_true",
                   help="train each input's detector on the train split first (cached) and use those weights")
    r.add_argument("--export-pickle", action="store_true",
                   help="also write the frustums in F-PointNet's own pickle layout")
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


def data_for(args: argparse.Namespace, cfg: ExperimentConfig) -> DataSource:
    return resolve_data(args.data or cfg.data.root, "object", cfg.data.synth_preset, cfg.data.synth_seed,
                        getattr(args, "workers", 1))


def input_source(name: str, cfg: DetectionConfig) -> tuple[str, str]:
    """(frustum source, policy) of an input: the scan alone for ``sparse``, else the depth map with the policy."""
    return ("sparse", "pure") if name == "sparse" else (name, cfg.dense_policy)


# ----------------------------------------------------------------------------------------- depth maps
@dataclass(frozen=True)
class DepthJob:
    """Per-frame depth maps for the detection inputs (picklable for worker processes)."""

    root: str
    kinds: tuple[str, ...]
    weights: Optional[str]
    device: str
    pp_mode: str
    pp_threshold_m: float

    def path(self, kind: str, frame_id: str) -> Path:
        return Path(self.root) / kind / f"{frame_id}.png"

    def done(self, frame: ObjectFrame) -> bool:
        return all(self.path(k, frame.frame_id).is_file() for k in self.kinds)



def _completer(weights: str, device: str):
    from pipeline.completion.infer import cached_completer

    return cached_completer(weights, device)


def depth_frame(job: DepthJob, frame: ObjectFrame) -> None:
    """Sparse depth of the scan in image_2, then pseudo / dense / dense_pp maps [m] as KITTI depth PNGs."""
    from pipeline.kitti.calib import read_object_calib
    from pipeline.kitti.files import read_image, read_velodyne, write_depth_png
    from pipeline.kitti.geometry import sparse_depth_from_scan

    calib = read_object_calib(frame.calib)
    rgb = read_image(frame.image_2)
    sparse = sparse_depth_from_scan(read_velodyne(frame.velodyne), calib, rgb.shape[:2], cam=2)
    if any(k in NETWORK_KINDS for k in job.kinds):
        from pipeline.runs.completion import pp_threshold

        res = _completer(job.weights, job.device)(rgb, sparse, pp_threshold=pp_threshold(job.pp_mode,
                                                                                         job.pp_threshold_m))
        maps = {"pseudo": res.inputs.pseudo, "dense": res.dense, "dense_pp": res.dense_pp}
    else:
        from pipeline.completion.pseudo_depth import pseudo_depth

        maps = {"pseudo": pseudo_depth(sparse)}
    for k in job.kinds:
        write_depth_png(job.path(k, frame.frame_id), maps[k])


def completion_weights(cfg: ExperimentConfig) -> Path:
    """The completion checkpoint for the dense inputs; DataError when it is absent."""
    p = Path(cfg.completion.weights) if cfg.completion.weights else DEFAULT_COMPLETION_WEIGHTS
    if not p.is_file():
        raise DataError("completion weights not found (train with `pipeline train completion` and set "
                        "completion.weights, or use --inputs sparse)", p)
    return p


def depth_identity(kind: str, cfg: ExperimentConfig, data_root: Path) -> dict:
    """What the cached depth maps of ``kind`` depend on: the data tree, the completion weights, the PP settings."""
    ident: dict = {"kind": kind, "data": str(Path(data_root).resolve())}
    if kind == "pseudo":
        return ident
    w = completion_weights(cfg)
    st = w.stat()
    ident.update(weights=str(w.resolve()), size=st.st_size, mtime_ns=st.st_mtime_ns)
    if kind == "dense_pp":
        ident["pp"] = [cfg.completion.pp_mode, cfg.completion.pp_threshold_m]
    return ident


def ensure_depth(frames: Sequence[ObjectFrame], kinds: Sequence[str], cfg: ExperimentConfig, out: Path,
                 data_root: Path, workers: int = 1, shard: Shard = Shard(), desc: str = "depth") -> DepthJob:
    """Compute the depth maps of ``kinds`` for ``frames`` (of the tree ``data_root``) not cached yet (this shard's).

    The cache of a kind is discarded when its identity (:func:`depth_identity`) changed: another data tree, other
    completion weights or post-processing settings.
    """
    from pipeline.stages import map_frames

    if any(k in NETWORK_KINDS for k in kinds):
        kinds = (*kinds, *NETWORK_KINDS)  # one network pass gives both: keep both
    kinds = tuple(k for k in DEPTH_KINDS if k in kinds)
    root = out / "detection" / "depth"
    for k in kinds:
        stamp = root / k / "identity.json"
        ident = depth_identity(k, cfg, data_root)
        if stamp.is_file() and json.loads(stamp.read_text()) != ident:
            log.info("depth %s: other data or completion settings, cached maps discarded", k)
            shutil.rmtree(root / k)
        write_text_atomic(stamp, json.dumps(ident, sort_keys=True) + "\n")
    needs_net = any(k in NETWORK_KINDS for k in kinds)
    job = DepthJob(str(root), kinds, str(completion_weights(cfg)) if needs_net else None, cfg.completion.device,
                   cfg.completion.pp_mode, cfg.completion.pp_threshold_m)
    if kinds:
        map_frames(partial(depth_frame, job), list(frames), workers=workers, shard=shard, done=job.done,
                   desc=f"{desc} ({', '.join(kinds)})")
    return job


# ----------------------------------------------------------------------------------------- frustums
@dataclass(frozen=True)
class FrustumJob:
    """Per-frame frustum extraction for one input (picklable)."""

    source: str
    policy: str
    n_points: int
    depth_root: Optional[str]
    labelled: bool
    jitter: float
    augment: int
    min_height: float
    min_points: int
    seed: int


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
        depth = read_depth_png(Path(job.depth_root) / job.source / f"{frame.frame_id}.png")
        if depth.shape != (info.height, info.width):
            raise DataError(f"depth map is {depth.shape[1]}x{depth.shape[0]} but image_2 is "
                            f"{info.width}x{info.height}", Path(job.depth_root) / job.source)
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


def frustum_stage(split: str, name: str, frames: Sequence[ObjectFrame], cfg: ExperimentConfig, out: Path,
                  data_root: Path, *, n_points: int, detections=None, detections_path: Optional[Path] = None,
                  workers: int = 1, export_pickle: bool = False):
    """The frustum shard of ``split`` for input ``name`` (cached stage); returns the FrustumSet.

    Without ``detections`` the frustums come from the ground-truth boxes (training frustums, jittered).
    """
    from detection.export import read_shard, shard_path, write_fpointnet_pickle, write_shard
    from detection.frustum import FrustumSet
    from pipeline.stages import Stage, map_frames, run_stage

    dc = cfg.detection
    source, policy = input_source(name, dc)
    labelled = detections is None
    stage_dir = out / "detection" / "frustums" / split / name
    depth_root = out / "detection" / "depth"
    job = FrustumJob(source, policy, int(n_points), str(depth_root) if source != "sparse" else None, labelled,
                     dc.jitter, dc.augment_per_box, dc.min_box_height_px, dc.min_points, dc.seed)
    inputs = [frames[0].label_2.parent] if labelled and frames and frames[0].label_2 else []
    if detections_path is not None:
        inputs.append(detections_path)
    # the identity of the depth maps counts, not the folder they lie in
    extra = {"job": {**asdict(job), "depth_root": None}, "frames": [f.frame_id for f in frames],
             "data": str(Path(data_root).resolve()),
             "depth": None if source == "sparse" else depth_identity(source, cfg, data_root)}
    stage = Stage(f"frustums-{split}-{name}", stage_dir, None, inputs=inputs, extra=extra)
    shard_file = shard_path(stage_dir, split, source, policy)

    def work(d: Path) -> dict:
        if labelled:
            items = [(f, None) for f in frames]
        else:
            items = [(f, detections.select(detections.frame_ids == int(f.frame_id))) for f in frames]
        res = map_frames(partial(frustum_frame, job), items, workers=workers, desc=f"frustums {split} {name}")
        sets = [fs for _, fs in res]
        fs = FrustumSet.concat(sets) if sets else FrustumSet.empty(n_points, labelled, source, policy)
        write_shard(shard_file, fs)
        return {"frustums": len(fs), "shard": shard_file.name}

    run_stage(stage, work)
    fs = read_shard(shard_file)
    if export_pickle:
        pk = shard_file.with_suffix(".pickle")
        if not pk.is_file() or pk.stat().st_mtime_ns < shard_file.stat().st_mtime_ns:
            write_fpointnet_pickle(pk, fs)
    return fs


# ----------------------------------------------------------------------------------------- training
def train_config(dc: DetectionConfig):
    from detection.train import TrainConfig

    return TrainConfig(width=dc.width, n_points=dc.n_points, n_object_points=dc.m_points, epochs=dc.epochs,
                       batch_size=dc.batch_size, lr=dc.lr, lr_decay=dc.lr_decay, decay_every=dc.decay_every,
                       min_lr=dc.min_lr, weight_decay=dc.weight_decay, flip=dc.flip, shift=dc.shift,
                       dropout=dc.dropout, seed=dc.seed, device=dc.device, classes=CLASSES)


TRAIN_KEYS = ("width", "n_points", "m_points", "epochs", "batch_size", "lr", "lr_decay", "decay_every", "min_lr",
              "weight_decay", "flip", "shift", "dropout", "jitter", "augment_per_box", "min_box_height_px",
              "max_train_frames", "seed", "dense_policy")


@dataclass(frozen=True)
class TrainedDetector:
    """A trained input's detector: weights file, final epoch loss, frustums and frames it saw."""

    input: str
    weights: Path
    final_loss: Optional[float]
    frustums: int
    frames: int


def _drop_stale_resume(ckpt: Path, tcfg) -> None:
    """Remove ``last.pt`` when it was trained with other settings (``epochs`` may differ: that resumes)."""
    from detection.train import read_checkpoint

    if not ckpt.is_file():
        return
    try:
        old = dict(read_checkpoint(ckpt)["meta"].get("train_config", {}))
    except DataError:
        old = {}
    new = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(tcfg).items()}
    old.pop("epochs", None)
    new.pop("epochs", None)
    if old != new:
        log.info("training state %s has other settings: starting afresh", ckpt)
        ckpt.unlink()


def train_input(name: str, cfg: ExperimentConfig, src: DataSource, out: Path, *, workers: int = 1,
                export_pickle: bool = False, progress: Optional[Callable[[str], None]] = None) -> TrainedDetector:
    """Train the detector of input ``name`` on the train split (cached); weights in ``<out>/detection/weights``."""
    from detection.export import shard_path
    from detection.train import save_checkpoint, train
    from pipeline.stages import Stage, run_stage
    from pipeline.torchutil import dist_env

    dc = cfg.detection
    frames = ObjectLayout(src.root).frames("train")
    if dc.max_train_frames is not None:
        frames = frames[: dc.max_train_frames]
    if not frames:
        raise DataError("no train frames with a scan and an image", ObjectLayout(src.root).split_file("train"))
    source, policy = input_source(name, dc)
    if source != "sparse":
        ensure_depth(frames, (source,), cfg, out, src.root, workers=workers, desc="depth train")
    fs = frustum_stage("train", name, frames, cfg, out, src.root, n_points=dc.n_points, workers=workers,
                       export_pickle=export_pickle)
    if len(fs) < 2:
        raise DataError(f"only {len(fs)} training frustums for input {name!r}: too few to train",
                        out / "detection" / "frustums" / "train" / name)
    tcfg = train_config(dc)
    train_dir = out / "detection" / "train" / name
    weights = out / "detection" / "weights" / f"{name}.pt"
    stage = Stage(f"train-detection-{name}", train_dir, dc, TRAIN_KEYS,
                  inputs=[shard_path(out / "detection" / "frustums" / "train" / name, "train", source, policy)],
                  extra={"input": name, "source": source, "policy": policy, "weights": str(weights)})

    def work(d: Path) -> dict:
        _drop_stale_resume(d / "last.pt", tcfg)
        res = train(fs, tcfg, d, log=progress)
        extra = {"input": name, "source": source, "policy": policy, "data": src.label, "frustums": len(fs),
                 "frames": len(frames)}
        if source in NETWORK_KINDS:  # which completion model made the training depth maps
            w = completion_weights(cfg)
            extra["completion_weights"] = {"path": str(w), "sha256": hashlib.sha256(w.read_bytes()).hexdigest()}
        if dist_env().is_main:  # under torchrun, rank 0 exports the weights
            save_checkpoint(weights, res.model, None, tcfg.epochs - 1, tcfg, res.history, extra)
        last = res.history[-1] if res.history else {}
        return {"weights": str(weights), "final_loss": last.get("total"), "epochs": tcfg.epochs,
                "frustums": len(fs), "frames": len(frames), "data": src.label}

    m = run_stage(stage, work)
    if not weights.is_file() and dist_env().is_main:  # stage complete, exported weights removed: export again
        from detection.train import load_model

        model, meta = load_model(train_dir / "last.pt")
        save_checkpoint(weights, model, None, int(meta["epoch"]), tcfg, list(meta.get("history", [])),
                        {"input": name, "source": source, "policy": policy, "data": src.label,
                         "frustums": len(fs), "frames": len(frames)})
    r = m.get("results", {})
    return TrainedDetector(name, weights, r.get("final_loss"), len(fs), len(frames))


def run_train(args: argparse.Namespace) -> int:
    from pipeline.stages import setup_run_log

    cfg = experiment_config(args)
    src = data_for(args, cfg)
    log_path = setup_run_log(args.out / "detection" / "train" / args.input)
    res = train_input(args.input, cfg, src, args.out, workers=args.workers, export_pickle=args.export_pickle,
                      progress=lambda m: print(m, flush=True))
    print(f"input {res.input}: {res.frustums} training frustums from {res.frames} frames ({src.label}); "
          f"final loss {res.final_loss if res.final_loss is None else round(res.final_loss, 4)}")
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


def load_detector(name: str, weights_dir: Path, cfg: DetectionConfig, device: str):
    """The model and meta of ``<weights_dir>/<name>.pt``; DataError when missing or not covering the classes."""
    from detection.train import load_model
    from pipeline.torchutil import device_for

    path = weights_dir / f"{name}.pt"
    if not path.is_file():
        raise DataError(f"no checkpoint for input {name!r} (train it with `pipeline train detection --input "
                        f"{name}`, or run with --train)", path)
    model, meta = load_model(path, CLASSES, map_location=device_for(device))
    extra = dict(meta.get("extra", {}))
    src_pol = input_source(name, cfg)
    if extra.get("input") not in (None, name):
        log.warning("%s was trained for input %r, used here for %r", path, extra.get("input"), name)
    if "policy" in extra and (extra.get("source"), extra.get("policy")) != src_pol:
        log.warning("%s was trained on %s/%s frustums, evaluated on %s/%s", path, extra.get("source"),
                    extra.get("policy"), *src_pol)
    return model, meta, path


# ----------------------------------------------------------------------------------------- scoring and reports
def _finite(v: float) -> Optional[float]:
    return float(v) if v is not None and math.isfinite(float(v)) else None


def ap_block(result) -> dict:
    """{class: {"3d": [e, m, h], "bev": [..], "2d": [..]}} of a DetectionResult, R40, percent.

    None where the difficulty has no valid ground truth (the devkit would print 0 there, which reads as a
    detector that found nothing) or the value is not finite.
    """
    table = result.ap(40)
    return {c: {k: [_finite(x) if int(n) > 0 else None for x, n in zip(table[c][k], result.num_gt[c])]
                for k in ("3d", "bev", "2d")} for c in CLASSES}


def _cell(v: Optional[float]) -> str:
    return "n/a" if v is None else f"{v:.2f}"


def markdown_summary(summary: dict, data_label: str, synthetic: bool, weights_notes: dict[str, str]) -> str:
    """summary.md: the paper's Table 5 layout for these inputs, the paper's KITTI rows beside, BEV / 2D below."""
    split = summary["split"]
    head = "| Input | " + " | ".join(f"{c} {d}" for c in CLASSES for d in DIFFS) + " | frustums |"
    sep = "|---" * (2 + 3 * len(CLASSES)) + "|"
    lines = [f"# F-PointNet 3D detection, {split} split: sparse LiDAR vs DenseLiDAR depth", "",
             f"Data: {data_label} ({summary['frames']} frames)."]
    if synthetic:
        lines.append("These are results on SYNTHETIC data: they are not KITTI results and do not compare "
                     "with the paper's numbers as such.")
    else:
        lines.append("Results on the given KITTI-layout data; the detector weights are listed below "
                     "(weights trained on the synthetic world make these numbers synthetic-to-real transfer).")
    lines += ["", "## AP_3D (R40, %) — the paper's Table 5 layout (IoU 0.7 Car, 0.5 Pedestrian / Cyclist)", "",
              head[:-len(" frustums |")] + " paper's KITTI Mod. Car / Ped / Cyc | frustums |",
              sep + "---|"]
    for name, block in summary["inputs"].items():
        cells = [_cell(v) for c in CLASSES for v in block[c]["3d"]]
        paper = PAPER_TABLE5.get(PAPER_ROW.get(name, ""), None)
        beside = " / ".join(f"{paper[c][1]:.2f}" for c in CLASSES) if paper else "-"
        lines.append(f"| {INPUT_LABELS[name]} (`{name}`) | " + " | ".join(cells) + f" | {beside} | "
                     f"{summary['frustums'][name]} |")
    lines += ["", "## The paper's KITTI numbers (Table 5: F-PointNet AP_3D R40 on KITTI val, %)", "",
              head[:-len(" frustums |")], sep[:-4]]
    for row, vals in PAPER_TABLE5.items():
        lines.append(f"| paper, KITTI: {row} | " + " | ".join(f"{v:.2f}" for c in CLASSES for v in vals[c]) + " |")
    for metric, title in (("bev", "AP_BEV"), ("2d", "AP_2D")):
        lines += ["", f"## {title} (R40, %)", "", head[:-len(" frustums |")], sep[:-4]]
        for name, block in summary["inputs"].items():
            lines.append(f"| {INPUT_LABELS[name]} (`{name}`) | "
                         + " | ".join(_cell(v) for c in CLASSES for v in block[c][metric]) + " |")
    lines += ["", "n/a: no valid ground truth of that class and difficulty in these frames.", "", "## Detectors", ""]
    for name, note in weights_notes.items():
        lines.append(f"- `{name}`: {note}")
    return "\n".join(lines) + "\n"


def write_figures(fig_dir: Path, frames: Sequence[ObjectFrame], inputs: Sequence[str], results: dict,
                  depth_root: Path, cfg: DetectionConfig) -> list[Path]:
    """Bird's-eye views of the first frames with ground truth: each input's points, GT (green), predictions (red)."""
    from detection.frustum import FramePoints
    from pipeline.kitti.calib import read_object_calib
    from pipeline.kitti.files import read_depth_png, read_labels, read_png_info, read_velodyne
    from pipeline.kitti.geometry import box_corners, depth_map_to_rect
    from pipeline.viz import save_bev_clouds

    written: list[Path] = []
    for frame in frames:
        if len(written) >= cfg.figure_frames * len(inputs):
            break
        gt = read_labels(frame.label_2)
        gt = gt.select(np.isin(gt.type, CLASSES))
        if len(gt) == 0:
            continue
        calib = read_object_calib(frame.calib)
        info = read_png_info(frame.image_2)
        sparse = FramePoints.build(calib, (info.height, info.width), read_velodyne(frame.velodyne)).sparse_rect
        gt_corners = box_corners(gt.dimensions, gt.location, gt.rotation_y)
        for name in inputs:
            pts = sparse[:, :3]
            source, policy = input_source(name, cfg)
            caption = "scan"
            if source != "sparse":
                dense = depth_map_to_rect(read_depth_png(depth_root / source / f"{frame.frame_id}.png"), calib.P[2])[0]
                pts = np.concatenate([pts, dense]) if policy == "sparse_fill" else dense
                caption = f"{source} depth" + (" + scan" if policy == "sparse_fill" else "")
            det = results[name].get(int(frame.frame_id))
            boxes = [(gt_corners, "lime")]
            n_det = 0
            if det is not None and len(det):
                keep = det.select(det.score >= cfg.figure_min_score)
                n_det = len(keep)
                if n_det:
                    boxes.append((box_corners(keep.dimensions, keep.location, keep.rotation_y), "red"))
            path = fig_dir / f"bev_{frame.frame_id}_{name}.png"
            save_bev_clouds(path, [(caption, pts)], boxes=boxes,
                            title=f"frame {frame.frame_id}, input {name}\nGT green ({len(gt)}), predicted red "
                            f"({n_det}, score >= {cfg.figure_min_score:g})")
            written.append(path)
    return written


# ----------------------------------------------------------------------------------------- run
@dataclass(frozen=True)
class DetectionRunResult:
    """What ``run detection`` produced: the summary (summary.json's content) and where it lies."""

    summary: dict
    summary_path: Optional[Path]
    complete: bool


def run_detection(cfg: ExperimentConfig, src: DataSource, out: Path, *, split: str = "val",
                  inputs: Sequence[str] = ("sparse", "dense", "dense_pp"), detections_path: Optional[Path] = None,
                  weights_dir: Optional[Path] = None, train_first: bool = False, workers: int = 1,
                  shard: Shard = Shard(), export_pickle: bool = False,
                  progress: Optional[Callable[[str], None]] = None) -> DetectionRunResult:
    """Depth maps, frustums, inference, result files, AP and reports for ``inputs`` on ``split``."""
    from detection.infer import labels_by_frame, predict
    from pipeline.eval.detection import evaluate_detection, format_table, read_detection_frames
    from pipeline.kitti.files import write_labels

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
    models: dict = {}
    if not train_first:
        wdir = Path(weights_dir) if weights_dir is not None else (
            Path(dc.weights_dir) if dc.weights_dir else DEFAULT_WEIGHTS_DIR)
        for name in inputs:
            models[name] = load_detector(name, wdir, dc, dc.device)
    kinds = [input_source(n, dc)[0] for n in inputs if n != "sparse"]
    ensure_depth(frames, kinds, cfg, out, src.root, workers=workers, shard=shard, desc=f"depth {split}")
    if not shard.is_whole:
        return DetectionRunResult({}, None, False)
    if train_first:
        for name in inputs:
            t = train_input(name, cfg, src, out, workers=workers, export_pickle=export_pickle, progress=progress)
            models[name] = load_detector(name, t.weights.parent, dc, dc.device)

    run_dir = out / "detection" / split
    ids = [f.frame_id for f in frames]
    summary = {"data": src.label, "split": split, "recall_points": 40, "inputs": {}, "frames": len(frames),
               "frustums": {}}
    results_by_input: dict = {}
    notes: dict[str, str] = {}
    for name in inputs:
        model, meta, wpath = models[name]
        fs = frustum_stage(split, name, frames, cfg, out, src.root, n_points=model.n_points, detections=dets,
                           detections_path=det_path, workers=workers, export_pickle=export_pickle)
        pred = predict(model, fs, batch_size=dc.infer_batch_size, device=next(model.parameters()).device,
                       classes=CLASSES, seed=dc.seed)
        per_frame = labels_by_frame(pred, [int(i) for i in ids])
        data_dir = run_dir / name / "data"
        data_dir.mkdir(parents=True, exist_ok=True)
        for stale in data_dir.glob("*.txt"):
            if stale.stem not in ids:
                stale.unlink()
        for fid in ids:
            write_labels(data_dir / f"{fid}.txt", per_frame[int(fid)])
        _, gts, det_frames = read_detection_frames(frames[0].label_2.parent, data_dir, ids)
        res = evaluate_detection(gts, det_frames, CLASSES)
        summary["inputs"][name] = ap_block(res)
        summary["frustums"][name] = len(fs)
        results_by_input[name] = {int(fid): d for fid, d in zip(ids, det_frames)}
        extra = dict(meta.get("extra", {}))
        notes[name] = (f"{wpath} (width {model.width:g}, N {model.n_points}, M {model.n_object_points}, "
                       f"{int(meta.get('epoch', -1)) + 1} epochs, trained on {extra.get('data', 'unknown data')})")
        log.info("detection %s %s:\n%s", split, name, format_table(res, 40))
    write_text_atomic(run_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    write_text_atomic(run_dir / "summary.md", markdown_summary(summary, src.label, src.is_synthetic, notes))
    write_figures(run_dir / "figures", frames, inputs, results_by_input, out / "detection" / "depth", dc)
    return DetectionRunResult(summary, run_dir / "summary.json", True)


def run_predict(args: argparse.Namespace) -> int:
    from pipeline.stages import setup_run_log

    cfg = experiment_config(args)
    inputs = parse_inputs(args.inputs, cfg.detection.inputs)
    src = data_for(args, cfg)
    setup_run_log(args.out / "detection" / args.split)
    res = run_detection(cfg, src, args.out, split=args.split, inputs=inputs, detections_path=args.detections,
                        weights_dir=args.weights, train_first=args.train, workers=args.workers, shard=args.shard,
                        export_pickle=args.export_pickle, progress=lambda m: print(m, flush=True))
    if not res.complete:
        print(f"shard {args.shard}: depth maps done; rerun without --shard to detect and score")
        return 0
    print((res.summary_path.parent / "summary.md").read_text())
    print(f"summary: {res.summary_path}")
    return 0


__all__ = ["register", "run_detection", "train_input", "ensure_depth", "frustum_stage", "load_detections",
           "markdown_summary", "DetectionRunResult", "TrainedDetector"]
