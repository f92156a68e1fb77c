"""Write the indoor world in Ma's NYUv2 layout, one work unit per room, atomically.

Layout under ``OUT`` (what :mod:`pipeline.nyu.layouts` reads as ``ma_h5``)::

    train/<kind>_<NNNN>/<nnnnn>.h5    val/<kind>_<NNNN>/<nnnnn>.h5    SYNTHETIC.md    synth_manifest.json

Each ``.h5`` holds ``rgb`` (3, 480, 640) uint8 (channel, row, column) and ``depth`` (480, 640) float32 metres,
gzip-compressed (h5py reads them transparently); ``<NNNN>`` is the room's index + 1 (unique over both splits),
``<nnnnn>`` the frame of its walk, from 00001. Train rooms are rooms 0 .. train_rooms - 1 of the seed, val
rooms the next ones: no val room is seen in training.

Everything is written into ``OUT.partial`` and renamed to ``OUT`` when complete. The rooms are the items of one
:class:`~pipeline.stages.FrameStage` over the partial tree, so a killed run resumes with the rooms it had not
finished, and another request (preset, seed, version) clears it. A finished tree whose manifest matches the
request is reused. The bytes depend on the request alone (not on ``workers`` or on resuming).
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import h5py
import numpy as np

from pipeline import __version__
from pipeline.errors import DataError
from pipeline.fsutil import atomic_path, write_text_atomic
from pipeline.nyu.files import RgbDepth
from pipeline.nyu.protocol import MAX_DEPTH_M, nyu_intrinsics
from pipeline.stages import FRAME_RECORDS, STAGE_IDENTITY, FrameStage, read_json
from pipeline.stages import MANIFEST as STAGE_MANIFEST
from pipeline.synth.indoor_render import room_frames
from pipeline.synth.indoor_rooms import scene_name
from pipeline.synth.presets import IndoorPreset, get_indoor_preset
from pipeline.synth.writers import SynthResult

INDOOR_VERSION = 1
MANIFEST = "synth_manifest.json"
"""The finished tree's manifest (the street world's name: one tree is one or the other, never both)."""
SPLITS = ("train", "val")


@dataclass(frozen=True)
class IndoorRequest:
    """One indoor ``pipeline data synth`` call: preset and seed."""

    preset: IndoorPreset
    seed: int

    def identity(self) -> dict:
        """What the output depends on (stored in the manifest; a finished tree is reused when it matches)."""
        return {"world": "indoor", "version": INDOOR_VERSION, "preset": asdict(self.preset), "seed": self.seed}


@dataclass(frozen=True)
class RoomJob:
    """A work unit: room ``index`` of the seed, in ``split``."""

    index: int
    split: str

    @property
    def name(self) -> str:
        return f"room{self.index:04d}"


def plan_rooms(preset: IndoorPreset) -> list[RoomJob]:
    """The rooms: 0 .. train_rooms - 1 for ``train``, then ``val_rooms`` more for ``val``."""
    n = preset.train_rooms
    return [RoomJob(i, "train") for i in range(n)] + [RoomJob(n + i, "val") for i in range(preset.val_rooms)]


# ----------------------------------------------------------------------------------------- files
def write_ma_frame(path: Path, frame: RgbDepth) -> Path:
    """One of Ma's ``<n>.h5`` files from a frame (rgb (480, 640, 3) uint8, depth (480, 640) float32 m), written
    atomically: ``rgb`` stored (3, 480, 640) (channel, row, column), ``depth`` (480, 640), gzip level 4 with the
    shuffle filter, one chunk per channel; no time stamps, so one frame gives one file, byte for byte."""
    rgb, depth = np.asarray(frame.rgb), np.asarray(frame.depth_m)
    if rgb.shape != (480, 640, 3) or rgb.dtype != np.uint8:
        raise ValueError(f"rgb must be (480, 640, 3) uint8, got {rgb.shape} {rgb.dtype}")
    if depth.shape != (480, 640) or depth.dtype != np.float32:
        raise ValueError(f"depth must be (480, 640) float32, got {depth.shape} {depth.dtype}")
    opts = {"compression": "gzip", "compression_opts": 4, "shuffle": True, "track_times": False}
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w", libver="earliest") as f:
            f.create_dataset("rgb", data=np.ascontiguousarray(rgb.transpose(2, 0, 1)), chunks=(1, 480, 640), **opts)
            f.create_dataset("depth", data=depth, chunks=(480, 640), **opts)
    return Path(path)


def frame_record(frame: RgbDepth) -> dict:
    """Statistics of one frame: depth range and mean [m], share of valid pixels (0 < d <= 10 m), the RGB's
    standard deviation [grey levels] and its ORB keypoints (OpenCV, at most 5000)."""
    import cv2

    d = frame.depth_m
    valid = np.isfinite(d) & (d > 0) & (d <= MAX_DEPTH_M)
    grey = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY)
    orb = cv2.ORB_create(nfeatures=5000)
    return {"depth_min": float(d.min()), "depth_max": float(d.max()), "depth_mean": float(d.mean()),
            "valid": float(valid.mean()), "rgb_std": float(frame.rgb.std()), "orb": len(orb.detect(grey, None))}


@dataclass(frozen=True)
class RoomTask:
    """Render one room's frames into the partial tree ``root`` (picklable; runs in a worker process)."""

    req: IndoorRequest
    root: str
    nthreads: int = 1

    def key(self, job: RoomJob) -> str:
        return job.name

    def inputs(self, job: RoomJob) -> list[Path]:
        return []  # a room depends on the request alone

    def __call__(self, job: RoomJob) -> list[dict]:
        import cv2

        cv2.setNumThreads(1)
        room, poses, frames = room_frames(self.req.seed, job.index, self.req.preset.frames_per_room, self.nthreads)
        scene = scene_name(room, job.index)
        folder = Path(self.root) / job.split / scene
        records = []
        for k, frame in enumerate(frames):
            if not (np.isfinite(frame.depth_m).all() and frame.depth_m.min() > 0 and frame.depth_m.max() < MAX_DEPTH_M):
                raise RuntimeError(f"room {job.index} frame {k}: depth outside (0, {MAX_DEPTH_M}) m")  # a bug, not data
            write_ma_frame(folder / f"{k + 1:05d}.h5", frame)
            records.append({"split": job.split, "scene": scene, "kind": room.kind, "frame": k + 1,
                            "room_size_m": list(room.size_m), "camera_height_m": float(poses[k][2, 3]),
                            **frame_record(frame)})
        return records


