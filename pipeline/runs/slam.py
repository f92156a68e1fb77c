"""``pipeline run slam``: ORB-SLAM3 on one KITTI odometry sequence with each depth source (the paper's VI-C).

For ``--seq XX`` of an odometry tree (default: the embedded synthetic world), with ``O = <out>/slam/XX``:

1. **Depth export**, per depth source the modes need, frame by frame (``--workers``, ``--shard``; a rerun
   resumes), by :mod:`pipeline.runs.depth_maps` (the maps detection uses too, cached in ``O/depth/``):
   ``sparse`` (the Velodyne scan projected into camera 2, nearest return per pixel), ``pseudo`` (IP-Basic
   pseudo depth of the sparse map), ``dense`` (the DenseLiDAR unit, ``--weights``), ``dense_pp`` (the dense
   map after post-processing against the pseudo depth, config ``completion.pp_mode``), ``dcu`` (the single-DCU
   baseline, ``completion.dcu_weights``: DenseLiDAR's three designs off, no post-processing). Each source becomes an
   RGB-D export ``O/rgbd/<source>/`` (a cached stage; :mod:`slam.sequence`: 16-bit depth PNGs, TUM lists,
   ORB-SLAM settings). ``--depth SOURCE=DIR`` takes a folder of depth PNGs instead of computing that source.
2. **Vocabulary**: ``--vocabulary FILE``, else config ``slam.vocabulary``, else ``$PYORBSLAM3_VOCAB``, else
   the project's own DBoW2 vocabulary, built once from the data's images and cached in ``<out>/cache/slam``
   (:mod:`slam.vocabulary`; nothing is downloaded).
3. **Runs**: ``slam.runs`` independent ORB-SLAM3 runs per mode, each in a child process
   (:func:`slam.orbslam.run_many`), trajectories of camera 0, anchored at the ground truth of their first
   frame, in two files that evo's CLI reads as they are (:func:`slam.orbslam.write_trajectory_files`):
   ``O/<mode>/run_<k>.txt`` (KITTI, 12 columns, one row per frame; a frame ORB-SLAM lost holds the last
   tracked pose, so ``evo_ape kitti poses/XX.txt run_<k>.txt`` works) and ``O/<mode>/run_<k>.tum`` (TUM, the
   tracked frames only at their ``times.txt`` timestamps; ``evo_ape tum`` associates them); a mode is a
   cached stage too.
4. **Scoring** of each run that did not fail with the KITTI odometry devkit's t_rel / r_rel
   (:mod:`pipeline.eval.odometry`) on the TUM file, paired with the ground truth by timestamp: only segments
   whose first and last frames were tracked count, so no held pose enters t_rel (lost tracking shows in the
   tracked share and fails a run beyond ``slam.max_lost_frac``). The same number comes from
   ``pipeline eval odometry --gt poses/XX.txt --times sequences/XX/times.txt --format tum --est run_<k>.tum``.
   Monocular after a Sim(3) alignment (its scale is unobservable), the others without alignment.

``--seq`` takes one sequence, a list (``00,02,03``) or ``all`` (every sequence of the tree with ground-truth
poses; on the embedded world also its on-demand sequences, 02 a highway and 03 a residential loop, rendered
first). Each runs as above; over several, ``<out>/slam/sequences.{json,md}`` is the paper's Table 6 across them
(:func:`pipeline.runs.slam_report.summarise_sequences`) and ``<out>/slam/figures/sequences_t_rel.png`` its figure.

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
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from pipeline.config import ExperimentConfig, load_config
from pipeline.config.slam import SLAM_MODES, SlamConfig
from pipeline.errors import DataError
from pipeline.fsutil import write_text_atomic
from pipeline.runs.common import EMBEDDED, DataSource, add_run_args, resolve_data
from pipeline.runs.depth_maps import (
    COMPLETION_KINDS,
    DEPTH_KINDS,
    DepthItem,
    completion_weights,
    dcu_weights,
    ensure_depth_maps,
)
from pipeline.runs.slam_figures import write_figures, write_sequences_figure
from pipeline.runs.slam_report import (
    MODES,
    ModeSpec,
    RunRecord,
    SequenceRecord,
    SlamSummary,
    feed_note,
    markdown_summary,
    score_run,
    sequences_markdown,
    summarise_mode,
    summarise_sequences,
)
from pipeline.stages import positive_int

log = logging.getLogger("pipeline")

DEPTH_SOURCES = DEPTH_KINDS


# ----------------------------------------------------------------------------------------- CLI
def register(groups) -> None:
    p = groups["run"].add_parser(
        "slam", help="ORB-SLAM3 on an odometry sequence with each depth source (the paper's Table 6)",
        description="Run ORB-SLAM3 (pyorbslam3) monocular, stereo and RGB-D with sparse, pseudo or DenseLiDAR "
        "depth on one odometry sequence, N runs per mode, scored with the KITTI odometry devkit's t_rel / "
        "r_rel (monocular after Sim(3) alignment). Writes <out>/slam/<seq>/summary.{json,md}, runs.json, "
        "trajectories (run_<k>.txt in KITTI's and run_<k>.tum in TUM's format per mode, both read by evo's CLI) "
        "and figures.")
    add_run_args(p)
    p.add_argument("--seq", required=True, metavar="SEQ[,SEQ...]|all",
                   help="odometry sequence(s): 00, a list such as 00,02,03, or all (every sequence with poses; on the "
                   "embedded world also the on-demand 02 highway and 03 residential loop, rendered first); several "
                   "also write <out>/slam/sequences.{json,md}")
    p.add_argument("--modes", default=None, metavar="M1,M2",
                   help=f"comma-separated modes from {', '.join(SLAM_MODES)} (default: config slam.modes)")
    p.add_argument("--runs", type=positive_int, default=None, help="runs per mode (default: config slam.runs, 5)")
    p.add_argument("--weights", type=Path, default=None, metavar="FILE",
                   help="DenseLiDAR checkpoint (default: completion.weights, else the shipped weights)")
    p.add_argument("--vocabulary", type=Path, default=None, metavar="FILE",
                   help="DBoW2 text vocabulary such as ORBvoc.txt (default: slam.vocabulary, $PYORBSLAM3_VOCAB, "
                   "else the project's own, built once from the data and cached)")
    p.add_argument("--settings", type=Path, default=None, metavar="FILE",
                   help="ORB-SLAM3 settings file instead of the one generated from calib.txt")
    p.add_argument("--depth", action="append", default=[], metavar="SOURCE=DIR",
                   help="take depth source SOURCE (sparse, pseudo, dense, dense_pp, dcu) from a folder of KITTI depth "
                   "PNGs NNNNNN.png instead of computing it (repeatable)")
    p.add_argument("--max-frames", type=positive_int, default=None, help="only the first N frames (quick looks)")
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


def parse_seqs(text: str, available: Sequence[str]) -> list[str]:
    """``--seq``: ``all`` (every sequence in ``available``), or a comma-separated list of them in the order given;
    DataError naming an unknown sequence (or one given twice)."""
    if text.strip() == "all":
        if not available:
            raise DataError("--seq all: the tree holds no sequence with ground-truth poses")
        return list(available)
    seqs = [t.strip() for t in text.split(",") if t.strip()]
    if not seqs:
        raise DataError(f"--seq needs a sequence, a list such as 00,02 or all, got {text!r}")
    for seq in seqs:
        if seq not in available:
            raise DataError(f"unknown sequence {seq!r} (--seq): the data has {', '.join(available) or 'none'} "
                            "with ground-truth poses")
    if len(set(seqs)) != len(seqs):
        raise DataError(f"--seq names a sequence twice: {text!r}")
    return seqs


def _embedded_sequences(preset_name: str) -> tuple[list[str], dict[str, str]]:
    """The embedded world's sequences (default ones, then on-demand) and the part that renders each on-demand one."""
    from pipeline.synth.presets import get_preset, on_demand_sequences

    preset = get_preset(preset_name)
    extra = on_demand_sequences(preset)
    return [f"{q:02d}" for q in range(preset.odometry_sequences)] + list(extra), {k: v.part for k, v in extra.items()}


