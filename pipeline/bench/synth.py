"""Speed of the synthetic world: seconds per object frame and per odometry frame, the tiny and default presets.

``synth_s_per_object_frame`` and ``synth_s_per_odometry_frame`` time one work unit of each kind in this
process (one core): a drive of 4 object frames (with the 10 extra scans its ground truth accumulates) and
20 odometry frames, world building included. ``synth_tiny_s`` and ``synth_default_s`` render the whole
``tiny`` / ``default`` preset once into a temporary folder with 2 workers (targets: well under 30 s, and under
10 minutes, on 2 cores).
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path


def _time_job(kind: str, frames: int) -> float:
    from pipeline.synth.presets import get_preset, load_sensors
    from pipeline.synth.writers import Job, Request, run_job

    preset = replace(get_preset("default"), frames_per_drive=frames, odometry_frames=frames, later_sequence_frames=0)
    req = Request(preset, 12345, None, load_sensors())
    w = preset.gt_window
    job = Job("drive", 0, w, w + frames) if kind == "drive" else Job("sequence", 1, 0, frames)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_job((req, job, tmp, 1))
        return (time.perf_counter() - t0) / frames


def measure() -> dict[str, float | None]:
    from pipeline.synth import render_world

    out = {"synth_s_per_object_frame": round(_time_job("drive", 4), 3),
           "synth_s_per_odometry_frame": round(_time_job("sequence", 20), 3)}
    for name in ("tiny", "default"):
        with tempfile.TemporaryDirectory() as tmp:
            res = render_world(Path(tmp) / name, preset=name, seed=0, workers=2, progress=False)
            out[f"synth_{name}_s"] = round(res.seconds, 1)
    return out
