"""Shards that start together: a per-frame stage folder is opened under an exclusive lock."""

from __future__ import annotations

import subprocess
import sys
import time

from pipeline.stages import FrameStage

_HOLD = """
import fcntl, sys, time
f = open(sys.argv[1], "a+")
fcntl.lockf(f, fcntl.LOCK_EX)
print("locked", flush=True)
time.sleep(float(sys.argv[2]))
"""


def test_open_waits_for_another_process_holding_the_folder_lock(tmp_path):
    out = tmp_path / "stage"
    holder = subprocess.Popen([sys.executable, "-c", _HOLD, str(tmp_path / ".stage.lock"), "1.5"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        t0 = time.monotonic()
        ident = FrameStage("s", out, settings={"a": 1}).open()
        waited = time.monotonic() - t0
    finally:
        holder.wait(timeout=30)
    assert waited > 1.0  # it could not open (and maybe clear) the folder while the other process held the lock
    assert (out / "stage.json").is_file() and ident["settings"] == {"a": 1}


def test_a_fresh_folder_stamped_by_one_shard_is_kept_by_the_next(tmp_path):
    out = tmp_path / "stage"
    stage = FrameStage("s", out, settings={"a": 1})
    stage.open()
    (out / "frame.png").write_bytes(b"written by shard 0")
    stage.open()  # shard 1 starts: same identity, nothing cleared
    assert (out / "frame.png").read_bytes() == b"written by shard 0"
