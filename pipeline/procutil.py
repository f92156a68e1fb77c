"""Worker process pools for per-frame work: spawned (never forked) children, one compute thread each.

Forking a process that already runs threads (torch's and OpenMP's pools, open3d's TBB workers, a finished
renderer's pool) copies their locks in whatever state they are in, and a child that needs one waits forever:
``pipeline run detection`` hung this way right after rendering the embedded world. Spawned children start
a fresh interpreter; the work must be picklable top-level functions and data.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
from contextlib import contextmanager
from typing import Iterator

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
"""Environment variables that size the BLAS / OpenMP thread pools of the children (set to 1 while they start)."""


HUGEPAGE_VAR = "NUMPY_MADVISE_HUGEPAGE"
"""NumPy's switch for asking the kernel to back large arrays with transparent huge pages (read at import)."""


def avoid_transparent_hugepages() -> bool:
    """Stop NumPy from asking for transparent huge pages (``madvise``) on large arrays, unless the user chose.

    Where the kernel's THP ``defrag`` policy is ``madvise`` and no free huge pages are at hand (a small VM,
    as here: ``AnonHugePages`` stays 0 kB), every first touch of such an array runs a direct compaction that
    fails: building the texture bank took 2.9 s of system time with the advice and 0.5 s without, and one
    worker's render 10 % more wall time. Sets ``NUMPY_MADVISE_HUGEPAGE=0`` (inherited by spawned children) and
    applies it to an already imported NumPy; an explicit ``NUMPY_MADVISE_HUGEPAGE`` in the environment wins.
    Returns whether the advice is now off.
    """
    if os.environ.setdefault(HUGEPAGE_VAR, "0") != "0":
        return False
    np = sys.modules.get("numpy")
    setter = getattr(getattr(getattr(np, "_core", None), "multiarray", None), "_set_madvise_hugepage", None)
    if setter is not None:
        setter(False)
    return True


@contextmanager
def worker_pool(processes: int) -> Iterator[mp.pool.Pool]:
    """A ``spawn`` pool of ``processes`` workers whose BLAS / OpenMP pools have one thread (the parallelism is
    the processes) and whose NumPy asks for no huge pages (see :func:`avoid_transparent_hugepages`; an explicit
    ``NUMPY_MADVISE_HUGEPAGE`` is passed on as it is); the parent's environment is restored when the pool has
    started."""
    ctx = mp.get_context("spawn")
    child = {k: "1" for k in THREAD_VARS}
    child.setdefault(HUGEPAGE_VAR, os.environ.get(HUGEPAGE_VAR, "0"))
    saved = {k: os.environ.get(k) for k in child}
    os.environ.update(child)
    try:
        pool = ctx.Pool(processes)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    with pool:
        yield pool