# ----------------------------------------------------------------------------------------- whole tree
def _summary(values) -> dict:
    a = np.asarray(list(values), dtype=np.float64)
    if a.size == 0:
        return {}
    return {"mean": float(a.mean()), "min": float(a.min()), "max": float(a.max())}


def _finish(records: list[dict]) -> dict:
    counts: dict = {}
    for split in SPLITS:
        recs = [r for r in records if r["split"] == split]
        counts[f"{split}_frames"] = len(recs)
        counts[f"{split}_rooms"] = len({r["scene"] for r in recs})
    kinds: dict = {}
    for r in records:
        if r["frame"] == 1:
            kinds[r["kind"]] = kinds.get(r["kind"], 0) + 1
    counts["room_kinds"] = dict(sorted(kinds.items()))
    stats = {k: _summary(r[k] for r in records)
             for k in ("depth_min", "depth_max", "depth_mean", "valid", "rgb_std", "orb", "camera_height_m")}
    return {"counts": counts, "stats": stats}


def _readme(req: IndoorRequest, counts: dict, stats: dict) -> str:
    K = nyu_intrinsics()
    kinds = ", ".join(f"{n} {k.replace('_', ' ')}" for k, n in counts["room_kinds"].items())
    s = stats
    return f"""# Synthetic indoor RGB-D frames in Ma's NYUv2 layout (not NYUv2)

Rendered by `pipeline data synth --preset {req.preset.name}` (seed {req.seed}): procedural rooms (walls, floor,
ceiling, a door, a window, furniture composed of boxes and cylinders, pictures), ray-cast with open3d's
RaycastingScene and lit by ceiling lights. **This is not NYUv2**: no frame comes from a Kinect; numbers measured
on these frames are not NYUv2 numbers.

- `train/`: {counts['train_frames']} frames of {counts['train_rooms']} rooms; `val/`: {counts['val_frames']} frames of
  {counts['val_rooms']} other rooms (no val room is seen in training). Rooms: {kinds}.
- `<split>/<room>/<n>.h5`: `rgb` (3, 480, 640) uint8 and `depth` (480, 640) float32 metres, as Ma's files; a room
  is {req.preset.frames_per_room} frames of a short walk with a hand-held camera at 1.2-1.7 m, pitched 2-35 deg down.
- Camera: NYUv2's colour intrinsics (fx {K[0, 0]:.3f}, fy {K[1, 1]:.3f}, cx {K[0, 2]:.3f}, cy {K[1, 2]:.3f} px).
- `depth` is the exact ray-cast depth (z in the camera frame) at every pixel: dense, no holes, no sensor noise
  (a Kinect's depth has both). The RGB has a little blur and sensor noise.

Measured on this tree: depth {s['depth_min']['min']:.2f}-{s['depth_max']['max']:.2f} m (mean per frame
{s['depth_mean']['mean']:.2f} m), valid pixels (0 < depth <= 10 m) {100 * s['valid']['mean']:.1f} %, RGB
standard deviation {s['rgb_std']['mean']:.1f} grey levels, ORB keypoints per frame {s['orb']['mean']:.0f}
({s['orb']['min']:.0f}-{s['orb']['max']:.0f}), camera height {s['camera_height_m']['min']:.2f}-{s['camera_height_m']['max']:.2f} m.
"""


