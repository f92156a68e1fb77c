"""Worker pools: spawned children with one BLAS / OpenMP thread, the parent's environment untouched."""

import os

from pipeline.procutil import THREAD_VARS, worker_pool


def test_children_are_spawned_single_threaded_and_parent_env_restored(monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "7")
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    with worker_pool(2) as pool:
        assert pool._ctx.get_start_method() == "spawn"  # never fork a parent that may run threads
        seen = pool.map(os.getenv, list(THREAD_VARS))
        pids = {pool.apply(os.getpid) for _ in range(4)}
    assert seen == ["1"] * len(THREAD_VARS)
    assert os.getpid() not in pids
    assert os.environ["OMP_NUM_THREADS"] == "7"
    assert "MKL_NUM_THREADS" not in os.environ
