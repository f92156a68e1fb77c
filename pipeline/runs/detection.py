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
``pipeline/weights/completion_default.pt``). Depth maps are made by :mod:`pipeline.runs.depth_maps` and cached
per frame as KITTI depth PNGs in ``<out>/detection/depth/<group>/<kind>/<id>.png`` (``pseudo/pseudo``,
``completion/dense``, ``completion/dense_pp``). Depth inputs take their points with ``detection.dense_policy``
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
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from pipeline.config import ExperimentConfig, load_config
from pipeline.config.detection import DETECTION_INPUTS, DetectionConfig
from pipeline.errors import DataError
from pipeline.fsutil import write_text_atomic
from pipeline.kitti.layouts import ObjectFrame, ObjectLayout
from pipeline.runs.common import DataSource, add_run_args, resolve_data
from pipeline.runs.depth_maps import (
    NETWORK_KINDS,
    DepthItem,
    DepthMaps,
    completion_weights,
    ensure_depth_maps,
    map_folder,
)
from pipeline.runs.detection_figures import write_figures
from pipeline.runs.detection_report import CLASSES, DetectionSummary, ap_block, markdown_summary
from pipeline.stages import Shard

log = logging.getLogger("pipeline")

WEIGHTS_ROOT = Path(__file__).resolve().parents[1] / "weights"
DEFAULT_WEIGHTS_DIR = WEIGHTS_ROOT / "detection"


# ----------------------------------------------------------------------------------------- CLI
def register(groups) -> None:
    t = groups["train"].add_parser(
        "detection", help="train F-PointNet v1 on frustums of one input (sparse, dense, dense_pp, pseudo)",
        description="Train F-PointNet v1 on frustums of the train split's ground-truth boxes for one input; "
        "writes <out>/detection/weights/<input>.pt.")
    add_run_args(t, per_frame=False)  # training is not per-frame work: no --shard
    t.add_argument("--workers", type=int, default=1,
                   help="worker processes for the depth maps and frustums it needs first (default 1)")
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
    stage_dir = out / "detection" / "frustums" / split / name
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
        res = train(fs, tcfg, d, log=progress)  # resumes last.pt only if made with these settings and frustums
        extra = {"input": name, "source": source, "policy": policy, "data": src.label, "frustums": len(fs),
                 "frames": len(frames)}
        if source in NETWORK_KINDS:  # which completion model made the training depth maps
            w = completion_weights(cfg.completion)
            extra["completion_weights"] = {"path": str(w), "sha256": hashlib.sha256(w.read_bytes()).hexdigest()}
        if dist_env().is_main:  # under torchrun, rank 0 exports the weights
            save_checkpoint(weights, res.model, None, tcfg.epochs - 1, tcfg, res.history, extra, data=res.data)
        last = res.history[-1] if res.history else {}
        return {"weights": str(weights), "final_loss": last.get("total"), "epochs": tcfg.epochs,
                "frustums": len(fs), "frames": len(frames), "data": src.label}

    m = run_stage(stage, work)
    if not weights.is_file() and dist_env().is_main:  # stage complete, exported weights removed: export again
        from detection.train import frustum_digest, load_model

        model, meta = load_model(train_dir / "last.pt")
        save_checkpoint(weights, model, None, int(meta["epoch"]), tcfg, list(meta.get("history", [])),
                        {"input": name, "source": source, "policy": policy, "data": src.label,
                         "frustums": len(fs), "frames": len(frames)}, data=frustum_digest(fs))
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
    maps = ensure_depth(frames, kinds, cfg, out, src.root, workers=workers, shard=shard, desc=f"depth {split}")
    if not shard.is_whole or not maps.complete:
        return DetectionRunResult({}, None, False)
    if train_first:
        for name in inputs:
            t = train_input(name, cfg, src, out, workers=workers, export_pickle=export_pickle, progress=progress)
            models[name] = load_detector(name, t.weights.parent, dc, dc.device)

    run_dir = out / "detection" / split
    ids = [f.frame_id for f in frames]
    blocks: dict = {}
    frustum_counts: dict[str, int] = {}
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
        blocks[name] = ap_block(res)
        frustum_counts[name] = len(fs)
        results_by_input[name] = {int(fid): d for fid, d in zip(ids, det_frames)}
        extra = dict(meta.get("extra", {}))
        notes[name] = (f"{wpath} (width {model.width:g}, N {model.n_points}, M {model.n_object_points}, "
                       f"{int(meta.get('epoch', -1)) + 1} epochs, trained on {extra.get('data', 'unknown data')})")
        log.info("detection %s %s:\n%s", split, name, format_table(res, 40))
    summary = DetectionSummary(src.label, split, len(frames), blocks, frustum_counts)
    write_text_atomic(run_dir / "summary.json", json.dumps(summary.to_json(), indent=2) + "\n")
    write_text_atomic(run_dir / "summary.md", markdown_summary(summary, src.label, src.is_synthetic, notes))
    write_figures(run_dir / "figures", frames, {n: input_source(n, dc) for n in inputs}, results_by_input,
                  maps, dc)
    return DetectionRunResult(summary.to_json(), run_dir / "summary.json", True)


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
