"""``pipeline train completion`` and ``pipeline run completion``: DenseLiDAR on a depth-completion tree.

``run completion`` predicts every frame of a split (dense and dense + post-processing), writes the
predictions as KITTI depth PNGs named like the GT (``<out>/completion/<split>/pred/{dense,dense_pp}/`` +
the GT's path below the split folder), scores pseudo depth, dense and dense + PP, and writes
``summary.json``, ``summary.md`` and figures. Scoring (per frame, then averaged over frames):

- ``rmse_mm``, ``mae_mm``, ``irmse_per_km``, ``imae_per_km``: the KITTI devkit metrics against GT, with the
  devkit's hole filling for ``pseudo`` and ``dense``; ``dense_pp`` is scored on the pixels it keeps (filling
  would put the removed pixels back), as the paper's post-processing table, with ``gt_kept_pct``;
- ``rmse_gt_plus_mm`` and ``rmse_edge_mm``: the paper's metrics against GT+ (GT + rectified sparse);
- ``density``: share of image pixels with a value.

``--backend onnxruntime --weights MODEL.onnx`` runs the network on onnxruntime (a model of ``pipeline export
onnx``) instead of torch; ``summary.json`` (``"backend"``), ``summary.md`` and the prediction stage's identity
(``settings.backend``, for any backend but torch) say which ran.

Speed is not a per-frame score (frames run in cold processes, in workers, on other machines with ``--shard``):
``summary.json``'s ``speed`` block is measured apart by the process that writes the summary
(:mod:`pipeline.runs.completion_speed`): frames per second on the split's first frame, network only and end to end
(pseudo depth, rectification and post-processing on the CPU included), fp32 and bf16 (``None`` with a reason where
bf16 cannot run), after a warm-up, CUDA synchronised before each clock read, with the device's name and torch's
thread count (``--speed-runs``).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from pipeline.config import ExperimentConfig, load_config
from pipeline.errors import DataError
from pipeline.fsutil import write_text_atomic
from pipeline.runs.common import DataSource, add_run_args, resolve_data, resolve_training_data
from pipeline.stages import positive_int

METHODS = ("pseudo", "dense", "dense_pp")
PAPER_VAL = {  # paper Table 3, DenseLiDAR on KITTI val (mm); for the side-by-side in summary.md
    "rmse_mm": 795.97, "rmse_gt_plus_mm": 1335.20, "rmse_edge_mm": 2171.76}


def register(groups) -> None:
    t = groups["train"].add_parser("completion", help="train the DenseLiDAR unit on a depth-completion tree",
                                   description="Train on the train split (paper schedule; see configs/).")
    add_run_args(t, per_frame=False)
    t.add_argument("--seed", type=int, default=None, help="random seed (default: run.seed of the config)")
    t.add_argument("--name", default=None, help="run name (default: the config's name)")
    t.add_argument("--workers", type=positive_int, default=1,
                   help="worker processes rendering the embedded worlds it needs first (default 1)")
    t.set_defaults(func=run_train)

    r = groups["run"].add_parser("completion", help="predict a split, score it, write tables and figures")
    add_run_args(r)
    r.add_argument("--split", default="val", help="split of the depth-completion tree (default val)")
    r.add_argument("--weights", type=Path, default=None,
                   help="checkpoint (default: the shipped weights); with --backend onnxruntime an exported .onnx")
    r.add_argument("--backend", choices=("torch", "onnxruntime"), default="torch",
                   help="runtime of the network: torch (a .pt checkpoint) or onnxruntime (a model written by "
                   "`pipeline export onnx`; default %(default)s)")
    r.add_argument("--max-frames", type=positive_int, default=None, help="only the first N frames (quick looks)")
    r.add_argument("--export-clouds", action="store_true", help="write each frame's cloud (dense / dense_pp) as .ply")
    r.add_argument("--speed-runs", type=int, default=None, metavar="N",
                   help="timed calls per speed figure after the warm-up (default 5; 0: no speed figures)")
    r.set_defaults(func=run_predict)


def experiment_config(args: argparse.Namespace) -> ExperimentConfig:
    return load_config(ExperimentConfig, args.config, args.overrides)


def data_for(args: argparse.Namespace, cfg: ExperimentConfig) -> DataSource:
    return resolve_data(args.data or cfg.data.root, "depth_completion", cfg.data.synth_preset, cfg.data.synth_seed,
                        getattr(args, "workers", 1))


def train_data_for(args: argparse.Namespace, cfg: ExperimentConfig) -> DataSource:
    """The data of a training: :func:`data_for`, with the extra train worlds on the embedded world."""
    return resolve_training_data(args.data or cfg.data.root, "depth_completion", cfg.data.synth_preset,
                                 cfg.data.synth_seed, cfg.data.extra_train_worlds, getattr(args, "workers", 1))


def world_train_frames(src: DataSource) -> list:
    """The train frames of ``src``'s extra train worlds, in their order, each named ``<world>/<drive>/<frame>``
    (``trainworld-seed100/2000_01_01_drive_0001_sync/0000000003``), so that names stay unique across worlds."""
    from dataclasses import replace

    from pipeline.kitti.layouts import DepthCompletionLayout

    return [replace(f, name=f"{w.name}/{f.name}") for w in src.train_worlds
            for f in DepthCompletionLayout(w.root).frames("train")]


# ----------------------------------------------------------------------------------------- training
def completion_training(ccfg, src: DataSource, out: Path, seed: int, stage_name: str,
                        progress: Callable[[str], None] = print):
    """The cached training of the unit ``ccfg`` (a :class:`CompletionConfig`) on ``src``'s train split and the
    train frames of its extra train worlds, into ``out``: returns ``(stage, work)`` for
    :func:`pipeline.stages.run_stage` (a finished training with the same settings and data is reused, a killed
    one resumes from ``last.pt``). ``train completion`` and ``run ablation`` train through it."""
    from pipeline.completion.train import train_completion
    from pipeline.config.completion import COMPLETION_STAGE_KEYS
    from pipeline.kitti.layouts import DepthCompletionLayout
    from pipeline.stages import Stage

    frames = DepthCompletionLayout(src.root).frames("train")
    extra_frames = world_train_frames(src)
    # only the settings that shape the weights (and epochs): another device or PP setting reuses the run
    worlds = src.extra_worlds_record()
    stage = Stage(stage_name, out, ccfg, COMPLETION_STAGE_KEYS,
                  inputs=[src.root / "train", *(w.root / "train" for w in src.train_worlds)],
                  extra={"seed": seed, **worlds})

    def work(out_dir: Path) -> dict:
        res = train_completion(frames, ccfg, out_dir, seed=seed, data_label=src.train_label,
                               progress=progress, extra_frames=extra_frames,
                               data_worlds=src.trained_worlds_json())
        return {"weights": str(res.weights), "final_loss": res.final_loss, "parameters": res.parameters,
                "seconds": res.seconds, "frames": len(frames) + len(extra_frames), "data": src.train_label,
                "train_hash": res.train_hash, **worlds}

    return stage, work


def run_train(args: argparse.Namespace) -> int:
    from pipeline.stages import is_finished, run_stage, setup_run_log
    from pipeline.torchutil import dist_env

    cfg = experiment_config(args)
    seed = cfg.run.seed if args.seed is None else args.seed
    name = args.name or cfg.name
    out = args.out / "completion" / "train" / name
    log_path = setup_run_log(out)
    src = train_data_for(args, cfg)
    print(f"data: {src.train_label}", flush=True)
    stage, work = completion_training(cfg.completion, src, out, seed, "train-completion",
                                      progress=lambda m: print(m, flush=True))
    if not dist_env().is_main:  # under torchrun: rank 0 owns the manifest, the others only train
        if not is_finished(stage):
            work(out)
        return 0
    m = run_stage(stage, work)
    print(f"weights: {m['results']['weights']} (log {log_path})")
    return 0


# ----------------------------------------------------------------------------------------- prediction

def score_frame(gt: np.ndarray, rectified: np.ndarray, pseudo: np.ndarray, pseudo_gt_m: np.ndarray,
                preds: dict[str, np.ndarray], seconds: Optional[dict[str, float]] = None) -> dict[str, dict[str, float]]:
    """Per-method metrics of one frame (see the module docstring); all inputs (H, W) [m]; with ``seconds``
    (per method) also ``fps``."""
    from pipeline.completion.rectify import gt_plus
    from pipeline.eval.depth import density, depth_errors, rmse_edge, rmse_gt_plus

    gtp = gt_plus(gt, rectified)
    out = {}
    for name, pred in preds.items():
        if name == "dense_pp":
            kept = (pred > 0) & (gt > 0)
            e = depth_errors(np.where(kept, pred, 0), np.where(kept, gt, 0), fill=False) if kept.any() else None
            rep = e.as_report() if e else {k: float("nan") for k in ("rmse_mm", "mae_mm", "irmse_per_km", "imae_per_km")}
            rep["gt_kept_pct"] = 100.0 * float(kept.sum()) / max(int((gt > 0).sum()), 1)
        else:
            rep = depth_errors(pred, gt, fill=True).as_report()
        rep["rmse_gt_plus_mm"] = 1e3 * rmse_gt_plus(pred, gtp)
        rep["rmse_edge_mm"] = 1e3 * rmse_edge(pred, gtp, pseudo_gt_m)
        rep["density"] = density(pred)
        if seconds is not None:
            rep["fps"] = 1.0 / max(seconds[name], 1e-9)
        out[name] = rep
    return out


@dataclass(frozen=True)
class PredictJob:
    """What a worker needs to predict one frame (picklable); frames are ``(relative GT path, DepthFrame)``."""

    weights: str
    device: str
    pred_root: str
    frames_root: str
    export_clouds: bool
    pp_mode: str
    pp_threshold_m: float
    backend: str = "torch"

    def settings(self) -> dict:
        """What changes the bytes of the predictions (the weights' hash and the data root are kept apart; the
        clouds are outputs of their own: a frame without them is redone when they are asked for)."""
        s = {"device": self.device, "pp": [self.pp_mode, self.pp_threshold_m]}
        if self.backend != "torch":  # (torch runs keep the identity they had before backends existed)
            s["backend"] = self.backend
        return s

    def key(self, item) -> str:
        return item[0]

    def inputs(self, item) -> list[Path]:
        frame = item[1]
        files = [frame.rgb, frame.sparse] + ([frame.groundtruth] if frame.groundtruth is not None else [])
        return files + (list(frame.calib) if self.export_clouds and frame.calib else [])

    def outputs(self, item) -> list[Path]:
        root, rel = Path(self.pred_root), item[0]
        files = [root / "dense" / rel, root / "dense_pp" / rel]
        if self.export_clouds:
            files += [root / "clouds" / k / Path(rel).with_suffix(".ply") for k in ("dense", "dense_pp")]
        return files

    def __call__(self, item) -> dict:
        return predict_frame(self, item)


def job_completer(job: PredictJob):
    """The completer ``job`` predicts with, loaded once per process (per-frame workers call this per frame)."""
    from pipeline.completion.backends import cached_completer

    return cached_completer(job.weights, job.backend, job.device)


def predict_frame(job: PredictJob, item: tuple[str, object]) -> dict:
    """Predict, write and score one frame; returns its metrics (kept in the frame's stage record)."""
    from pipeline.completion.dataset import load_frame
    from pipeline.completion.postprocess import pp_threshold
    from pipeline.completion.rectify import rectify
    from pipeline.kitti.files import write_depth_png
    rel, frame = item
    comp = job_completer(job)
    rgb, sparse, gt = load_frame(frame)
    if gt is None:
        raise DataError("frame has no ground truth to score", frame.sparse)
    res = comp(rgb, sparse, gt, pp_threshold=pp_threshold(job.pp_mode, job.pp_threshold_m))
    inputs = res.inputs
    rect_for_gtp = inputs.sparse_in if comp.rectification else rectify(sparse, inputs.pseudo, comp.rectify_threshold_m)
    # no per-frame timings in the scores: they would mix cold and warm frames (see the speed block)
    metrics = score_frame(gt, rect_for_gtp, inputs.pseudo, inputs.pseudo_gt,
                          {"pseudo": inputs.pseudo, "dense": res.dense, "dense_pp": res.dense_pp})
    root = Path(job.pred_root)
    write_depth_png(root / "dense" / rel, res.dense)
    write_depth_png(root / "dense_pp" / rel, res.dense_pp)
    if job.export_clouds:
        _export_clouds(root, rel, frame, res.dense, res.dense_pp)
    return metrics


def prediction_stage(job: PredictJob, data_root: Path):
    """The per-frame stage of a split's predictions (``<out>/completion/<split>/pred``)."""
    from pipeline.stages import FrameStage

    return FrameStage("completion-predictions", Path(job.pred_root), data_root, weights=[Path(job.weights)],
                      settings=job.settings())


def _export_clouds(root: Path, rel: str, frame, dense: np.ndarray, dense_pp: np.ndarray) -> None:
    import open3d as o3d

    from pipeline.fsutil import atomic_path
    from pipeline.kitti.calib import read_raw_calib
    from pipeline.kitti.geometry import depth_map_to_rect

    if frame.calib is None:
        raise DataError("--export-clouds needs the raw calibration of the drive", frame.sparse)
    calib = read_raw_calib(*frame.calib)
    for name, d in (("dense", dense), ("dense_pp", dense_pp)):
        pts, _ = depth_map_to_rect(d, calib.P[2])
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        path = root / "clouds" / name / (Path(rel).with_suffix(".ply"))
        with atomic_path(path) as tmp:
            if not o3d.io.write_point_cloud(str(tmp), pc):
                raise DataError("open3d could not write the point cloud", path)


def frame_items(root: Path, split: str) -> list[tuple[str, object]]:
    """(relative GT path below the split folder, DepthFrame) for the frames of ``split`` that have GT."""
    from pipeline.kitti.layouts import DepthCompletionLayout

    frames = DepthCompletionLayout(root).frames(split)
    items = [(str(f.groundtruth.relative_to(root / split)), f) for f in frames if f.groundtruth is not None]
    if not items:
        raise DataError(f"no frames with ground truth in split {split!r}", root / split)
    return items


def summarise(per_frame: list[dict], methods=METHODS) -> dict[str, dict[str, float]]:
    """Mean over frames of every per-method metric (NaN-aware for frames where a metric is undefined)."""
    out = {}
    for m in methods:
        keys = per_frame[0][m].keys()
        out[m] = {k: float(np.nanmean([f[m][k] for f in per_frame])) for k in keys}
    return out


def markdown_table(summary: dict, data_label: str, paper: Optional[dict] = None, speed: Optional[dict] = None,
                   backend: Optional[str] = None) -> str:
    """summary.md of ``run completion``: one row per method (means over frames), the paper's row below; with
    ``speed`` (the summary's speed block) its table after; with ``backend`` the runtime that ran the network."""
    from pipeline.report import markdown_table as table

    cols = ("rmse_mm", "mae_mm", "irmse_per_km", "imae_per_km", "rmse_gt_plus_mm", "rmse_edge_mm", "density")
    rows = [[m, *(f"{vals[c]:.4g}" if c in vals else "-" for c in cols)] for m, vals in summary.items()]
    if paper:
        rows.append(["paper: DenseLiDAR, KITTI val (Table 3)", *(f"{paper[c]:.2f}" if c in paper else "-" for c in cols)])
    lines = [f"Data: {data_label}"] + ([f"Network run by: {backend}"] if backend else []) + [
        "", table(["method", *cols], rows)]
    if "dense_pp" in summary and "gt_kept_pct" in summary["dense_pp"]:
        lines += ["", f"dense_pp is scored on the pixels it keeps: {summary['dense_pp']['gt_kept_pct']:.2f}% of the GT "
                  "pixels (no hole filling)."]
    if speed is not None:
        from pipeline.runs.completion_speed import speed_markdown

        lines += ["", speed_markdown(speed).rstrip("\n")]
    return "\n".join(lines) + "\n"


def write_figures(out: Path, item: tuple[str, object], job: PredictJob) -> None:
    from pipeline.completion.dataset import load_frame
    from pipeline.completion.postprocess import pp_threshold
    from pipeline.viz import save_depth_panels

    rel, frame = item
    rgb, sparse, gt = load_frame(frame)
    res = job_completer(job)(rgb, sparse, gt, pp_threshold=pp_threshold(job.pp_mode,
                                                                                       job.pp_threshold_m))
    inputs, dense, pp = res.inputs, res.dense, res.dense_pp
    err = np.where(gt > 0, dense - gt, np.nan)
    save_depth_panels(out / "figures" / "depth_maps.png", [
        ("RGB", rgb, "rgb"), ("sparse LiDAR", sparse, "depth"), ("pseudo depth (IP-Basic)", inputs.pseudo, "depth"),
        ("DenseLiDAR prediction", dense, "depth"), ("prediction after post-processing", pp, "depth"),
        ("prediction - GT [m] (GT pixels only)", err, "error")], title=f"{frame.name}")
    if frame.calib is not None:
        from pipeline.kitti.calib import read_raw_calib
        from pipeline.kitti.geometry import depth_map_to_rect
        from pipeline.viz import save_bev_clouds

        P2 = read_raw_calib(*frame.calib).P[2]
        save_bev_clouds(out / "figures" / "clouds_before_after_pp.png",
                        [("dense", depth_map_to_rect(dense, P2)[0]), ("dense + PP", depth_map_to_rect(pp, P2)[0])],
                        title=f"{frame.name}: bird's-eye view before / after post-processing")


def run_predict(args: argparse.Namespace) -> int:
    from pipeline.runs.depth_maps import completion_weights
    from pipeline.stages import setup_run_log

    cfg = experiment_config(args)
    src = data_for(args, cfg)
    backend = getattr(args, "backend", "torch")
    if backend == "onnxruntime" and args.weights is None:
        raise DataError("--backend onnxruntime needs --weights MODEL.onnx (write one with `pipeline export onnx "
                        "--weights CHECKPOINT --out MODEL.onnx`)")
    weights = completion_weights(cfg.completion, args.weights)
    out = args.out / "completion" / args.split
    setup_run_log(out)
    items = frame_items(src.root, args.split)[: args.max_frames]
    job = PredictJob(str(weights), cfg.completion.device, str(out / "pred"), str(src.root), args.export_clouds,
                     cfg.completion.pp_mode, cfg.completion.pp_threshold_m, backend)
    res = prediction_stage(job, src.root).run(job, items, key=job.key, inputs=job.inputs, outputs=job.outputs,
                                              workers=args.workers, shard=args.shard,
                                              desc=f"completion {args.split}")
    if not res.complete:
        print(f"shard {args.shard} done; {res.missing} frames of other shards still to predict")
        return 0
    per_frame = [res.records[job.key(it)] for it in items]
    from pipeline.runs.completion_speed import DEFAULT_RUNS, run_speed
    speed = run_speed(job_completer(job), items[0],
                      DEFAULT_RUNS if args.speed_runs is None else args.speed_runs)
    summary = {"data": src.label, "split": args.split, "frames": len(items), "weights": str(weights),
               "backend": backend, "methods": summarise(per_frame), "speed": speed}
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    write_text_atomic(out / "summary.md", markdown_table(summary["methods"], src.label, PAPER_VAL, speed, backend))
    write_figures(out, items[0], job)
    print(markdown_table(summary["methods"], src.label, PAPER_VAL, speed, backend))
    print(f"summary: {out / 'summary.json'}")
    return 0