def render_indoor(out: Path, preset: str | IndoorPreset = "indoor", seed: int = 0, workers: int = 1,
                  force: bool = False, progress: bool = True) -> SynthResult:
    """Render the indoor world into ``out`` (module docstring); reuse a finished tree of the same request.

    DataError when ``out`` holds something else (unless ``force``) or ``workers`` < 1.
    """
    t0 = time.perf_counter()
    out = Path(out)
    pre = get_indoor_preset(preset) if isinstance(preset, str) else preset
    if workers < 1:
        raise DataError(f"--workers must be >= 1, got {workers}")
    req = IndoorRequest(pre, int(seed))
    ident = req.identity()
    man = read_json(out / MANIFEST)
    if not force and man is not None and man.get("status") == "complete" and man.get("identity") == ident:
        return SynthResult(out, man["counts"], man["stats"], time.perf_counter() - t0, reused=True)
    if out.exists() and not force and any(out.iterdir()):
        raise DataError("output folder exists and holds something else (another preset, seed or version, or "
                        "not a synthetic tree); remove it or pass --force", out)
    partial = out.with_name(out.name + ".partial")
    task = RoomTask(req, str(partial))
    stage = FrameStage("synth-indoor-rooms", partial, settings=ident, code=f"{__version__}+indoor{INDOOR_VERSION}")
    jobs = plan_rooms(pre)
    res = stage.run(task, jobs, key=task.key, inputs=task.inputs, workers=workers, desc="indoor", progress=progress,
                    size=lambda j: pre.frames_per_room)
    records = [r for j in jobs for r in res.records[j.name]]
    summary = _finish(records)
    write_text_atomic(partial / "SYNTHETIC.md", _readme(req, summary["counts"], summary["stats"]))
    shutil.rmtree(partial / FRAME_RECORDS)
    for name in (STAGE_IDENTITY, STAGE_MANIFEST):
        (partial / name).unlink()
    write_text_atomic(partial / MANIFEST, json.dumps({"status": "complete", "identity": ident, **summary}, indent=2,
                                                     sort_keys=True) + "\n")
    if out.exists():
        old = out.with_name(out.name + f".old-{os.getpid()}")
        os.replace(out, old)
        os.replace(partial, out)
        shutil.rmtree(old)
    else:
        out.parent.mkdir(parents=True, exist_ok=True)
        os.replace(partial, out)
    return SynthResult(out, summary["counts"], summary["stats"], time.perf_counter() - t0)


def ensure_indoor(root: Path, preset: str = "indoor", seed: int = 0, workers: int = 1) -> Path:
    """The indoor world at ``root`` (e.g. :func:`pipeline.synth.presets.embedded_root` ``("indoor", seed)``),
    rendered on first use."""
    return render_indoor(Path(root), preset=preset, seed=seed, workers=workers).root
