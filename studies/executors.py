"""Executors: how the runs of a study are computed.

Each executor maps a function over items and yields ``(item, result)`` as
results complete, so the caller can persist each run at once.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from concurrent.futures import ProcessPoolExecutor, as_completed

#: Thread variables set to 1 so that workers do not oversubscribe the cores.
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def single_thread_env():
    """Make BLAS single-threaded in processes started from now on."""
    for var in THREAD_VARS:
        os.environ.setdefault(var, "1")


class SerialExecutor:
    """Runs in this process, one after the other (``-j 1``)."""

    name = "serial"

    def map_unordered(self, fn, items):
        for item in items:
            yield item, fn(item)

    def close(self):
        pass


class LocalExecutor:
    """A local process pool of ``workers`` processes, one BLAS thread each.

    Workers fork from a server process that has imported the runner once
    (``forkserver`` with preload), so they start in milliseconds without
    inheriting this process's threads.
    """

    name = "local"

    def __init__(self, workers):
        single_thread_env()
        self.workers = workers
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["studies._worker"])
        self._pool = ProcessPoolExecutor(workers, mp_context=ctx)

    def map_unordered(self, fn, items):
        futures = {self._pool.submit(fn, item): item for item in items}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()

    def close(self):
        self._pool.shutdown(wait=False, cancel_futures=True)


def make_executor(kind="local", workers=None, scheduler=None):
    """An executor by name: ``local`` (``workers`` processes, 1 = serial) or ``dask``."""
    workers = workers or os.cpu_count() or 1
    if kind == "local":
        return SerialExecutor() if workers == 1 else LocalExecutor(workers)
    if kind == "dask":
        from .dask_executor import DaskExecutor

        return DaskExecutor(workers=workers, scheduler=scheduler)
    from reduction.errors import SpecError

    raise SpecError(f"--executor: expected 'local' or 'dask', got {kind!r}")
