"""The stage runner: cached, resumable, shardable steps that write to disk with a manifest.

A :class:`Stage` names its output folder, the config values it depends on and its input paths. Running it
writes ``manifest.json`` into that folder *last*, with the config hash, input fingerprints, package
versions and start/end times; a rerun whose manifest matches is skipped. Every output file is written
atomically (:mod:`pipeline.fsutil`), so a killed stage leaves no file that looks finished, and no manifest.

Every per-frame cache is a :class:`FrameStage` (completion predictions, detection and SLAM depth maps, frustums,
the synthetic world's work units). Its identity (``stage.json`` in its folder) holds the resolved data root, the
sha256 of the weights it uses, every setting that changes its bytes and the code version (package version and a
digest of the project's sources, plus the versions of the numeric packages). An output folder made with another
identity is never reused: it is cleared and recomputed (or, where a stage says so, refused with one line naming
the folder). Within a matching folder a frame counts as done only when its record (``.frames/<key>.json``,
written after its outputs) holds the same fingerprint of the files the frame reads and every output exists, so a
frame whose input files were replaced is recomputed, and a killed run resumes exactly where it stopped.

Per-frame work goes through :func:`map_frames`: it takes ``--workers N`` processes and ``--shard i/N`` (the
frames ``i, i+N, i+2N, ...``), skips frames that are done, and shows a progress bar.

Input fingerprints are file sizes and modification times (``fingerprint="stat"``), or content hashes
(``"sha256"``). Measured (``make bench``: ``fingerprint_*``) on the default synthetic world's 400 object frames
(1,600 files, 1.06 GB: calibration, left image, scan, labels) on the 2-core development machine: ``stat`` 0.04 s,
``sha256`` 8.5 s, 200 times more, paid on every rerun of every stage. A re-rendered or rewritten tree always
gets new modification times, so ``stat`` is the default; ``sha256`` is there for trees copied with their times
kept.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import functools
import hashlib
import json
import logging
import os
import platform
import shutil
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence, TypeVar

from tqdm import tqdm

from pipeline import __version__
from pipeline.config import config_hash, dump_yaml
from pipeline.errors import DataError
from pipeline.fsutil import list_files, remove_stale_temporaries, write_text_atomic
from pipeline.procutil import worker_pool

T = TypeVar("T")
R = TypeVar("R")
log = logging.getLogger("pipeline")

MANIFEST = "manifest.json"
STAGE_IDENTITY = "stage.json"
FRAME_RECORDS = ".frames"
FINGERPRINTS = ("stat", "sha256")
SOURCE_PACKAGES = ("pipeline", "detection", "slam")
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


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1 (``--max-frames``, ``--runs``)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
    return value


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
    files = [path] if path.is_file() else list_files(path, "*", recursive=True)  # no dotfiles, no temporaries
    for p in files:
        st = p.stat()
        h.update(f"{p.relative_to(path) if p != path else p.name}:{st.st_size}:{st.st_mtime_ns}\n".encode())
    return h.hexdigest()[:16]


def file_sha256(path: os.PathLike | str) -> str:
    """sha256 of a file's bytes (hex), remembered per (path, size, mtime) within a process."""
    st = Path(path).stat()
    return _file_sha256(str(Path(path).resolve()), st.st_size, st.st_mtime_ns)


@functools.lru_cache(maxsize=4096)
def _file_sha256(path: str, size: int, mtime_ns: int) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def files_fingerprint(paths: Iterable[os.PathLike | str], mode: str = "stat") -> str:
    """Identity of a list of files: ``stat`` hashes (name, size, mtime_ns) of each, ``sha256`` their bytes.

    A missing file is a :class:`DataError` naming it (a frame cannot be computed without its inputs).
    """
    if mode not in FINGERPRINTS:
        raise ValueError(f"fingerprint mode must be one of {FINGERPRINTS}, got {mode!r}")
    h = hashlib.sha256()
    for p in paths:
        p = Path(p)
        try:
            st = p.stat()
        except FileNotFoundError:
            raise DataError("input file not found", p) from None
        part = f"{st.st_size}:{st.st_mtime_ns}" if mode == "stat" else file_sha256(p)
        h.update(f"{p.name}:{part}\n".encode())
    return h.hexdigest()[:24]


