"""The stage runner: cached, resumable, shardable steps that write to disk with a manifest.

A :class:`Stage` names its output folder, the config values it depends on and its input paths. Running it
writes ``manifest.json`` into that folder *last*, with the config hash, input fingerprints, package
versions and start/end times; a rerun whose manifest matches is skipped. Every output file is written
atomically (:mod:`pipeline.fsutil`), so a killed stage leaves no file that looks finished, and no manifest.

Per-frame work goes through :func:`map_frames`: it takes ``--workers N`` processes and ``--shard i/N`` (the
frames ``i, i+N, i+2N, ...``), skips frames whose outputs already exist (resume), and shows a progress bar.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import platform
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any, Callable, Optional, Sequence, TypeVar

from tqdm import tqdm

from pipeline.config import config_hash, dump_yaml
from pipeline.errors import DataError
from pipeline.fsutil import write_text_atomic
from pipeline.procutil import worker_pool

T = TypeVar("T")
R = TypeVar("R")
log = logging.getLogger("pipeline")

MANIFEST = "manifest.json"
TRACKED_PACKAGES = ("denselidar-suite", "numpy", "scipy", "torch", "opencv-python-headless", "open3d-cpu",
                    "open3d", "evo", "pyorbslam3")


# ----------------------------------------------------------------------------------------- shards
@dataclass(frozen=True)
class Shard:
    """Shard ``index`` of ``count``: the frames ``index, index + count, ...`` of a sorted frame list."""

    index: int = 0
    count: int = 1

    def __post_init__(self) -> None:
        if self.count < 1 or not 0 <= self.index < self.count:
            raise DataError(f"shard must be i/N with 0 <= i < N, got {self.index}/{self.count}")

    def select(self, items: Sequence[T]) -> list[T]:
        return list(items[self.index :: self.count])

    @property
    def is_whole(self) -> bool:
        return self.count == 1

    def __str__(self) -> str:
        return f"{self.index}/{self.count}"


def parse_shard(text: str) -> Shard:
    """Parse ``i/N`` (as given to ``--shard``)."""
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--shard must look like i/N (e.g. 0/4), got {text!r}") from None
    try:
        return Shard(i, n)
    except DataError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def add_frame_args(parser: argparse.ArgumentParser) -> None:
    """Add ``--workers N`` and ``--shard i/N`` to a per-frame command."""
    parser.add_argument("--workers", type=int, default=1, help="worker processes for per-frame work (default 1)")
    parser.add_argument("--shard", type=parse_shard, default=Shard(), metavar="i/N",
                        help="process only shard i of N of the frames (for cluster schedulers; default 0/1)")


# ----------------------------------------------------------------------------------------- fingerprints
def fingerprint(path: Path) -> str:
    """Cheap identity of a file or folder: sizes and modification times (of every file below a folder)."""
    path = Path(path)
    if not path.exists():
        raise DataError("stage input not found", path)
    h = hashlib.sha256()
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for p in files:
        st = p.stat()
        h.update(f"{p.relative_to(path) if p != path else p.name}:{st.st_size}:{st.st_mtime_ns}\n".encode())
    return h.hexdigest()[:16]


def package_versions() -> dict[str, str]:
    """Versions of the packages that shape results (those installed), plus Python's."""
    out = {"python": platform.python_version()}
    for name in TRACKED_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


# ----------------------------------------------------------------------------------------- stages
@dataclass(frozen=True)
class Stage:
    """One cached step.

    Attributes:
        name: stage name (also used in logs).
        out_dir: folder the stage writes; it holds the manifest.
        config: the config object the stage reads (a dataclass).
        config_keys: dotted keys of ``config`` the stage depends on (None: all of it).
        inputs: files or folders whose change invalidates the stage.
        extra: further values the outputs depend on (e.g. a frame list), hashed into the manifest.
    """

    name: str
    out_dir: Path
    config: Any = None
    config_keys: Optional[Sequence[str]] = None
    inputs: Sequence[Path] = ()
    extra: dict = field(default_factory=dict)

    def identity(self) -> dict:
        """What must match for a finished stage to be reused."""
        return {
            "stage": self.name,
            "config_hash": None if self.config is None else config_hash(self.config, self.config_keys),
            "inputs": {str(p): fingerprint(p) for p in self.inputs},
            "extra": json.loads(json.dumps(self.extra, sort_keys=True, default=str)),
        }


def read_manifest(out_dir: Path) -> Optional[dict]:
    p = Path(out_dir) / MANIFEST
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError:
        return None