def sequences_with_poses(root: Path) -> list[str]:
    """The sequences of an odometry tree that have ground-truth poses (``poses/XX.txt``)."""
    from pipeline.kitti.layouts import OdometryLayout

    return [q for q in OdometryLayout(root).sequences() if (Path(root) / "poses" / f"{q}.txt").is_file()]


def _synth_on_demand(odometry_root: Path) -> dict[str, dict]:
    """``{seq: recorded spec}`` of the on-demand sequences a synthetic tree holds (none for other trees)."""
    man_path = Path(odometry_root).parent / "synth_manifest.json"
    if not man_path.is_file():
        return {}
    man = json.loads(man_path.read_text())
    return {f"{int(v['number']):02d}": v for v in man.get("on_demand", {}).values()}


def sequence_roles(odometry_root: Path, seqs: Sequence[str]) -> dict[str, tuple[Optional[str], Optional[str]]]:
    """``{seq: (character, KITTI sequence whose paper figures stand beside it)}``.

    On a synthetic tree (``synth_manifest.json`` beside ``odometry/``): its on-demand sequences' recorded character
    and counterpart; 00 is urban and stands for KITTI 00 (the SLAM demo's; ``--trajectory`` follows KITTI 00),
    other default sequences are urban without a counterpart. On real KITTI data each sequence is itself, 01 the
    highway.
    """
    if (Path(odometry_root).parent / "synth_manifest.json").is_file():
        on_demand = _synth_on_demand(odometry_root)
        out = {}
        for q in seqs:
            if q in on_demand:
                out[q] = (on_demand[q]["character"], on_demand[q].get("kitti_counterpart"))
            else:
                out[q] = ("urban", "00" if q == "00" else None)
        return out
    return {q: ("highway" if q == "01" else None, q if q in {f"{i:02d}" for i in range(11)} else None) for q in seqs}


