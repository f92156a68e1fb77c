"""Worker pools: spawned children with one BLAS / OpenMP thread, the parent's environment untouched; NumPy's
huge-page advice off unless the user chose."""

import os

from pipeline.procutil import HUGEPAGE_VAR, THREAD_VARS, avoid_transparent_hugepages, worker_pool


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


def test_transparent_hugepage_advice_is_off_for_us_and_our_children(monkeypatch):
    import numpy as np

    monkeypatch.delenv(HUGEPAGE_VAR, raising=False)
    getter = np._core.multiarray._get_madvise_hugepage
    before = getter()
    try:
        assert avoid_transparent_hugepages() is True
        assert os.environ[HUGEPAGE_VAR] == "0" and getter() is False  # applied to the imported NumPy too
        with worker_pool(1) as pool:  # a spawned child reads it when it imports NumPy
            assert pool.apply(_child_hugepage_advice) == ("0", False)
    finally:
        np._core.multiarray._set_madvise_hugepage(before)


def test_a_library_caller_s_pool_children_get_no_hugepage_advice_either(monkeypatch):
    monkeypatch.delenv(HUGEPAGE_VAR, raising=False)  # the CLI not involved: worker_pool alone
    with worker_pool(1) as pool:
        assert pool.apply(_child_hugepage_advice) == ("0", False)
    assert HUGEPAGE_VAR not in os.environ  # the parent's environment as it was
    monkeypatch.setenv(HUGEPAGE_VAR, "1")
    with worker_pool(1) as pool:
        assert pool.apply(_child_hugepage_advice)[0] == "1"


def test_an_explicit_hugepage_choice_is_kept(monkeypatch):
    import numpy as np

    monkeypatch.setenv(HUGEPAGE_VAR, "1")
    before = np._core.multiarray._get_madvise_hugepage()
    assert avoid_transparent_hugepages() is False
    assert os.environ[HUGEPAGE_VAR] == "1" and np._core.multiarray._get_madvise_hugepage() == before


def _child_hugepage_advice():
    import numpy as np

    return os.environ.get(HUGEPAGE_VAR), np._core.multiarray._get_madvise_hugepage()
