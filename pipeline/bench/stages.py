"""Cost of the per-frame stages' input fingerprints: file sizes and times (``stat``) against content hashes.

Fingerprints every file the object frames of a synthetic world are read from (calibration, left image, scan,
labels): the embedded default world when it is rendered (``make run`` renders it), else the ``tiny`` preset
rendered into a temporary folder. Figures: ``fingerprint_stat_ms_per_1000_files`` and
``fingerprint_sha256_s_per_gb`` (cold hashes, nothing remembered between files), and the world measured
(``fingerprint_world_files``, ``fingerprint_world_gb``, ``fingerprint_world_stat_s``,
``fingerprint_world_sha256_s``). This is the measurement behind ``FrameStage``'s default (``stat``).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path


def _object_files(root: Path) -> list[Path]:
    from pipeline.kitti.layouts import ObjectLayout, find_layout

    layout = ObjectLayout(find_layout(root, "object"))
    files: list[Path] = []
    for split in ("train", "val"):
        for f in layout.frames(split):
            files += [p for p in (f.calib, f.image_2, f.velodyne, f.label_2) if p is not None]
    return files


def _measure(files: list[Path]) -> dict[str, float]:
    from pipeline.stages import _file_sha256, files_fingerprint

    t0 = time.perf_counter()
    files_fingerprint(files, "stat")
    t_stat = time.perf_counter() - t0
    _file_sha256.cache_clear()
    t0 = time.perf_counter()
    files_fingerprint(files, "sha256")
    t_sha = time.perf_counter() - t0
    gb = sum(p.stat().st_size for p in files) / 1e9
    return {"fingerprint_stat_ms_per_1000_files": round(1e3 * t_stat / len(files) * 1000, 3),
            "fingerprint_sha256_s_per_gb": round(t_sha / gb, 3),
            "fingerprint_world_files": float(len(files)), "fingerprint_world_gb": round(gb, 3),
            "fingerprint_world_stat_s": round(t_stat, 4), "fingerprint_world_sha256_s": round(t_sha, 3)}


def measure() -> dict[str, float | None]:
    from pipeline.synth import embedded_root, render_world

    default = embedded_root("default", 0)
    if (default / "synth_manifest.json").is_file():
        return _measure(_object_files(default))
    with tempfile.TemporaryDirectory() as tmp:
        render_world(Path(tmp) / "tiny", preset="tiny", seed=0, workers=2, progress=False)
        return _measure(_object_files(Path(tmp) / "tiny"))
