"""``pipeline run slam``: ORB-SLAM3 on one KITTI odometry sequence with each depth source (the paper's VI-C).

For ``--seq XX`` of an odometry tree (default: the embedded synthetic world), with ``O = <out>/slam/XX``:

1. **Depth export**, one cached stage per depth source the modes need, frame by frame (``--workers``,
   ``--shard``; a rerun resumes): ``sparse`` (the Velodyne scan projected into camera 2, nearest return per
   pixel), ``pseudo`` (IP-Basic pseudo depth of the sparse map), ``dense`` (the DenseLiDAR unit,
   ``--weights``), ``dense_pp`` (the dense map after post-processing against the pseudo depth, config
   ``completion.pp_mode``). Each source becomes an RGB-D export ``O/rgbd/<source>/`` (:mod:`slam.sequence`:
   16-bit depth PNGs, TUM lists, ORB-SLAM settings). ``--depth SOURCE=DIR`` takes a folder of depth PNGs
   instead of computing that source.
2. **Vocabulary**: ``--vocabulary FILE``, else config ``slam.vocabulary``, else ``$PYORBSLAM3_VOCAB``, else
   the project's own DBoW2 vocabulary, built once from the data's images and cached in ``<out>/cache/slam``
   (:mod:`slam.vocabulary`; nothing is downloaded).
3. **Runs**: ``slam.runs`` independent ORB-SLAM3 runs per mode, each in a child process
   (:func:`slam.orbslam.run_many`), trajectories in KITTI format (camera 0, anchored at the ground truth of
   their first frame) in ``O/<mode>/run_<k>.txt``; a mode is a cached stage too.
4. **Scoring** of each run that did not fail with the KITTI odometry devkit's t_rel / r_rel
   (:mod:`pipeline.eval.odometry`): monocular after a Sim(3) alignment (its scale is unobservable), the
   others without alignment.

Outputs: ``O/summary.json`` (per mode: runs, failures, t_rel / r_rel mean and std over the runs that did not
fail, tracked share of frames, matched map points and tracking rate, both averaged over every run),
``O/runs.json`` (every run), ``O/summary.md`` (the paper's Table 6 layout with its KITTI numbers beside, and
which data the numbers come from), ``O/figures/trajectories.png`` (every mode against the ground truth,
through evo's plotting) and ``O/figures/per_length_<mode>.png`` (the devkit's errors per segment length).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import math
import shutil
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from pipeline.config import ExperimentConfig, load_config
from pipeline.config.slam import SLAM_MODES, SlamConfig
from pipeline.errors import DataError
from pipeline.fsutil import write_text_atomic
from pipeline.runs.common import DataSource, add_run_args, resolve_data

log = logging.getLogger("pipeline")

DEFAULT_WEIGHTS = Path(__file__).resolve().parents[1] / "weights" / "completion_default.pt"
DEPTH_SOURCES = ("sparse", "pseudo", "dense", "dense_pp")
SOURCE_NEEDS = {"sparse": (), "pseudo": ("sparse",), "dense": ("sparse",), "dense_pp": ("sparse", "dense")}
"""Which sources a computed source is made from."""


@dataclass(frozen=True)
class ModeSpec:
    """One row of the table: ORB-SLAM's sensor mode, the depth source fed to RGB-D, the alignment used to
    score it and the name of its row in the paper's Table 6 (None: not in the paper)."""

    name: str
    sensor: str
    source: Optional[str]
    align: str
    paper_row: Optional[str]
    label: str


MODES: dict[str, ModeSpec] = {
    "mono": ModeSpec("mono", "mono", None, "sim3", "Monocular", "Monocular"),
    "stereo": ModeSpec("stereo", "stereo", None, "none", "Stereo", "Stereo"),
    "rgbd_sparse": ModeSpec("rgbd_sparse", "rgbd", "sparse", "none", "+SparseD", "+SparseD"),
    "rgbd_pseudo": ModeSpec("rgbd_pseudo", "rgbd", "pseudo", "none", None, "+PseudoD (IP-Basic)"),
    "rgbd_dense": ModeSpec("rgbd_dense", "rgbd", "dense", "none", "+OursD(w/o PP)", "+OursD(w/o PP)"),
    "rgbd_dense_pp": ModeSpec("rgbd_dense_pp", "rgbd", "dense_pp", "none", "+OursD(w PP)", "+OursD(w PP)"),
}

