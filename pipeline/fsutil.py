"""Durable atomic file output: write under a temporary name in the target folder, fsync, rename, fsync the folder.

A killed process (or a power loss) therefore never leaves a half-written or zero-length file under a final name:
the data reach the disk before the rename, and the rename reaches the disk before the call returns. Outputs
take the mode the process's umask gives a new file (``0o666 & ~umask``), as ``open()`` would.

Temporaries are named ``.<stem>.<host>-<pid>.<random>.tmp<suffix>`` (a dotfile, so folder listings that skip
dotfiles never see them); :func:`is_temporary` recognises them and :func:`remove_stale_temporaries` clears those
whose writer is gone: a process of this host that no longer runs, or any temporary older than a day (a writer on
another host of a shared file system).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import socket
import tempfile
import time
from pathlib import Path
from typing import Iterator

_TMP_RE = re.compile(r"^\..+\.(?P<host>[0-9a-f]{8})-(?P<pid>[0-9]+)\.[A-Za-z0-9_]{6,}\.tmp(\.[^/]*)?$")
HOST_TAG = hashlib.sha256(socket.gethostname().encode()).hexdigest()[:8]
STALE_AFTER_S = 24 * 3600.0
"""A temporary of another host counts as stale after this long (its writer cannot be asked whether it runs)."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode a new file gets under the current umask (``0o666 & ~umask``)."""
    return 0o666 & ~_umask()


def is_temporary(path: os.PathLike | str) -> bool:
    """True for a temporary that :func:`atomic_path` makes (``.<stem>.<host>-<pid>.<random>.tmp<suffix>``)."""
    return bool(_TMP_RE.match(Path(path).name))


def is_listed(path: os.PathLike | str) -> bool:
    """True when a folder listing should show ``path``: neither a dotfile nor a temporary."""
    name = Path(path).name
    return not name.startswith(".") and not is_temporary(name)


def fsync_dir(folder: os.PathLike | str) -> None:
    """Flush a folder's entries (a rename into it) to disk; a no-op where folders cannot be opened."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. platforms without O_RDONLY on folders
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some file systems refuse fsync on folders
        pass
    finally:
        os.close(fd)


def fsync_file(path: os.PathLike | str) -> None:
    """Flush a closed file's data to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: os.PathLike | str) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success make it durable and rename it onto ``path``.

    The caller writes the temporary with any writer (OpenCV, open3d, torch choose formats by extension: the
    temporary keeps the suffix of ``path``) and closes it. Then the file is fsynced, given the umask's mode,
    renamed onto ``path``, and the folder is fsynced. On error the temporary is removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.{HOST_TAG}-{os.getpid()}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        fsync_file(tmp_path)
        os.chmod(tmp_path, file_mode())
        os.replace(tmp_path, path)
        fsync_dir(path.parent)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def write_text_atomic(path: os.PathLike | str, text: str) -> Path:
    """Write ``text`` to ``path`` durably and atomically; return the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_bytes_atomic(path: os.PathLike | str, data: bytes) -> Path:
    """Write ``data`` to ``path`` durably and atomically; return the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def _alive(pid: int) -> bool:
    """True while process ``pid`` of this host runs (a zombie, killed but not yet reaped, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - a process of another user
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:  # no procfs: trust the signal test
        return True
    return stat.rsplit(")", 1)[-1].split()[0] not in ("Z", "X")


def is_stale_temporary(path: os.PathLike | str, now: float | None = None) -> bool:
    """True for a temporary whose writer is gone: a dead process of this host, or older than a day."""
    m = _TMP_RE.match(Path(path).name)
    if not m:
        return False
    if m["host"] == HOST_TAG and int(m["pid"]) != os.getpid() and not _alive(int(m["pid"])):
        return True
    try:
        age = (time.time() if now is None else now) - Path(path).stat().st_mtime
    except FileNotFoundError:
        return False
    return age > STALE_AFTER_S


def remove_stale_temporaries(folder: os.PathLike | str) -> int:
    """Remove the temporaries that killed writers left anywhere below ``folder``; return how many.

    Temporaries of live writers (another shard writing into the same folder) are left alone.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    n = 0
    for p in folder.rglob(".*.tmp*"):
        if p.is_file() and is_stale_temporary(p):
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
                n += 1
    return n


def list_files(folder: os.PathLike | str, pattern: str = "*", recursive: bool = False) -> list[Path]:
    """The files of ``folder`` matching ``pattern``, sorted, without dotfiles and temporaries (at any depth)."""
    folder = Path(folder)
    found = folder.rglob(pattern) if recursive else folder.glob(pattern)
    return sorted(p for p in found if p.is_file() and all(is_listed(part) for part in p.relative_to(folder).parts))
