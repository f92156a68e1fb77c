"""Write the synthetic world into the three KITTI trees, in parallel work units, atomically.

Layout under ``OUT`` (what :mod:`pipeline.kitti.layouts` reads)::

    object/training/{image_2,image_3,velodyne,calib,label_2}/NNNNNN.*   ImageSets/{train,val}.txt
    object/rgb_detections/rgb_detection_val.txt                          (SIMULATED 2D detections)
    depth_completion/{train,val}/<date>_drive_<NNNN>_sync/
        image_02/data/<10 digits>.png        calib_cam_to_cam.txt  calib_velo_to_cam.txt
        proj_depth/{velodyne_raw,groundtruth,dense}/image_02/<10 digits>.png
    odometry/sequences/XX/{image_2,image_3,velodyne,calib.txt,times.txt}  odometry/poses/XX.txt
    SYNTHETIC.md  figure.png  synth_manifest.json

Object frame ``NNNNNN`` of drive d is the depth-completion frame d / k (k counted from the first pose of the
drive, so the first is ``gt_window``: the scans before it feed its ground truth, as KITTI's drives start at
0000000005); object train / val are the depth-completion train / val drives. Everything is written into ``OUT.partial`` and renamed to ``OUT`` when complete; each
finished work unit leaves a record, so a killed run resumes where it stopped, and never looks finished.

A tree has two parts (:data:`PARTS`): ``object`` (the drives: ``object/`` and ``depth_completion/``) and
``odometry`` (the sequences). ``render_world(..., parts=("object",))`` renders one; a later call for the other
renders it apart and moves it into the finished tree, whose manifest lists the parts it holds. The files of a
part do not depend on whether the other was rendered, or when: every unit draws from the request alone.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from pipeline import __version__
from pipeline.errors import DataError
from pipeline.fsutil import write_text_atomic
from pipeline.kitti import calib as kcalib
from pipeline.kitti import files as kfiles
from pipeline.stages import FRAME_RECORDS, STAGE_IDENTITY, FrameStage, read_json
from pipeline.stages import MANIFEST as STAGE_MANIFEST
from pipeline.synth.detections import GtObject, simulate_detections
from pipeline.synth.presets import (
    DEFAULT_SENSORS,
    OnDemandSequence,
    SensorConfig,
    SynthPreset,
    drive_name,
    get_preset,
    load_sensors,
    on_demand_sequences,
)
from pipeline.synth.render import (
    FrameRenderer,
    drive_setup,
    frame_rng,
    load_trajectory,
    on_demand_setup,
    penetration_share,
    render_drive_frames,
    sequence_setup,
)
from pipeline.synth.sensors import Rig
from pipeline.synth.textures import texture_bank
from pipeline.synth.trajectory import relative_poses

SYNTH_VERSION = 2
MANIFEST = "synth_manifest.json"
DETECTION_PREFIX = "dataset/KITTI/object/training/image_2"


@dataclass(frozen=True)
class Request:
    """One ``pipeline data synth`` call: preset, seed, optional trajectory file for sequence 00, sensors."""

    preset: SynthPreset
    seed: int
    trajectory: Optional[str]
    sensors: SensorConfig

    def identity(self) -> dict:
        """What the output depends on (stored in the manifest; a finished tree is reused when it matches)."""
        traj = None
        if self.trajectory is not None:
            data = Path(self.trajectory).read_bytes()
            traj = {"file": Path(self.trajectory).name, "sha256": hashlib.sha256(data).hexdigest()}
        return {"version": SYNTH_VERSION, "preset": asdict(self.preset), "seed": self.seed, "trajectory": traj,
                "sensors": json.loads(json.dumps(asdict(self.sensors)))}


@dataclass(frozen=True)
class Job:
    """A work unit: frames [start, stop) of drive or sequence ``index``; the static world is culled to the
    frames of ``block`` (default: the unit's own), so the units of one block render the same pixels."""

    kind: str  # "drive" | "sequence"
    index: int
    start: int
    stop: int
    block: Optional[tuple[int, int]] = None

    @property
    def cull_frames(self) -> np.ndarray:
        a, b = self.block or (self.start, self.stop)
        return np.arange(a, b)

    @property
    def name(self) -> str:
        return f"{self.kind}{self.index:03d}_{self.start:05d}_{self.stop:05d}"

    @property
    def frames(self) -> int:
        return self.stop - self.start


PARTS = {"object": "drive", "odometry": "sequence"}
"""The parts of a tree rendered by default and the kind of work unit that renders each. A preset's on-demand
sequences (:func:`pipeline.synth.presets.on_demand_sequences`) are parts ``seqNN`` of their own, rendered only
when asked for (``parts=("seq02",)``), so that the default render and its bytes never change."""
PART_DIRS = {"object": ("object", "depth_completion"), "odometry": ("odometry",)}
"""The top-level folders each default part writes (:func:`part_paths`: the paths a part owns)."""


def _on_demand_parts(preset: Optional[SynthPreset]) -> dict[str, OnDemandSequence]:
    return {spec.part: spec for spec in (on_demand_sequences(preset) if preset is not None else {}).values()}


def all_parts(preset: Optional[SynthPreset] = None) -> tuple[str, ...]:
    """Every part a tree of ``preset`` can hold: :data:`PARTS`, then its on-demand sequences in number order."""
    return (*PARTS, *_on_demand_parts(preset))


def check_parts(parts, preset: Optional[SynthPreset] = None) -> tuple[str, ...]:
    """``parts`` as a tuple in :func:`all_parts` order (None: the default parts, :data:`PARTS`); DataError naming
    an unknown part (the on-demand ``seqNN`` of ``preset`` are known)."""
    if parts is None:
        return tuple(PARTS)
    if isinstance(parts, str):
        parts = [p for p in parts.split(",") if p]
    known = all_parts(preset)
    unknown = [p for p in parts if p not in known]
    if unknown or not parts:
        raise DataError(f"unknown synthetic-world part {unknown[0] if unknown else '(none given)'!r}: "
                        f"choose from {', '.join(known)}")
    return tuple(p for p in known if p in parts)


def _spec_json(spec: OnDemandSequence) -> dict:
    return json.loads(json.dumps(asdict(spec)))


def manifest_parts(man: Optional[dict], preset: Optional[SynthPreset] = None) -> tuple[str, ...]:
    """The parts a finished tree's manifest says it holds (trees from before parts hold the default ones); an
    on-demand part counts only while the manifest's record of it (``on_demand``) is ``preset``'s sequence."""
    if man is None or man.get("status") != "complete":
        return ()
    specs = _on_demand_parts(preset)
    done = man.get("on_demand", {})
    return tuple(p for p in man.get("parts", list(PARTS))
                 if p in PARTS or (p in specs and done.get(p) == _spec_json(specs[p])))


def part_paths(preset: SynthPreset, part: str) -> list[str]:
    """The paths (relative to the tree's root) that ``part`` writes and owns: a part rendered later is moved into
    a finished tree path by path, so that it replaces only its own files."""
    if part == "object":
        return list(PART_DIRS["object"])
    specs = _on_demand_parts(preset)
    seqs = [specs[part].seq] if part in specs else [f"{q:02d}" for q in range(preset.odometry_sequences)]
    return [f"odometry/sequences/{q}" for q in seqs] + [f"odometry/poses/{q}.txt" for q in seqs]


TAIL_PIECES = 5
"""The last ``chunk_frames`` frames of each sequence are cut into this many units, so that the units handed out
last are short and the workers finish together (culled as one block, so the pixels do not depend on the cut)."""


def _chunks(start: int, stop: int, size: int) -> list[tuple[int, int]]:
    return [(a, min(a + size, stop)) for a in range(start, stop, max(size, 1))]


def plan_jobs(preset: SynthPreset, parts: Optional[tuple[str, ...]] = None) -> list[Job]:
    """Work units of ``parts`` (default :data:`PARTS`): one per drive, sequences in chunks of ``chunk_frames``
    (the last one cut into :data:`TAIL_PIECES`); the longest first."""
    c = preset.chunk_frames
    jobs = []
    want = check_parts(parts, preset)
    seqs = list(range(preset.odometry_sequences)) if "odometry" in want else []
    seqs += [spec.number for part, spec in _on_demand_parts(preset).items() if part in want]
    for q in seqs:
        n = _sequence_frames(preset, q)
        tail = max(n - c, 0)
        jobs += [Job("sequence", q, a, b) for a, b in _chunks(0, tail, c)]
        jobs += [Job("sequence", q, a, b, (tail, n)) for a, b in _chunks(tail, n, -(-(n - tail) // TAIL_PIECES))]
    w = preset.gt_window
    if "object" in want:
        jobs += [Job("drive", d, w, w + preset.frames_per_drive)
                 for d in range(preset.train_drives + preset.val_drives)]
    return sorted(jobs, key=lambda j: -j.frames * (1.5 if j.kind == "drive" else 1.0))


def _sequence_frames(preset: SynthPreset, q: int) -> int:
    """Frames of sequence ``q`` (default or on-demand)."""
    spec = on_demand_sequences(preset).get(f"{q:02d}")
    return preset.sequence_frames(q) if spec is None else spec.frames


def _sequence_setup(req: Request, q: int):
    """The :class:`pipeline.synth.render.Setup` of sequence ``q`` of the request (default or on-demand)."""
    spec = on_demand_sequences(req.preset).get(f"{q:02d}")
    if spec is not None:
        return on_demand_setup(req.seed, spec, req.sensors.camera_height_m)
    return sequence_setup(req.seed, q, req.preset.sequence_frames(q), req.sensors.camera_height_m,
                          req.trajectory if q == 0 else None)


def object_id(preset: SynthPreset, drive: int, frame: int) -> str:
    return f"{drive * preset.frames_per_drive + frame - preset.gt_window:06d}"


def split_of(preset: SynthPreset, drive: int) -> str:
    return "train" if drive < preset.train_drives else "val"


# ----------------------------------------------------------------------------------------- work units
def _link_or_copy(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.name}.tmp")
    if tmp.exists():
        tmp.unlink()
    try:
        os.link(src, tmp)
    except OSError:
        shutil.copyfile(src, tmp)
    os.replace(tmp, dst)


def _run_drive(req: Request, job: Job, root: Path, rig: Rig, nthreads: int) -> list[dict]:
    preset = req.preset
    setup = drive_setup(req.seed, job.index, preset, req.sensors.camera_height_m)
    bank = texture_bank(req.seed)
    frames = list(range(job.start, job.stop))
    n_total = len(setup.poses)
    renderer = FrameRenderer(setup, rig, bank, np.arange(n_total), nthreads)
    split = split_of(preset, job.index)
    obj = root / "object" / "training"
    drive_dir = root / "depth_completion" / split / drive_name(job.index)
    kcalib.write_raw_calib(drive_dir / "calib_cam_to_cam.txt", drive_dir / "calib_velo_to_cam.txt", rig.calib,
                           (rig.W, rig.H))
    records = []
    for k, fr in render_drive_frames(renderer, frames, preset.gt_window):
        oid = object_id(preset, job.index, k)
        name = f"{k:010d}.png"
        kfiles.write_image(obj / "image_2" / f"{oid}.png", fr.rgb2)
        kfiles.write_image(obj / "image_3" / f"{oid}.png", fr.rgb3)
        kfiles.write_velodyne(obj / "velodyne" / f"{oid}.bin", fr.scan)
        kcalib.write_object_calib(obj / "calib" / f"{oid}.txt", rig.calib)
        kfiles.write_labels(obj / "label_2" / f"{oid}.txt", fr.labels)
        _link_or_copy(obj / "image_2" / f"{oid}.png", drive_dir / "image_02" / "data" / name)
        pd = drive_dir / "proj_depth"
        kfiles.write_depth_png(pd / "velodyne_raw" / "image_02" / name, fr.sparse_m)
        kfiles.write_depth_png(pd / "groundtruth" / "image_02" / name, fr.groundtruth_m)
        kfiles.write_depth_png(pd / "dense" / "image_02" / name, fr.dense_m)
        dets = []
        if split == "val":  # fr.views are the labelled objects, in the order of fr.labels
            lab = fr.labels
            gts = [GtObject(v.kind, lab.bbox[i], int(max(lab.occluded[i], 0)), float(max(lab.truncated[i], 0.0)),
                            dontcare=bool(lab.type[i] == "DontCare")) for i, v in enumerate(fr.views)]
            for cls, score, box in simulate_detections(gts, rig.image_shape, frame_rng(setup.seed_words, k, 5)):
                dets.append([cls, score, [float(x) for x in box]])
        H, W = rig.image_shape
        in_img = fr.sparse_m > 0
        records.append({
            "oid": oid, "split": split, "drive": job.index, "frame": k, "detections": dets,
            "points": int(len(fr.scan)), "sparse_density": float(in_img.mean()),
            "groundtruth_density": float((fr.groundtruth_m > 0).mean()),
            "dense_density": float((fr.dense_m > 0).mean()),
            "penetration_share": penetration_share(fr.sparse_m, fr.dense_m),
            "groundtruth_penetration_share": penetration_share(fr.groundtruth_m, fr.dense_m),
            "objects": int((fr.labels.type != "DontCare").sum()), "dontcare": int((fr.labels.type == "DontCare").sum()),
        })
    return records


def _run_sequence(req: Request, job: Job, root: Path, rig: Rig, nthreads: int) -> list[dict]:
    setup = _sequence_setup(req, job.index)
    bank = texture_bank(req.seed)
    frames = np.arange(job.start, job.stop)
    renderer = FrameRenderer(setup, rig, bank, job.cull_frames, nthreads)
    seq = root / "odometry" / "sequences" / f"{job.index:02d}"
    records = []
    for i in frames:
        scan = renderer.scan(int(i))
        kfiles.write_velodyne(seq / "velodyne" / f"{i:06d}.bin", scan)
        kfiles.write_image(seq / "image_2" / f"{i:06d}.png", renderer.camera(int(i), 2).rgb)
        kfiles.write_image(seq / "image_3" / f"{i:06d}.png", renderer.camera(int(i), 3).rgb)
        records.append({"seq": job.index, "frame": int(i), "points": int(len(scan))})
    return records


@dataclass(frozen=True)
class UnitTask:
    """Render one work unit into the partial tree ``root`` (picklable; runs in a worker process)."""

    req: Request
    root: str
    nthreads: int = 1

    def key(self, job: Job) -> str:
        return job.name

    def inputs(self, job: Job) -> list[Path]:
        return []  # everything a unit reads is in the request (the trajectory file by its sha256)

    def __call__(self, job: Job) -> list[dict]:
        import cv2

        cv2.setNumThreads(1)
        fn = _run_drive if job.kind == "drive" else _run_sequence
        return fn(self.req, job, Path(self.root), Rig(self.req.sensors), self.nthreads)


def run_job(args: tuple[Request, Job, str, int]) -> tuple[str, list[dict]]:
    """Render one work unit into a tree outside any stage (benchmarks, tests): ``(name, records)``."""
    req, job, root, nthreads = args
    return job.name, UnitTask(req, root, nthreads)(job)


# ----------------------------------------------------------------------------------------- whole tree
@dataclass(frozen=True)
class SynthResult:
    """A finished synthetic tree: its root, counts, summary statistics and the wall time [s] of this call."""

    root: Path
    counts: dict
    stats: dict
    seconds: float
    reused: bool = False


def _read_manifest(root: Path) -> Optional[dict]:
    return read_json(root / MANIFEST)


def _summary(values: list[float]) -> dict:
    a = np.asarray(values, dtype=np.float64)
    if a.size == 0:
        return {}
    return {"mean": float(a.mean()), "min": float(a.min()), "max": float(a.max())}


def _finish(req: Request, root: Path, records: list[dict], rig: Rig, parts: tuple[str, ...]) -> dict:
    """Write the per-tree files of ``parts`` (split lists, 2D detections, figure; calibration, times, poses)
    into ``root`` and return their counts and statistics."""
    preset = req.preset
    counts: dict = {}
    stats: dict = {}
    if "object" in parts:
        obj_recs = sorted((r for r in records if "oid" in r), key=lambda r: r["oid"])
        sets = root / "object" / "ImageSets"
        for split in ("train", "val"):
            ids = [r["oid"] for r in obj_recs if r["split"] == split]
            write_text_atomic(sets / f"{split}.txt", "".join(i + "\n" for i in ids))
        rows = [(r["oid"], d) for r in obj_recs if r["split"] == "val" for d in r["detections"]]
        dets = kfiles.RgbDetections(
            frame_ids=np.array([int(o) for o, _ in rows], np.int64),
            classes=np.array([d[0] for _, d in rows], "<U16"), scores=np.array([d[1] for _, d in rows], np.float64),
            boxes=np.array([d[2] for _, d in rows]).reshape(-1, 4),
            paths=np.array([f"{DETECTION_PREFIX}/{o}.png" for o, _ in rows], dtype=object))
        kfiles.write_rgb_detections(root / "object" / "rgb_detections" / "rgb_detection_val.txt", dets)
        counts.update(object_train=sum(r["split"] == "train" for r in obj_recs),
                      object_val=sum(r["split"] == "val" for r in obj_recs),
                      labels=int(sum(r["objects"] for r in obj_recs)),
                      dontcare=int(sum(r["dontcare"] for r in obj_recs)), detections=len(dets))
        stats.update({k: _summary([r[k] for r in obj_recs]) for k in
                      ("points", "sparse_density", "groundtruth_density", "dense_density", "penetration_share",
                       "groundtruth_penetration_share")})
        if obj_recs:
            from pipeline.synth.figure import write_figure

            val = [r for r in obj_recs if r["split"] == "val"] or obj_recs
            write_figure(root, val[0]["oid"], val[0]["drive"], val[0]["frame"], val[0]["split"])
    on_demand = _on_demand_parts(preset)
    seqs = list(range(preset.odometry_sequences)) if "odometry" in parts else []
    seqs += [spec.number for part, spec in on_demand.items() if part in parts]
    for q in seqs:
        setup = _sequence_setup(req, q)
        seq = root / "odometry" / "sequences" / f"{q:02d}"
        kcalib.write_odometry_calib(seq / "calib.txt", rig.calib)
        kfiles.write_times(seq / "times.txt", setup.times)
        kfiles.write_poses(root / "odometry" / "poses" / f"{q:02d}.txt", relative_poses(setup.poses))
    if "odometry" in parts:
        seq_recs = [r for r in records if "seq" in r and r["seq"] < preset.odometry_sequences]
        counts.update(odometry_sequences=preset.odometry_sequences, odometry_frames=len(seq_recs))
        stats["odometry_points"] = _summary([r["points"] for r in seq_recs])
    for part, spec in on_demand.items():
        if part in parts:
            recs = [r for r in records if r.get("seq") == spec.number]
            counts[f"{part}_frames"] = len(recs)
            stats[f"{part}_points"] = _summary([r["points"] for r in recs])
    return {"counts": counts, "stats": stats}


ON_DEMAND_WORDS = {
    "highway": "a highway (open sky, long straight stretches at about 25 m/s, guard rails, sparse poles, grass "
               "verges and distant hills and trees instead of facades)",
    "residential_loop": "a residential loop (low houses with pitched roofs, trees, parked cars; one lap round a "
                        "block, ending a few metres before its start)",
}


def _readme(req: Request, counts: dict, stats: dict) -> str:
    traj = f"sequence 00 follows the ground-plane track of `{Path(req.trajectory).name}` (height, pitch and roll " \
           "flattened: the world is flat); " if req.trajectory else ""
    later = "not rendered yet: the first command that reads it renders it (or `pipeline data synth --parts {}`)"
    if "object_train" in counts:
        obj = f"""- `object/`: {counts['object_train']} train and {counts['object_val']} val frames with labels computed from the
  geometry. `rgb_detections/rgb_detection_val.txt` is **SIMULATED** detector output (ground-truth boxes with
  jitter, misses, false positives and scores), not the output of any detector.
- `depth_completion/`: the same frames; `proj_depth/velodyne_raw` is the projected scan, `groundtruth` is
  accumulated from {2 * req.preset.gt_window + 1} scans and kept only where it agrees with the camera's
  ray-cast depth, `dense` is the fully dense ray-cast depth (KITTI has none).
"""
    else:
        obj = f"- `object/`, `depth_completion/`: {later.format('object')}.\n"
    if "odometry_frames" in counts:
        odo = f"""- `odometry/`: {counts['odometry_sequences']} sequences, {counts['odometry_frames']} frames in all, 10 Hz;
  {traj}poses are camera-0 poses in the first frame.
"""
    else:
        odo = f"- `odometry/`: {later.format('odometry')}.\n"
    for part, spec in _on_demand_parts(req.preset).items():
        if f"{part}_frames" in counts:
            role = f"; it plays the role of KITTI's {spec.kitti_counterpart}" if spec.kitti_counterpart else ""
            odo += (f"- `odometry/sequences/{spec.seq}` (rendered on demand): {ON_DEMAND_WORDS[spec.character]}, "
                    f"{counts[f'{part}_frames']} frames, 10 Hz{role}.\n")
    if stats.get("points"):
        odo += f"""
Measured on this tree: points per scan {stats['points'].get('mean', 0):.0f}, sparse density
{100 * stats['sparse_density'].get('mean', 0):.2f} %, semi-dense ground truth
{100 * stats['groundtruth_density'].get('mean', 0):.2f} %, sparse pixels more than 1 m behind the dense truth
(penetration) {100 * stats['penetration_share'].get('mean', 0):.2f} %.
"""
    return f"""# Synthetic KITTI-layout data (not KITTI)

Rendered by `pipeline data synth` (preset `{req.preset.name}`, seed {req.seed}): a procedural street world,
ray-cast with open3d's RaycastingScene into the files KITTI ships. The sensors are placed with a real KITTI
calibration (`{DEFAULT_SENSORS.name}`, copied from KITTI object frame 000001): cameras P2 / P3 at 1242 x 375
and a Velodyne HDL-64E pattern (64 beams, +2 to -24.8 deg, 10 Hz).

{obj}{odo}"""


def render_world(out: Path, preset: str | SynthPreset = "default", seed: int = 0, trajectory: Optional[Path] = None,
                 workers: int = 1, force: bool = False, progress: bool = True,
                 sensors: Optional[SensorConfig] = None, parts=None) -> SynthResult:
    """Render the synthetic world's ``parts`` (default all, :data:`PARTS`) into ``out`` (module docstring);
    reuse what is already complete, and add a missing part to a finished tree of the same request."""
    t0 = time.perf_counter()
    out = Path(out)
    pre = get_preset(preset) if isinstance(preset, str) else preset
    want = check_parts(parts, pre)
    if workers < 1:
        raise DataError(f"--workers must be >= 1, got {workers}")
    if trajectory is not None and "odometry" in want:
        if not Path(trajectory).is_file():
            raise DataError("trajectory file not found", trajectory)
        if pre.odometry_sequences:
            load_trajectory(Path(trajectory), pre.odometry_frames)  # a bad file fails here, not in a worker
    req = Request(pre, int(seed), None if trajectory is None else str(Path(trajectory).resolve()),
                  sensors or load_sensors())
    ident = req.identity()
    man = _read_manifest(out)
    have = manifest_parts(man, pre) if man is not None and man.get("identity") == ident and not force else ()
    missing = tuple(p for p in want if p not in have)
    if not missing:
        return SynthResult(out, man["counts"], man["stats"], time.perf_counter() - t0, reused=True)
    if not have and out.exists() and not force and any(out.iterdir()):
        raise DataError("output folder exists and holds something else (another preset, seed or version, or "
                        "not a synthetic tree); remove it or pass --force", out)
    partial = out.with_name(out.name + ".partial")
    # the units are one per-frame stage over the partial tree: another request clears it, a killed render resumes
    task = UnitTask(req, str(partial))
    specs = _on_demand_parts(pre)
    asked = {p: _spec_json(specs[p]) for p in missing if p in specs}
    stage = FrameStage("synth-units", partial, settings={**ident, "on_demand": asked} if asked else ident,
                       code=f"{__version__}+synth{SYNTH_VERSION}")
    jobs = plan_jobs(pre, missing)
    res = stage.run(task, jobs, key=task.key, inputs=task.inputs, workers=workers, desc="synth", progress=progress,
                    size=lambda j: j.frames)
    records = [r for j in jobs for r in res.records[j.name]]
    rig = Rig(req.sensors)
    summary = _finish(req, partial, records, rig, missing)
    if have:  # earlier parts' counts and statistics, then this part's
        summary = {k: {**man[k], **summary[k]} for k in ("counts", "stats")}
    held = [p for p in all_parts(pre) if p in have or p in missing]
    held_specs = {p: _spec_json(specs[p]) for p in held if p in specs}
    write_text_atomic(partial / "SYNTHETIC.md", _readme(req, summary["counts"], summary["stats"]))
    shutil.rmtree(partial / FRAME_RECORDS)
    for name in (STAGE_IDENTITY, STAGE_MANIFEST):
        (partial / name).unlink()
    extra = {"on_demand": held_specs} if held_specs else {}  # absent for the default parts: their bytes stay
    manifest = json.dumps({"status": "complete", "identity": ident, "parts": held, **summary, **extra}, indent=2,
                          sort_keys=True) + "\n"
    if have:  # move the new part's paths into the finished tree, then list the part in its manifest
        for part in missing:
            for sub in part_paths(pre, part):
                if (out / sub).is_dir():  # left by a run killed between this move and the manifest, or stale
                    shutil.rmtree(out / sub)
                elif (out / sub).exists():
                    (out / sub).unlink()
                if (partial / sub).exists():
                    (out / sub).parent.mkdir(parents=True, exist_ok=True)
                    os.replace(partial / sub, out / sub)
        if "object" in missing and (partial / "figure.png").exists():
            os.replace(partial / "figure.png", out / "figure.png")
        os.replace(partial / "SYNTHETIC.md", out / "SYNTHETIC.md")
        write_text_atomic(out / MANIFEST, manifest)
        shutil.rmtree(partial)
        return SynthResult(out, summary["counts"], summary["stats"], time.perf_counter() - t0)
    write_text_atomic(partial / MANIFEST, manifest)
    if out.exists():
        old = out.with_name(out.name + f".old-{os.getpid()}")
        os.replace(out, old)
        os.replace(partial, out)
        shutil.rmtree(old)
    else:
        out.parent.mkdir(parents=True, exist_ok=True)
        os.replace(partial, out)
    return SynthResult(out, summary["counts"], summary["stats"], time.perf_counter() - t0)


def ensure_world(root: Path, preset: str = "default", seed: int = 0, workers: int = 1, parts=None) -> Path:
    """The synthetic world at ``root`` holding ``parts`` (default all), rendering what is not there yet."""
    return render_world(Path(root), preset=preset, seed=seed, workers=workers, parts=parts).root