# The paper's Table 6: ORB-SLAM2 on real KITTI odometry 00-10, 25 runs each; (t_rel %, r_rel deg/100 m),
# None = tracking failure ('-'), and the mean matched ORB points per frame (MP).
_PAPER_ROWS = {
    "Monocular": ("0.80/1.32 - - 0.49/0.37 0.70/0.25 0.88/0.90 1.10/0.42 0.89/0.23 3.06/1.41 - 1.01/9.16", 162),
    "Stereo": ("0.71/0.25 1.48/0.21 0.80/0.26 0.80/0.20 0.47/0.15 0.39/0.16 0.47/0.15 0.49/0.28 1.03/0.30 "
               "0.89/0.26 0.66/0.30", 318),
    "+SparseD": ("- - - - - - - - - - -", 0),
    "+DeepLiDARD": ("0.83/0.39 7.41/2.43 1.00/0.37 1.25/0.39 3.83/3.18 1.30/0.36 3.52/1.08 1.08/0.45 2.23/0.60 "
                    "2.44/0.47 2.83/1.01", 359),
    "+OursD(w/o PP)": ("0.81/0.38 45.70/9.24 1.03/0.39 1.24/0.37 1.17/1.29 0.51/0.32 0.57/0.39 0.46/0.38 "
                       "1.33/0.48 0.94/0.35 0.89/0.53", 417),
    "+OursD(w PP)": ("0.70/0.24 19.71/6.21 0.77/0.25 1.13/0.23 0.71/0.47 0.53/0.22 0.43/0.19 0.44/0.25 1.04/0.33 "
                     "0.85/0.25 0.94/0.29", 402),
}


def paper_table6() -> dict[str, dict]:
    """``{row: {"seqs": {"00": (t_rel, r_rel) | None, ..., "10": ...}, "mp": int}}`` (the paper's Table 6)."""
    out = {}
    for row, (cells, mp) in _PAPER_ROWS.items():
        seqs = {}
        for i, cell in enumerate(cells.split()):
            seqs[f"{i:02d}"] = None if cell == "-" else tuple(float(x) for x in cell.split("/"))
        out[row] = {"seqs": seqs, "mp": mp}
    return out


# ----------------------------------------------------------------------------------------- CLI
def register(groups) -> None:
    p = groups["run"].add_parser(
        "slam", help="ORB-SLAM3 on an odometry sequence with each depth source (the paper's Table 6)",
        description="Run ORB-SLAM3 (pyorbslam3) monocular, stereo and RGB-D with sparse, pseudo or DenseLiDAR "
        "depth on one odometry sequence, N runs per mode, scored with the KITTI odometry devkit's t_rel / "
        "r_rel (monocular after Sim(3) alignment). Writes <out>/slam/<seq>/summary.{json,md}, runs.json, "
        "trajectories (run_<k>.txt per mode) and figures.")
    add_run_args(p)
    p.add_argument("--seq", required=True, help="odometry sequence, e.g. 00")
    p.add_argument("--modes", default=None, metavar="M1,M2",
                   help=f"comma-separated modes from {', '.join(SLAM_MODES)} (default: config slam.modes)")
    p.add_argument("--runs", type=int, default=None, help="runs per mode (default: config slam.runs, 5)")
    p.add_argument("--weights", type=Path, default=None, metavar="FILE",
                   help="DenseLiDAR checkpoint (default: completion.weights, else the shipped weights)")
    p.add_argument("--vocabulary", type=Path, default=None, metavar="FILE",
                   help="DBoW2 text vocabulary such as ORBvoc.txt (default: slam.vocabulary, $PYORBSLAM3_VOCAB, "
                   "else the project's own, built once from the data and cached)")
    p.add_argument("--settings", type=Path, default=None, metavar="FILE",
                   help="ORB-SLAM3 settings file instead of the one generated from calib.txt")
    p.add_argument("--depth", action="append", default=[], metavar="SOURCE=DIR",
                   help="take depth source SOURCE (sparse, pseudo, dense, dense_pp) from a folder of KITTI depth "
                   "PNGs NNNNNN.png instead of computing it (repeatable)")
    p.add_argument("--max-frames", type=int, default=None, help="only the first N frames (quick looks)")
    p.set_defaults(func=run)


def parse_depth_dirs(items: Sequence[str]) -> dict[str, Path]:
    """``["dense=DIR", ...]`` -> ``{"dense": Path(DIR)}``."""
    out: dict[str, Path] = {}
    for item in items:
        name, sep, folder = item.partition("=")
        if not sep or name not in DEPTH_SOURCES or not folder:
            raise DataError(f"--depth must be SOURCE=DIR with SOURCE one of {', '.join(DEPTH_SOURCES)}, got {item!r}")
        out[name] = Path(folder)
    return out


def experiment_config(args: argparse.Namespace) -> ExperimentConfig:
    """The experiment config with the command's flags applied to its ``slam`` section."""
    cfg = load_config(ExperimentConfig, args.config, args.overrides)
    s = cfg.slam
    changes: dict = {}
    if args.modes is not None:
        changes["modes"] = tuple(m.strip() for m in args.modes.split(",") if m.strip())
    if args.runs is not None:
        changes["runs"] = args.runs
    if args.vocabulary is not None:
        changes["vocabulary"] = str(args.vocabulary)
    if args.settings is not None:
        changes["settings_file"] = str(args.settings)
    if args.max_frames is not None:
        changes["max_frames"] = args.max_frames
    if changes:
        from pipeline.config.core import from_dict, to_dict

        s = from_dict(SlamConfig, {**to_dict(s), **changes}, prefix="slam")
        cfg = replace(cfg, slam=s)
    return cfg