def is_finished(stage: Stage) -> bool:
    """True if ``stage`` has a complete manifest matching its current config and inputs."""
    m = read_manifest(stage.out_dir)
    if not m or m.get("status") != "complete":
        return False
    ident = stage.identity()
    return all(m.get(k) == v for k, v in ident.items())


def run_stage(stage: Stage, work: Callable[[Path], Optional[dict]], force: bool = False) -> dict:
    """Run ``work(out_dir)`` unless ``stage`` is finished; return the stage manifest.

    ``work`` writes its outputs (atomically) into ``out_dir`` and may return a dict of results that is stored
    in the manifest under ``results``. The resolved config is saved as ``config.yaml`` beside the outputs.
    """
    if not force and is_finished(stage):
        log.info("stage %s: up to date, skipped (%s)", stage.name, stage.out_dir)
        return read_manifest(stage.out_dir) or {}
    stage.out_dir.mkdir(parents=True, exist_ok=True)
    old = stage.out_dir / MANIFEST
    if old.exists():
        old.unlink()  # outputs may change below: never leave a manifest that vouches for them
    started = _now()
    t0 = time.perf_counter()
    log.info("stage %s: running into %s", stage.name, stage.out_dir)
    if stage.config is not None:
        write_text_atomic(stage.out_dir / "config.yaml", dump_yaml(stage.config))
    results = work(stage.out_dir) or {}
    manifest = {
        **stage.identity(),
        "status": "complete",
        "versions": package_versions(),
        "started": started,
        "finished": _now(),
        "seconds": round(time.perf_counter() - t0, 3),
        "results": results,
    }
    write_text_atomic(stage.out_dir / MANIFEST, json.dumps(manifest, indent=2, sort_keys=True, default=str) + "\n")
    log.info("stage %s: done in %.1f s", stage.name, manifest["seconds"])
    return manifest


# ----------------------------------------------------------------------------------------- per-frame work
def _call(args: tuple[Callable[[Any], Any], Any]) -> Any:
    fn, item = args
    return fn(item)


def map_frames(
    fn: Callable[[T], R],
    items: Sequence[T],
    *,
    workers: int = 1,
    shard: Shard = Shard(),
    done: Optional[Callable[[T], bool]] = None,
    desc: str = "frames",
    progress: bool = True,
) -> list[tuple[T, R]]:
    """Apply ``fn`` to this shard's items, skipping those for which ``done(item)`` is true.

    ``fn`` must be a picklable top-level function when ``workers > 1`` (processes, spawn-safe). Returns
    ``(item, result)`` pairs in item order for the items processed. A ``DataError`` in any item stops the
    run and is re-raised (outputs already written stay; they are complete files, so a rerun resumes).
    """
    if workers < 1:
        raise DataError(f"--workers must be >= 1, got {workers}")
    todo = [it for it in shard.select(items) if done is None or not done(it)]
    skipped = len(shard.select(items)) - len(todo)
    if skipped:
        log.info("%s: %d already done, %d to do", desc, skipped, len(todo))
    bar = tqdm(total=len(todo), desc=desc, unit="frame", disable=not progress or not todo, dynamic_ncols=True)
    out: list[tuple[T, R]] = []
    try:
        if workers == 1 or len(todo) <= 1:
            for it in todo:
                out.append((it, fn(it)))
                bar.update(1)
        else:
            with worker_pool(min(workers, len(todo))) as pool:
                for it, res in zip(todo, pool.imap(_call, [(fn, it) for it in todo])):
                    out.append((it, res))
                    bar.update(1)
    finally:
        bar.close()
    return out


class _StderrHandler(logging.StreamHandler):
    """A stream handler that writes to whatever ``sys.stderr`` is when a record is emitted."""

    @property
    def stream(self):  # type: ignore[override]
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        pass


def setup_run_log(run_dir: Path, name: str = "run.log") -> Path:
    """Send the ``pipeline`` logger's records to ``run_dir/name`` (appending; this run only) and to stderr."""
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / name
    log.setLevel(logging.INFO)
    for h in [h for h in log.handlers if isinstance(h, logging.FileHandler)]:
        if Path(h.baseFilename) != path.resolve():
            log.removeHandler(h)
            h.close()
    if not any(isinstance(h, logging.FileHandler) for h in log.handlers):
        fh = logging.FileHandler(path)
        fh.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
        log.addHandler(fh)
    if not any(isinstance(h, _StderrHandler) for h in log.handlers):
        sh = _StderrHandler()
        sh.setFormatter(logging.Formatter("[%(name)s] %(message)s"))
        log.addHandler(sh)
    return path