def run(args: argparse.Namespace) -> int:
    from pipeline.stages import setup_run_log

    cfg = experiment_config(args)
    depth_dirs = parse_depth_dirs(args.depth)
    data = args.data or cfg.data.root
    extra_parts: tuple[str, ...] = ()
    if data is None or data == EMBEDDED:  # the sequences are known before anything is rendered
        known, parts = _embedded_sequences(cfg.data.synth_preset)
        seqs = parse_seqs(args.seq, known)
        extra_parts = tuple(parts[q] for q in seqs if q in parts)
    src = resolve_data(data, "odometry", cfg.data.synth_preset, cfg.data.synth_seed, args.workers,
                       extra_parts=extra_parts)
    if not (data is None or data == EMBEDDED):
        listed = sequences_with_poses(src.root)
        one = args.seq.strip()
        # a single sequence without poses goes on to run_slam, which says what is missing (as before)
        seqs = [one] if "," not in one and one != "all" and one not in listed else parse_seqs(args.seq, listed)
    several = len(seqs) > 1 or args.seq.strip() == "all"
    reports: dict[str, SlamReport] = {}
    for seq in seqs:
        out = args.out / "slam" / seq
        setup_run_log(out)
        report = run_slam(src, seq, cfg, out, weights=args.weights, depth_dirs=depth_dirs, workers=args.workers,
                          shard=args.shard, cache_dir=args.out / "cache" / "slam")
        if report is None:
            print(f"shard {args.shard} of sequence {seq} done; frames of other shards are still to export before "
                  "ORB-SLAM runs")
            continue
        reports[seq] = report
        print(report.markdown)
        print(f"summary: {out / 'summary.json'}")
    if several and len(reports) == len(seqs):
        cross = write_sequences_summary(args.out / "slam", src, reports)
        print(cross.markdown)
        print(f"across sequences: {cross.json_path}")
    return 0


@dataclass(frozen=True)
class SequencesReport:
    """What the cross-sequence summary wrote."""

    summary: dict
    markdown: str
    json_path: Path
    figure: Optional[Path]


def write_sequences_summary(slam_dir: Path, src: DataSource, reports: dict[str, "SlamReport"]) -> SequencesReport:
    """``slam_dir/sequences.{json,md}`` and ``figures/sequences_t_rel.png`` from the sequences' reports."""
    roles = sequence_roles(src.root, list(reports))
    records = [SequenceRecord(seq, *roles[seq], frames=rep.frames,
                              runs={m: [RunRecord.from_json(d) for d in runs] for m, runs in rep.runs.items()})
               for seq, rep in reports.items()]
    cross = summarise_sequences(records, src.label, src.is_synthetic)
    as_json = cross.to_json()
    md = sequences_markdown(cross)
    write_text_atomic(slam_dir / "sequences.json", json.dumps(as_json, indent=2) + "\n")
    write_text_atomic(slam_dir / "sequences.md", md)
    figure = write_sequences_figure(slam_dir / "figures" / "sequences_t_rel.png", cross)
    return SequencesReport(as_json, md, slam_dir / "sequences.json", figure)