def run(args: argparse.Namespace) -> int:
    from pipeline.stages import setup_run_log

    cfg = experiment_config(args)
    depth_dirs = parse_depth_dirs(args.depth)
    src = resolve_data(args.data or cfg.data.root, "odometry", cfg.data.synth_preset, cfg.data.synth_seed,
                       args.workers)
    weights = args.weights or (Path(cfg.completion.weights) if cfg.completion.weights else DEFAULT_WEIGHTS)
    out = args.out / "slam" / args.seq
    setup_run_log(out)
    report = run_slam(src, args.seq, cfg, out, weights=weights, depth_dirs=depth_dirs, workers=args.workers,
                      shard=args.shard, cache_dir=args.out / "cache" / "slam")
    if report is None:
        print(f"shard {args.shard} done; frames of other shards are still to export before ORB-SLAM runs")
        return 0
    print(report.markdown)
    print(f"summary: {out / 'summary.json'}")
    return 0


# ----------------------------------------------------------------------------------------- inputs
@dataclass(frozen=True)
class SequenceInputs:
    """The checked inputs of one sequence."""

    seq: str
    seq_dir: Path
    calib_path: Path
    poses_path: Path
    frame_ids: np.ndarray
    times_s: np.ndarray
    width: int
    height: int
    gt_cam0: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.frame_ids.shape[0])


def _names(ids: Sequence[int], limit: int = 5) -> str:
    shown = ", ".join(f"{int(i):06d}" for i in ids[:limit])
    return shown + (f", ... ({len(ids)} in all)" if len(ids) > limit else "")


def _require_frames(folder: Path, ids: np.ndarray, suffix: str, what: str) -> None:
    if not folder.is_dir():
        raise DataError(f"{what} folder not found", folder)
    missing = [int(i) for i in ids if not (folder / f"{int(i):06d}{suffix}").is_file()]
    if missing:
        raise DataError(f"{what} missing for {len(missing)} of {len(ids)} frames: {_names(missing)} ({suffix})",
                        folder)


def sequence_inputs(root: Path, seq: str, max_frames: Optional[int] = None) -> SequenceInputs:
    """Check an odometry sequence (calib, times, ground truth, colour images) and return its frames."""
    from pipeline.kitti.files import read_png_info, read_poses, read_times
    from pipeline.kitti.layouts import OdometryLayout

    s = OdometryLayout(root).sequence(seq)
    if not s.times.is_file():
        raise DataError("sequence has no times.txt", s.times)
    if s.poses is None:
        raise DataError(f"no ground-truth poses for sequence {seq} (needed to score the runs)",
                        Path(root) / "poses" / f"{seq}.txt")
    times = read_times(s.times)
    n = times.shape[0] if max_frames is None else min(int(max_frames), times.shape[0])
    if n < 2:
        raise DataError(f"sequence needs at least 2 frames, times.txt has {times.shape[0]}", s.times)
    pf = read_poses(s.poses)
    if pf.frame_ids is not None and not np.array_equal(pf.frame_ids, np.arange(pf.frame_ids.size)):
        raise DataError("ground-truth poses must cover every frame 0..N-1", s.poses)
    if pf.poses.shape[0] < n:
        raise DataError(f"ground truth has {pf.poses.shape[0]} poses for {n} frames", s.poses)
    ids = np.arange(n, dtype=np.int64)
    _require_frames(s.image_dir(2), ids, ".png", "colour images (image_2)")
    info = read_png_info(s.image(2, 0))
    return SequenceInputs(seq, s.root, s.calib, s.poses, ids, times[:n], info.width, info.height, pf.poses)


def needed_sources(modes: Sequence[str], given: dict[str, Path]) -> list[str]:
    """Depth sources to compute or take, in dependency order (a given source needs nothing)."""
    need: set[str] = set()

    def add(source: str) -> None:
        if source in need:
            return
        need.add(source)
        if source not in given:
            for dep in SOURCE_NEEDS[source]:
                add(dep)

    for m in modes:
        if MODES[m].source is not None:
            add(MODES[m].source)
    return [s for s in DEPTH_SOURCES if s in need]


def check_depth_folder(folder: Path, ids: np.ndarray, width: int, height: int) -> None:
    """A user's depth folder: a 16-bit single-channel PNG of the image size for every frame."""
    from slam.sequence import check_depth_pngs

    _require_frames(folder, ids, ".png", "depth PNGs")
    check_depth_pngs(folder, ids, width, height)


