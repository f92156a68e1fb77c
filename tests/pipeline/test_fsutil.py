"""Durable atomic writes: fsync before rename, the umask's mode, temporaries recognised and cleared."""

from __future__ import annotations

import os

import pytest

from pipeline import fsutil
from pipeline.fsutil import (
    HOST_TAG,
    atomic_path,
    is_listed,
    is_temporary,
    list_files,
    remove_stale_temporaries,
    write_text_atomic,
)


def test_write_fsyncs_file_then_folder_then_returns(tmp_path, monkeypatch):
    calls = []
    real_fsync = os.fsync

    def spy(fd):
        calls.append(os.readlink(f"/proc/self/fd/{fd}"))
        return real_fsync(fd)

    monkeypatch.setattr(os, "fsync", spy)
    p = write_text_atomic(tmp_path / "a" / "x.txt", "hello")
    assert p.read_text() == "hello"
    assert len(calls) == 2 and is_temporary(calls[0]) and calls[1] == str(tmp_path / "a")


def test_mode_follows_umask(tmp_path):
    old = os.umask(0o022)
    try:
        p = write_text_atomic(tmp_path / "m.txt", "x")
        assert p.stat().st_mode & 0o777 == 0o644
        os.umask(0o077)
        q = write_text_atomic(tmp_path / "n.txt", "x")
        assert q.stat().st_mode & 0o777 == 0o600
    finally:
        os.umask(old)


def test_error_removes_temporary_and_keeps_old_file(tmp_path):
    target = tmp_path / "f.png"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("killed")
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["f.png"]


def test_temporaries_are_not_listed_and_stale_ones_removed(tmp_path):
    (tmp_path / "000001.png").write_bytes(b"x")
    dead = tmp_path / f".000002.{HOST_TAG}-999999999.k3j2h1g0.tmp.png"
    dead.write_bytes(b"half")
    live = tmp_path / f".000003.{HOST_TAG}-{os.getpid()}.a1b2c3d4.tmp.png"
    live.write_bytes(b"being written")
    other_host = tmp_path / ".000004.0000beef-1.a1b2c3d4.tmp.png"
    other_host.write_bytes(b"another machine's writer")
    (tmp_path / ".hidden.png").write_bytes(b"x")
    assert [p.name for p in list_files(tmp_path, "*.png")] == ["000001.png"]
    assert is_temporary(dead) and not is_temporary(tmp_path / "000001.png") and not is_listed(".hidden.png")
    assert remove_stale_temporaries(tmp_path) == 1 and not dead.exists() and live.exists() and other_host.exists()
    old = other_host.stat().st_mtime - fsutil.STALE_AFTER_S - 10
    os.utime(other_host, (old, old))
    assert remove_stale_temporaries(tmp_path) == 1 and not other_host.exists()


def test_list_files_recursive_skips_dot_folders(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "1.png").write_bytes(b"x")
    (tmp_path / ".frames").mkdir()
    (tmp_path / ".frames" / "2.png").write_bytes(b"x")
    assert [p.relative_to(tmp_path).as_posix() for p in list_files(tmp_path, "*.png", recursive=True)] == ["a/1.png"]


def test_a_killed_but_unreaped_writer_counts_as_gone(tmp_path):
    import signal
    import subprocess
    import sys

    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        os.kill(child.pid, signal.SIGKILL)
        import time

        time.sleep(0.3)  # killed, not yet waited for: a zombie that os.kill(pid, 0) still finds
        tmp = tmp_path / f".x.{HOST_TAG}-{child.pid}.abcdef12.tmp.png"
        tmp.write_bytes(b"half")
        assert fsutil.is_stale_temporary(tmp)
    finally:
        child.wait()