@functools.lru_cache(maxsize=1)
def source_digest() -> str:
    """sha256 over the Python sources of the project's packages (``pipeline``, ``detection``, ``slam``)."""
    base = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for pkg in SOURCE_PACKAGES:
        for p in sorted((base / pkg).rglob("*.py")):
            h.update(f"{p.relative_to(base).as_posix()}\n".encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def code_version() -> str:
    """The package version and a digest of its sources: a code change changes every cache's identity."""
    return f"{__version__}+src.{source_digest()[:12]}"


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
        """What must match for a finished stage to be reused (config, inputs, extra values, code version)."""
        return {
            "stage": self.name,
            "config_hash": None if self.config is None else config_hash(self.config, self.config_keys),
            "inputs": {str(p): fingerprint(p) for p in self.inputs},
            "extra": _canonical(self.extra),
            "code": code_version(),
        }


def _canonical(value: Any) -> Any:
    """``value`` as plain JSON types (tuples -> lists, paths -> strings), keys sorted."""
    return json.loads(json.dumps(value, sort_keys=True, default=str))


def read_manifest(out_dir: Path) -> Optional[dict]:
    """The manifest of a stage folder; None when there is none or it is not a JSON object."""
    return read_json(Path(out_dir) / MANIFEST)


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
def _call(args: tuple[Callable[[Any], Any], tuple[int, Any]]) -> tuple[int, Any]:
    fn, (i, item) = args
    return i, fn(item)


def map_frames(
    fn: Callable[[T], R],
    items: Sequence[T],
    *,
    workers: int = 1,
    shard: Shard = Shard(),
    done: Optional[Callable[[T], bool]] = None,
    desc: str = "frames",
    progress: bool = True,
    size: Optional[Callable[[T], int]] = None,
) -> list[tuple[T, R]]:
    """Apply ``fn`` to this shard's items, skipping those for which ``done(item)`` is true.

    ``fn`` must be picklable when ``workers > 1`` (processes, spawn-safe; items are handed out in order and
    finish in any order). Returns ``(item, result)`` pairs in item order for the items processed. ``size``
    weighs an item in the progress bar (default 1, e.g. the frames of a work unit). A ``DataError`` in any item
    stops the run and is re-raised (outputs already written stay; they are complete files, so a rerun resumes).
    """
    if workers < 1:
        raise DataError(f"--workers must be >= 1, got {workers}")
    todo = [it for it in shard.select(items) if done is None or not done(it)]
    skipped = len(shard.select(items)) - len(todo)
    if skipped:
        log.info("%s: %d already done, %d to do", desc, skipped, len(todo))
    weight = size or (lambda it: 1)
    bar = tqdm(total=sum(weight(it) for it in todo), desc=desc, unit="frame", disable=not progress or not todo,
               dynamic_ncols=True)
    results: dict[int, R] = {}
    try:
        if workers == 1 or len(todo) <= 1:
            for i, it in enumerate(todo):
                results[i] = fn(it)
                bar.update(weight(it))
        else:
            with worker_pool(min(workers, len(todo))) as pool:
                for i, res in pool.imap_unordered(_call, [(fn, (i, it)) for i, it in enumerate(todo)]):
                    results[i] = res
                    bar.update(weight(todo[i]))
    finally:
        bar.close()
    return [(todo[i], results[i]) for i in sorted(results)]


# ----------------------------------------------------------------------------------------- per-frame stages
ON_CHANGE = ("recompute", "refuse")


@dataclass(frozen=True)
class FrameStage:
    """A per-frame cache: one folder of per-frame outputs with one identity.

    Attributes:
        name: stage name (logs, manifest).
        out_dir: the folder the stage owns; it holds ``stage.json``, ``.frames/`` and ``manifest.json``.
        data_root: the data tree the frames come from (resolved into the identity), or None.
        weights: checkpoint files the outputs depend on (their sha256 goes into the identity).
        settings: every other value that changes the bytes of an output (JSON-able).
        code: the code version (default :func:`code_version`; the synthetic world passes its renderer version).
        fingerprint: ``stat`` or ``sha256``, how the files a frame reads are fingerprinted.
        on_change: ``recompute`` (clear the folder) or ``refuse`` (DataError) when the identity differs.
    """

    name: str
    out_dir: Path
    data_root: Optional[Path] = None
    weights: Sequence[Path] = ()
    settings: Mapping[str, Any] = field(default_factory=dict)
    code: Optional[str] = None
    fingerprint: str = "stat"
    on_change: str = "recompute"

    def __post_init__(self) -> None:
        if self.fingerprint not in FINGERPRINTS:
            raise ValueError(f"fingerprint must be one of {FINGERPRINTS}, got {self.fingerprint!r}")
        if self.on_change not in ON_CHANGE:
            raise ValueError(f"on_change must be one of {ON_CHANGE}, got {self.on_change!r}")

    def identity(self) -> dict:
        """What the folder's outputs depend on besides each frame's own input files."""
        for w in self.weights:
            if not Path(w).is_file():
                raise DataError("weights not found", w)
        return _canonical({
            "stage": self.name,
            "data_root": None if self.data_root is None else str(Path(self.data_root).resolve()),
            "weights_sha256": [file_sha256(w) for w in self.weights],
            "settings": dict(self.settings),
            "code": self.code or code_version(),
            "versions": {k: v for k, v in package_versions().items() if k != "denselidar-suite"},
            "fingerprint": self.fingerprint,
        })

    def record_path(self, key: str) -> Path:
        return _record_path(self.out_dir, key)

    def open(self) -> dict:
        """Make the folder this identity's: keep it when its identity matches (resume), else clear or refuse;
        remove the temporaries that killed writers left in it. Returns the identity.

        Shards that start together (a Slurm array) open one folder at once: the check-and-clear runs under an
        exclusive lock (:func:`folder_lock`), so no shard clears a fresh folder another has just stamped."""
        ident = self.identity()
        with folder_lock(Path(self.out_dir)):
            return self._open(ident)

    def _open(self, ident: dict) -> dict:
        out = Path(self.out_dir)
        stamp = out / STAGE_IDENTITY
        old = read_json(stamp)
        if old is not None and old != ident:
            changed = sorted(k for k in set(old) | set(ident) if old.get(k) != ident.get(k))
            if self.on_change == "refuse":
                raise DataError(f"holds {self.name} outputs made with other {', '.join(changed)}; remove the folder "
                                "or give another --out", out)
            log.info("stage %s: %s changed, outputs in %s discarded", self.name, ", ".join(changed), out)
        if out.is_dir() and old != ident and any(out.iterdir()):
            if old is None:
                log.info("stage %s: %s has outputs of unknown identity, discarded", self.name, out)
            shutil.rmtree(out)
        out.mkdir(parents=True, exist_ok=True)
        removed = remove_stale_temporaries(out)
        if removed:
            log.info("stage %s: removed %d temporaries of a killed run", self.name, removed)
        if old != ident:
            write_text_atomic(stamp, json.dumps(ident, indent=2, sort_keys=True) + "\n")
        return ident

    def run(self, fn: Callable[[T], Any], items: Sequence[T], *, key: Callable[[T], str],
            inputs: Callable[[T], Sequence[Path]], outputs: Callable[[T], Sequence[Path]] = lambda it: (),
            workers: int = 1, shard: Shard = Shard(), desc: Optional[str] = None, progress: bool = True,
            size: Optional[Callable[[T], int]] = None) -> "FrameStageResult":
        """Compute ``fn(item)`` for this shard's items that are not done; return every item's record.

        ``fn`` writes the item's outputs (atomically) and returns a JSON-able result, kept in the item's record.
        ``key``, ``inputs`` and ``outputs`` give an item's unique name, the files it reads and the files it
        writes. With ``workers > 1`` every callable must be picklable (top-level functions, partials, methods
        of frozen dataclasses).
        """
        ident = self.open()
        task = _FrameTask(fn, str(self.out_dir), key, inputs, self.fingerprint)
        ran = map_frames(task, items, workers=workers, shard=shard,
                         done=lambda it: self._record(it, key, inputs, outputs) is not None, desc=desc or self.name,
                         progress=progress, size=size)
        records = {}
        for it in items:
            rec = self._record(it, key, inputs, outputs)
            if rec is not None:
                records[key(it)] = rec["result"]
        complete = len(records) == len(items)
        manifest = Path(self.out_dir) / MANIFEST
        if complete and (ran or not manifest.is_file()):  # rewritten only when the outputs change
            write_text_atomic(manifest, json.dumps(
                {"stage": self.name, "status": "complete", "frames": len(items), "identity": ident,
                 "finished": _now()}, indent=2, sort_keys=True) + "\n")
        return FrameStageResult(Path(self.out_dir), records, complete, len(items) - len(records), len(ran))

    def _record(self, it, key, inputs, outputs) -> Optional[dict]:
        """The item's record when the item is done (same input fingerprint, every output there), else None."""
        rec = read_json(self.record_path(key(it)))
        if rec is None or rec.get("key") != key(it):
            return None
        try:
            if rec.get("inputs") != files_fingerprint(inputs(it), self.fingerprint):
                return None
        except DataError:
            return None
        return rec if all(Path(p).is_file() for p in outputs(it)) else None


@dataclass(frozen=True)
class FrameStageResult:
    """What a :class:`FrameStage` run left: each done item's result by key; ``complete`` when no item is missing;
    ``computed``: how many items this call computed."""

    out_dir: Path
    records: dict
    complete: bool
    missing: int
    computed: int = 0


@dataclass(frozen=True)
class _FrameTask:
    """One frame of a stage in a worker: fingerprint the inputs, run ``fn``, then write the record (last)."""

    fn: Callable[[Any], Any]
    out_dir: str
    key: Callable[[Any], str]
    inputs: Callable[[Any], Sequence[Path]]
    fingerprint: str

    def __call__(self, item: Any) -> Any:
        prints = files_fingerprint(self.inputs(item), self.fingerprint)
        result = self.fn(item)
        k = self.key(item)
        record = {"key": k, "inputs": prints, "result": result}
        write_text_atomic(_record_path(self.out_dir, k), json.dumps(record, sort_keys=True, default=str))
        return result


@contextlib.contextmanager
def folder_lock(folder: Path):
    """Hold an exclusive POSIX lock (``fcntl.lockf``, which NFS and cluster file systems honour) on the lock file
    ``.<name>.lock`` beside ``folder`` (kept; an empty dotfile) for the duration of the block."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    with open(folder.parent / f".{folder.name}.lock", "a+") as f:
        fcntl.lockf(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.lockf(f, fcntl.LOCK_UN)


def _record_path(out_dir: os.PathLike | str, key: str) -> Path:
    """Where the record of item ``key`` lies (one flat folder: slashes in keys become ``__``)."""
    return Path(out_dir) / FRAME_RECORDS / (key.replace("/", "__") + ".json")


def read_json(path: os.PathLike | str) -> Optional[dict]:
    """A JSON object from ``path``; None when the file is missing, unreadable, not JSON or not an object."""
    try:
        value = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    return value if isinstance(value, dict) else None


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