# ----------------------------------------------------------------------------------------- depth stages
@dataclass(frozen=True)
class DepthJob:
    """What a worker needs to write one frame of a depth source (picklable)."""

    source: str
    seq_dir: str
    calib_path: str
    out_dir: str
    width: int
    height: int
    sparse_dir: Optional[str] = None
    dense_dir: Optional[str] = None
    weights: Optional[str] = None
    device: str = "auto"
    pp_mode: str = "dynamic"
    pp_threshold_m: float = 1.0



def _completer(weights: str, device: str):
    from pipeline.completion.infer import cached_completer

    return cached_completer(weights, device)


def depth_frame(job: DepthJob, index: int) -> None:
    """Compute and write ``<out_dir>/NNNNNN.png`` (metres x 256) of one frame for ``job.source``."""
    from pipeline.kitti.files import read_depth_png, read_image, read_velodyne, write_depth_png

    name = f"{int(index):06d}.png"
    shape = (job.height, job.width)
    if job.source == "sparse":
        from pipeline.kitti.calib import read_odometry_calib
        from pipeline.kitti.geometry import sparse_depth_from_scan

        scan = read_velodyne(Path(job.seq_dir) / "velodyne" / f"{int(index):06d}.bin")
        depth = sparse_depth_from_scan(scan, read_odometry_calib(job.calib_path), shape, cam=2)
    else:
        sparse = read_depth_png(Path(job.sparse_dir) / name)
        if sparse.shape != shape:
            raise DataError(f"sparse depth is {sparse.shape[1]}x{sparse.shape[0]}, the images are "
                            f"{job.width}x{job.height}", Path(job.sparse_dir) / name)
        if job.source == "pseudo":
            from pipeline.completion.pseudo_depth import pseudo_depth

            depth = pseudo_depth(sparse)
        elif job.source == "dense":
            comp = _completer(job.weights, job.device)
            rgb = read_image(Path(job.seq_dir) / "image_2" / name)
            depth = comp(rgb, sparse).dense
        elif job.source == "dense_pp":
            from pipeline.completion.postprocess import postprocess
            from pipeline.completion.pseudo_depth import pseudo_depth
            from pipeline.runs.completion import pp_threshold

            dense = read_depth_png(Path(job.dense_dir) / name)
            depth = postprocess(dense, pseudo_depth(sparse), pp_threshold(job.pp_mode, job.pp_threshold_m))
        else:  # pragma: no cover - guarded by DEPTH_SOURCES
            raise DataError(f"unknown depth source {job.source!r}")
    write_depth_png(Path(job.out_dir) / name, depth)


def _settings_overrides(cfg: SlamConfig, times_s: np.ndarray) -> dict:
    """ORB-SLAM settings fields of the config, plus the sequence's frame rate (an integer, as ORB-SLAM wants)."""
    period = float(np.median(np.diff(times_s)))
    if not period > 0:
        raise DataError(f"times.txt must increase, median frame period {period} s")
    return {**cfg.settings_overrides(), "fps": max(1, int(round(1.0 / period)))}


def _reset_if_changed(stage) -> None:
    """Remove a stage's folder when it was made with another identity (its per-frame files are stale)."""
    stamp = stage.out_dir / "identity.json"
    ident = stage.identity()
    if stamp.is_file():
        try:
            old = json.loads(stamp.read_text())
        except json.JSONDecodeError:
            old = None
        if old != json.loads(json.dumps(ident, sort_keys=True, default=str)):
            log.info("stage %s: inputs or settings changed, clearing %s", stage.name, stage.out_dir)
            shutil.rmtree(stage.out_dir)
    write_text_atomic(stamp, json.dumps(ident, sort_keys=True, default=str) + "\n")


def export_source(source: str, inp: SequenceInputs, cfg: ExperimentConfig, root: Path,
                  given: dict[str, Path], weights: Path, workers: int, shard) -> Optional[Path]:
    """The RGB-D export ``root/<source>/`` of one depth source (cached stage); None while other shards remain."""
    from pipeline.stages import Stage, is_finished, map_frames, run_stage
    from slam.sequence import export_rgbd_sequence

    out = root / source
    depth_dir = out / "depth_2"
    overrides = _settings_overrides(cfg.slam, inp.times_s)
    extra = {"source": source, "frames": inp.n_frames, "settings": overrides}
    if source in given:
        inputs = [given[source]]
        extra["from"] = str(given[source].resolve())
    else:
        inputs = {"sparse": [inp.seq_dir / "velodyne", inp.calib_path],
                  "pseudo": [root / "sparse" / "manifest.json"],
                  "dense": [root / "sparse" / "manifest.json", inp.seq_dir / "image_2", weights],
                  "dense_pp": [root / "sparse" / "manifest.json", root / "dense" / "manifest.json"]}[source]
        if source == "dense_pp":
            extra["pp"] = [cfg.completion.pp_mode, cfg.completion.pp_threshold_m]
        if source == "dense":
            extra["device"] = cfg.completion.device
    stage = Stage(f"depth-{source}", out, inputs=inputs, extra=extra)
    if is_finished(stage):
        log.info("stage %s: up to date, skipped (%s)", stage.name, out)
        return out
    _reset_if_changed(stage)
    ids = [int(i) for i in inp.frame_ids]
    if source not in given:
        job = DepthJob(source, str(inp.seq_dir), str(inp.calib_path), str(depth_dir), inp.width, inp.height,
                       sparse_dir=str(root / "sparse" / "depth_2"), dense_dir=str(root / "dense" / "depth_2"),
                       weights=str(weights), device=cfg.completion.device, pp_mode=cfg.completion.pp_mode,
                       pp_threshold_m=cfg.completion.pp_threshold_m)
        map_frames(partial(depth_frame, job), ids, workers=workers, shard=shard,
                   done=lambda i: (depth_dir / f"{i:06d}.png").is_file(), desc=f"depth {source}")
        if any(not (depth_dir / f"{i:06d}.png").is_file() for i in ids):
            return None

    def work(out_dir: Path) -> dict:
        seq = export_rgbd_sequence(inp.seq_dir, out_dir, given.get(source, depth_dir), frames=ids, **overrides)
        return {"frames": int(seq.frame_ids.shape[0]), "density": _mean_density(out_dir / "depth_2", ids)}

    run_stage(stage, work, force=True)
    return out