# ----------------------------------------------------------------------------------------- inputs
@dataclass(frozen=True)
class SequenceInputs:
    """The checked inputs of one sequence."""

    seq: str
    seq_dir: Path
    calib_path: Path
    poses_path: Path
    times_path: Path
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
    return SequenceInputs(seq, s.root, s.calib, s.poses, s.times, ids, times[:n], info.width, info.height,
                          pf.poses)


def needed_sources(modes: Sequence[str]) -> list[str]:
    """The depth sources the modes feed to RGB-D, in :data:`DEPTH_SOURCES` order (each is made from the scan and,
    for the network's, the image, or taken from a ``--depth`` folder)."""
    need = {MODES[m].source for m in modes if MODES[m].source is not None}
    return [s for s in DEPTH_SOURCES if s in need]


def check_depth_folder(folder: Path, ids: np.ndarray, width: int, height: int) -> None:
    """A user's depth folder: a 16-bit single-channel PNG of the image size for every frame."""
    from slam.sequence import check_depth_pngs

    _require_frames(folder, ids, ".png", "depth PNGs")
    check_depth_pngs(folder, ids, width, height)


# ----------------------------------------------------------------------------------------- depth stages
def _settings_overrides(cfg: SlamConfig, times_s: np.ndarray) -> dict:
    """ORB-SLAM settings fields of the config, plus the sequence's frame rate (an integer, as ORB-SLAM wants)."""
    period = float(np.median(np.diff(times_s)))
    if not period > 0:
        raise DataError(f"times.txt must increase, median frame period {period} s")
    return {**cfg.settings_overrides(), "fps": max(1, int(round(1.0 / period)))}


def depth_items(inp: SequenceInputs) -> list[DepthItem]:
    """The camera-2 depth-map items of the sequence's frames (keyed ``NNNNNN``, as KITTI names them)."""
    return [DepthItem(f"{i:06d}", str(inp.seq_dir / "image_2" / f"{i:06d}.png"),
                      str(inp.seq_dir / "velodyne" / f"{i:06d}.bin"), str(inp.calib_path), "odometry")
            for i in (int(j) for j in inp.frame_ids)]


def export_source(source: str, inp: SequenceInputs, cfg: ExperimentConfig, root: Path,
                  given: dict[str, Path], weights: Optional[Path], workers: int, shard) -> Optional[Path]:
    """The RGB-D export ``root/rgbd/<source>/`` of one depth source (cached stage); None while other shards remain.

    A computed source's maps come from :mod:`pipeline.runs.depth_maps` (cached in ``root/depth/``); a given one
    from its ``--depth`` folder.
    """
    from pipeline.stages import Stage, run_stage
    from slam.sequence import export_rgbd_sequence

    out = root / "rgbd" / source
    overrides = _settings_overrides(cfg.slam, inp.times_s)
    extra = {"source": source, "frames": inp.n_frames, "settings": overrides}
    ids = [int(i) for i in inp.frame_ids]
    if source in given:
        depth_dir = given[source]
        inputs = [depth_dir]
        extra["from"] = str(depth_dir.resolve())
    else:
        maps = ensure_depth_maps(depth_items(inp), (source,), root / "depth", inp.seq_dir, cfg.completion,
                                 weights=weights, workers=workers, shard=shard, desc=f"depth {source}")
        if not maps.complete:
            return None
        depth_dir = maps.folder(source)
        inputs = [depth_dir.parent / "manifest.json"]  # rewritten whenever the maps are made anew
    stage = Stage(f"rgbd-{source}", out, inputs=inputs, extra=extra)

    def work(out_dir: Path) -> dict:
        seq = export_rgbd_sequence(inp.seq_dir, out_dir, depth_dir, frames=ids, **overrides)
        return {"frames": int(seq.frame_ids.shape[0]), "density": _mean_density(out_dir / "depth_2", ids)}

    run_stage(stage, work)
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
    # a synthetic tree's on-demand sequences (02, 03) never join the vocabulary: rendering them must not change
    # the vocabulary, and so the runs, of 00
    skip = set(_synth_on_demand(root))
    others = [s for s in layout.sequences() if s != seq and s not in skip
              and (root / "sequences" / s / "image_2").is_dir()]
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
def run_mode(spec: ModeSpec, inp: SequenceInputs, cfg: SlamConfig, seq_out: Path, settings: Path,
             vocabulary: Path, export: Optional[Path]) -> list[RunRecord]:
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
        for old in [*out_dir.glob("run_*.txt"), *out_dir.glob("run_*.tum")]:
            old.unlink()  # a run that fails now must not leave an older trajectory behind
        log.info("%s: %d run(s) of %d frames", spec.name, cfg.runs, inp.n_frames)
        runs = run_many(spec.sensor, frames, settings, vocabulary, out_dir, cfg.runs, calib=calib,
                        anchor_poses=inp.gt_cam0, seq_times_s=inp.times_s, width=inp.width, height=inp.height,
                        max_lost_frac=cfg.max_lost_frac, timeout_s=cfg.timeout_s, pace=cfg.pace)
        records = [score_run(r, k, spec, out_dir / f"run_{k}.tum", inp.poses_path, inp.times_path)
                   for k, r in enumerate(runs)]
        for rec in records:
            log.info("%s run %d: tracked %.1f%%, MP %.0f, %s", spec.name, rec.run, 100 * rec.tracked_frac,
                     rec.matched_points, rec.state())
        as_json = [rec.to_json() for rec in records]
        write_text_atomic(out_dir / "runs.json", json.dumps(as_json, indent=2) + "\n")
        return {"runs": as_json}

    manifest = run_stage(stage, work)
    runs = (manifest or read_manifest(out) or {}).get("results", {}).get("runs", [])
    return [RunRecord.from_json(d) for d in runs]