def _mean_density(folder: Path, ids: Sequence[int], samples: int = 20) -> float:
    """Mean share of pixels with a depth value over up to ``samples`` evenly spaced frames."""
    from pipeline.kitti.files import read_depth_png

    pick = [ids[int(j)] for j in np.linspace(0, len(ids) - 1, min(samples, len(ids)))]
    return float(np.mean([(read_depth_png(folder / f"{i:06d}.png") > 0).mean() for i in pick]))


# ----------------------------------------------------------------------------------------- vocabulary
def vocabulary_for(cfg: SlamConfig, src: DataSource, root: Path, seq: str, cache_dir: Path) -> Path:
    """The vocabulary file (see the module doc for the order); builds and caches the project's own."""
    from pipeline.kitti.layouts import OdometryLayout
    from slam.vocabulary import default_vocabulary, resolve_vocabulary

    user = resolve_vocabulary(cfg.vocabulary)
    if user is not None:
        log.info("vocabulary: %s", user)
        return user
    layout = OdometryLayout(root)
    others = [s for s in layout.sequences() if s != seq and (root / "sequences" / s / "image_2").is_dir()]
    train = others or [seq]
    files = sorted(p for s in train for p in (root / "sequences" / s / "image_2").glob("*.png"))
    if not files:
        raise DataError("no colour images to build a vocabulary from", root / "sequences")
    pick = [files[int(j)] for j in np.unique(np.linspace(0, len(files) - 1, min(cfg.vocab_images, len(files)))
                                            .round().astype(int))]
    # the picked files' names and sizes stand for their content: a re-rendered world or another tree at the
    # same path builds a new vocabulary (hashing the images would read them all on every run)
    files_id = hashlib.sha256("".join(f"{p.name}:{p.stat().st_size};" for p in pick).encode()).hexdigest()[:16]
    key = f"{src.label}|sequences={','.join(train)}|images={len(pick)}|files={files_id}|v1"
    log.info("vocabulary: the project's own (k %d, L %d) from %d images of sequence(s) %s, cached in %s",
             cfg.vocab_k, cfg.vocab_levels, len(pick), ", ".join(train), cache_dir)
    return default_vocabulary(cache_dir, lambda: pick, key=key, k=cfg.vocab_k, levels=cfg.vocab_levels,
                              n_features=cfg.n_features, seed=cfg.vocab_seed, progress=True)


# ----------------------------------------------------------------------------------------- runs
def _finite(x) -> Optional[float]:
    return float(x) if x is not None and np.isfinite(x) else None


def score_run(run, k: int, spec: ModeSpec, traj_path: Path, gt_path: Path) -> dict:
    """Per-run record: tracking figures, and t_rel / r_rel / APE for a run that did not fail."""
    from pipeline.eval.odometry import evaluate_odometry_files

    rec = {"run": k, **{key: run.summary()[key] for key in ("failed", "reason", "returncode", "frames",
                                                             "tracked_frac", "trajectory_frames",
                                                             "matched_points", "fps", "wall_s", "log")},
           "t_rel_pct": None, "r_rel_deg_per_100m": None, "ape_rmse_m": None, "scale": None, "segments": 0,
           "trajectory": None, "not_scored": None}
    if run.failed:
        return rec
    rec["trajectory"] = str(traj_path)
    try:
        res, _, _ = evaluate_odometry_files(gt_path, traj_path, spec.align)
    except DataError as e:
        # tracked, but the trajectory cannot be scored (e.g. a Sim(3) alignment of a straight-line path)
        rec["not_scored"] = e.message
        return rec
    rec.update(t_rel_pct=_finite(res.t_rel_pct), r_rel_deg_per_100m=_finite(res.r_rel_deg_per_100m),
               ape_rmse_m=_finite(res.ape_rmse_m), scale=float(res.scale), segments=len(res.segments))
    if not rec["segments"]:
        rec["not_scored"] = "no segment of 100 m"
    return rec


def run_mode(spec: ModeSpec, inp: SequenceInputs, cfg: SlamConfig, seq_out: Path, settings: Path,
             vocabulary: Path, export: Optional[Path]) -> list[dict]:
    """``cfg.runs`` runs of one mode (a cached stage); returns the per-run records."""
    from pipeline.kitti.calib import read_odometry_calib
    from pipeline.stages import Stage, read_manifest, run_stage
    from slam.orbslam import SlamFrames, run_many, sequence_frames

    out = seq_out / spec.name
    inputs = [settings, vocabulary, inp.poses_path, inp.seq_dir / "image_2"]
    if spec.sensor == "stereo":
        inputs.append(inp.seq_dir / "image_3")
    if export is not None:
        inputs.append(export / "manifest.json")
    stage = Stage(f"slam-{spec.name}", out, config=cfg,
                  config_keys=["runs", "max_lost_frac", "timeout_s", "pace", "pace_factor"], inputs=inputs,
                  extra={"mode": spec.name, "frames": inp.n_frames, "align": spec.align})
    calib = read_odometry_calib(inp.calib_path)
    frame_root = export if export is not None else inp.seq_dir
    frames = sequence_frames(frame_root, spec.sensor, frames=inp.frame_ids)
    if cfg.pace and cfg.pace_factor != 1.0:
        frames = SlamFrames(frames.times_s * cfg.pace_factor, frames.images, frames.second, frames.frame_ids)

    def work(out_dir: Path) -> dict:
        for old in out_dir.glob("run_*.txt"):
            old.unlink()  # a run that fails now must not leave an older trajectory behind
        log.info("%s: %d run(s) of %d frames", spec.name, cfg.runs, inp.n_frames)
        runs = run_many(spec.sensor, frames, settings, vocabulary, out_dir, cfg.runs, calib=calib,
                        anchor_poses=inp.gt_cam0, width=inp.width, height=inp.height,
                        max_lost_frac=cfg.max_lost_frac, timeout_s=cfg.timeout_s, pace=cfg.pace)
        records = [score_run(r, k, spec, out_dir / f"run_{k}.txt", inp.poses_path) for k, r in enumerate(runs)]
        for rec in records:
            if rec["failed"]:
                state = f"failed: {rec['reason']}"
            elif rec["t_rel_pct"] is None:
                state = f"not scored: {rec['not_scored']} (APE {_fmt(rec['ape_rmse_m'], 3)} m)"
            else:
                state = (f"t_rel {rec['t_rel_pct']:.2f} %, r_rel {rec['r_rel_deg_per_100m']:.2f} deg/100m, "
                         f"APE {rec['ape_rmse_m']:.2f} m")
            log.info("%s run %d: tracked %.1f%%, MP %.0f, %s", spec.name, rec["run"], 100 * rec["tracked_frac"],
                     rec["matched_points"], state)
        write_text_atomic(out_dir / "runs.json", json.dumps(records, indent=2) + "\n")
        return {"runs": records}

    manifest = run_stage(stage, work)
    return (manifest or read_manifest(out) or {}).get("results", {}).get("runs", [])


def summarise_mode(records: Sequence[dict]) -> dict:
    """A mode's entry of ``summary.json`` (see the module doc for what is averaged over which runs)."""
    ok = [r for r in records if not r["failed"]]

    def stat(key: str) -> dict:
        vals = [r[key] for r in ok if r[key] is not None]
        return {"mean": float(np.mean(vals)) if vals else None, "std": float(np.std(vals)) if vals else None}

    fps = [r["fps"] for r in records if r["fps"] is not None]
    return {"runs": len(records), "failures": len(records) - len(ok), "t_rel_pct": stat("t_rel_pct"),
            "r_rel_deg_per_100m": stat("r_rel_deg_per_100m"),
            "tracked_frac": float(np.mean([r["tracked_frac"] for r in records])) if records else None,
            "matched_points": float(np.mean([r["matched_points"] for r in records])) if records else None,
            "fps": float(np.mean(fps)) if fps else None}


# ----------------------------------------------------------------------------------------- report
def _fmt(x: Optional[float], digits: int = 2) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _cell(entry: dict, records: Sequence[dict] = ()) -> str:
    """``t ± s / r ± s`` of a mode; '-' when every run failed; n/a (why) when no run could be scored."""
    if entry["failures"] == entry["runs"]:
        return "-"
    t, r = entry["t_rel_pct"], entry["r_rel_deg_per_100m"]
    if t["mean"] is None:
        why = sorted({r["not_scored"] for r in records if not r["failed"] and r.get("not_scored")})
        return f"n/a ({'; '.join(why) or 'not scored'})"
    several = entry["runs"] - entry["failures"] > 1

    def one(s: dict) -> str:
        return f"{s['mean']:.2f}" + (f" ± {s['std']:.2f}" if several else "")

    return f"{one(t)} / {one(r)}"