@dataclass(frozen=True)
class SlamReport:
    """What ``pipeline run slam`` wrote: the summary (``summary.json`` layout), every run and the table."""

    summary: dict
    runs: dict
    markdown: str
    out_dir: Path
    figures: tuple[Path, ...]
    frames: int = 0


def run_slam(src: DataSource, seq: str, cfg: ExperimentConfig, out: Path, weights: Optional[Path] = None,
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
    sources = needed_sources(scfg.modes)
    if "stereo" in scfg.modes:
        check_frames(sequence_frames(inp.seq_dir, Mode.STEREO, frames=inp.frame_ids), inp.width, inp.height)
    computed = [s for s in sources if s not in given]
    if computed:
        _require_frames(inp.seq_dir / "velodyne", inp.frame_ids, ".bin", "velodyne scans")
    if any(s in COMPLETION_KINDS for s in computed):
        weights = completion_weights(cfg.completion, weights)  # DataError naming the file when it is absent
    if "dcu" in computed:
        dcu_weights(cfg.completion)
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
        e = export_source(source, inp, cfg, out, given, weights, workers, shard)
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

    records: dict[str, list[RunRecord]] = {}
    for name in scfg.modes:
        spec = MODES[name]
        records[name] = run_mode(spec, inp, scfg, out, settings, vocabulary,
                                 exports.get(spec.source) if spec.source else None)
    summary = SlamSummary(seq, src.label, {m: summarise_mode(r) for m, r in records.items()})
    runs_json = {m: [r.to_json() for r in recs] for m, recs in records.items()}
    write_text_atomic(out / "summary.json", json.dumps(summary.to_json(), indent=2) + "\n")
    write_text_atomic(out / "runs.json", json.dumps({"seq": seq, "data": src.label, "frames": inp.n_frames,
                                                    "settings": str(settings), "vocabulary": str(vocabulary),
                                                    "pace": scfg.pace, "pace_factor": scfg.pace_factor,
                                                    "modes": runs_json}, indent=2) + "\n")
    md = markdown_summary(summary, src.is_synthetic, records, feed_note(scfg),
                          kitti_seq=sequence_roles(src.root, [seq])[seq][1])
    write_text_atomic(out / "summary.md", md)
    figures = write_figures(out / "figures", inp.gt_cam0[: inp.n_frames], inp.poses_path, summary, records,
                            times_path=inp.times_path)
    return SlamReport(summary.to_json(), runs_json, md, out, tuple(figures), inp.n_frames)