def _paper_cell(row: Optional[str], seq: str, table: dict) -> str:
    if row is None:
        return "not in the paper"
    if seq not in table[row]["seqs"]:
        return "n/a"
    v = table[row]["seqs"][seq]
    return "-" if v is None else f"{v[0]:.2f}/{v[1]:.2f}"


def feed_note(cfg: SlamConfig) -> str:
    """How frames were fed to ORB-SLAM, in words (for the report)."""
    if not cfg.pace:
        return "Frames were fed as fast as ORB-SLAM tracked them (no pacing)."
    if cfg.pace_factor == 1.0:
        return "Frames were fed at the sequence's rate (real time), as ORB-SLAM's KITTI examples do."
    return (f"Frames were fed at 1/{cfg.pace_factor:g} of the sequence's rate (slam.pace_factor "
            f"{cfg.pace_factor:g}), giving ORB-SLAM's mapping threads {cfg.pace_factor:g}x the real-time budget.")


def markdown_summary(summary: dict, is_synthetic: bool, records: Optional[dict] = None, feed: str = "") -> str:
    """The paper's Table 6 layout for one sequence, the paper's KITTI numbers beside (labelled)."""
    seq = summary["seq"]
    paper = paper_table6()
    in_paper = seq in paper["Stereo"]["seqs"]
    lines = [f"# ORB-SLAM3 on odometry sequence {seq} (the paper's Table 6 layout)", ""]
    lines.append(f"**Data: {summary['data']}.**")
    if is_synthetic:
        lines.append("These numbers come from the synthetic world, not from KITTI: they are not KITTI results "
                     "and are not comparable with the paper's columns.")
    lines += ["", "The columns marked *paper* are the paper's numbers on real KITTI "
              f"{'sequence ' + seq if in_paper else 'sequences 00-10 (this sequence is not among them)'} "
              "(ORB-SLAM2, 25 runs each; Table 6), printed beside for reference only.", ""]
    head = ["t_rel (%) / r_rel (deg/100m)", f"{seq}: this run (mean ± std)", "failed runs", "tracked frames",
            "MP", "FPS", f"paper: KITTI {seq}" if in_paper else "paper", "paper: MP"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, entry in summary["modes"].items():
        spec = MODES[name]
        mp = paper[spec.paper_row]["mp"] if spec.paper_row else "-"
        tracked = "n/a" if entry["tracked_frac"] is None else f"{100 * entry['tracked_frac']:.1f}%"
        cell = _cell(entry, (records or {}).get(name, ()))
        lines.append(f"| {spec.label} | {cell} | {entry['failures']}/{entry['runs']} | {tracked} | "
                     f"{_fmt(entry['matched_points'], 0)} | {_fmt(entry['fps'], 1)} | "
                     f"{_paper_cell(spec.paper_row, seq, paper)} | {mp} |")
    lines.append(f"| +DeepLiDARD | not run here | | | | | {_paper_cell('+DeepLiDARD', seq, paper)} | "
                 f"{paper['+DeepLiDARD']['mp']} |")
    lines += ["", "'-' denotes tracking failure (every run failed). A run fails when ORB-SLAM crashes, never "
              "initialises or is lost for more than the configured share of frames (`slam.max_lost_frac`). "
              "t_rel / r_rel: the KITTI odometry devkit's errors over segments of 100-800 m, mean (± std) over "
              "the runs that did not fail; monocular after a Sim(3) alignment, the others without alignment. "
              "Tracked frames, MP (mean tracked map points per frame) and FPS (1 / mean track time) are means "
              "over every run. ORB-SLAM3 here, ORB-SLAM2 in the paper." + (" " + feed if feed else "")]
    return "\n".join(lines) + "\n"


def write_figures(fig_dir: Path, inp: SequenceInputs, summary: dict, records: dict[str, list[dict]]) -> list[Path]:
    """Trajectories of every mode against the ground truth, and the per-length errors of each mode."""
    from evo.core.trajectory import PosePath3D

    from pipeline.eval.odometry import evaluate_odometry_files
    from pipeline.eval.plots import plot_per_length_errors, plot_trajectories

    written = []
    trajs = [PosePath3D(poses_se3=list(inp.gt_cam0[: inp.n_frames]))]
    labels = ["ground truth"]
    for name, recs in records.items():
        ok = [r for r in recs if not r["failed"] and r["trajectory"]]
        if not ok:
            continue
        scored = [r for r in ok if r["t_rel_pct"] is not None]
        rep = sorted(scored, key=lambda r: r["t_rel_pct"])[(len(scored) - 1) // 2] if scored else ok[0]
        res, _, aligned = evaluate_odometry_files(inp.poses_path, rep["trajectory"], MODES[name].align)
        trajs.append(aligned)
        t = "" if rep["t_rel_pct"] is None else f", t_rel {rep['t_rel_pct']:.2f} %"
        labels.append(f"{name} (run {rep['run']}{t}{', Sim(3)' if MODES[name].align == 'sim3' else ''})")
        if rep["t_rel_pct"] is not None:
            written.append(plot_per_length_errors(
                res, fig_dir / f"per_length_{name}.png",
                title=f"seq {summary['seq']} {name}, run {rep['run']}: t_rel {res.t_rel_pct:.2f} %, r_rel "
                      f"{res.r_rel_deg_per_100m:.2f} deg/100m (align {res.align}) - {summary['data']}"))
    written.append(plot_trajectories(trajs, labels, fig_dir / "trajectories.png"))
    return written


@dataclass(frozen=True)
class SlamReport:
    """What ``pipeline run slam`` wrote: the summary (``summary.json`` layout), every run and the table."""

    summary: dict
    runs: dict
    markdown: str
    out_dir: Path
    figures: tuple[Path, ...]


def run_slam(src: DataSource, seq: str, cfg: ExperimentConfig, out: Path, weights: Path,
             depth_dirs: Optional[dict[str, Path]] = None, workers: int = 1, shard=None,
             cache_dir: Optional[Path] = None) -> Optional[SlamReport]:
    """Depth export, vocabulary, runs, scoring and report for one sequence (see the module doc).

    Every input is checked before any output is written; returns None when this ``shard`` of the depth
    export is done but other shards' frames are still missing.
    """
    from pipeline.stages import Shard
    from slam.orbslam import Mode, check_frames, sequence_frames
    from slam.settings import settings_from_calib, write_settings

    shard = shard or Shard()
    given = dict(depth_dirs or {})
    scfg = cfg.slam
    inp = sequence_inputs(src.root, seq, scfg.max_frames)
    sources = needed_sources(scfg.modes, given)
    if "stereo" in scfg.modes:
        check_frames(sequence_frames(inp.seq_dir, Mode.STEREO, frames=inp.frame_ids), inp.width, inp.height)
    if "sparse" in sources and "sparse" not in given:
        _require_frames(inp.seq_dir / "velodyne", inp.frame_ids, ".bin", "velodyne scans")
    if "dense" in sources and "dense" not in given and not Path(weights).is_file():
        raise DataError("completion weights not found (train with `pipeline train completion`, or pass --weights, "
                        "or --depth dense=DIR)", weights)
    for name, folder in given.items():
        if name in sources:
            check_depth_folder(folder, inp.frame_ids, inp.width, inp.height)
    user_settings = Path(scfg.settings_file) if scfg.settings_file else None
    if user_settings is not None and not user_settings.is_file():
        raise DataError("ORB-SLAM settings file (slam.settings_file) not found", user_settings)
    from slam.vocabulary import resolve_vocabulary

    resolve_vocabulary(scfg.vocabulary)  # a configured file that is missing fails here, before any work

    out.mkdir(parents=True, exist_ok=True)
    exports: dict[str, Path] = {}
    for source in sources:
        e = export_source(source, inp, cfg, out / "rgbd", given, Path(weights), workers, shard)
        if e is None:
            return None
        exports[source] = e

    if user_settings is not None:
        settings = user_settings
    else:
        from pipeline.kitti.calib import read_odometry_calib
        from slam.settings import format_settings

        s = settings_from_calib(read_odometry_calib(inp.calib_path), inp.width, inp.height,
                                **_settings_overrides(scfg, inp.times_s))
        settings = out / "orbslam.yaml"
        if not settings.is_file() or settings.read_text() != format_settings(s):
            write_settings(settings, s)  # rewritten only when it changes: the mode stages fingerprint it
    vocabulary = vocabulary_for(scfg, src, src.root, seq, cache_dir or out / "cache")

    records: dict[str, list[dict]] = {}
    for name in scfg.modes:
        spec = MODES[name]
        records[name] = run_mode(spec, inp, scfg, out, settings, vocabulary,
                                 exports.get(spec.source) if spec.source else None)
    summary = {"seq": seq, "data": src.label, "modes": {m: summarise_mode(r) for m, r in records.items()}}
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    write_text_atomic(out / "runs.json", json.dumps({"seq": seq, "data": src.label, "frames": inp.n_frames,
                                                    "settings": str(settings), "vocabulary": str(vocabulary),
                                                    "pace": scfg.pace, "pace_factor": scfg.pace_factor,
                                                    "modes": records}, indent=2) + "\n")
    md = markdown_summary(summary, src.is_synthetic, records, feed_note(scfg))
    write_text_atomic(out / "summary.md", md)
    figures = write_figures(out / "figures", inp, summary, records)
    return SlamReport(summary, records, md, out, tuple(figures))
