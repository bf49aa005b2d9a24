"""Executors: how the runs of a study are computed.

Each executor maps a function over items and yields ``(item, result)`` as
results complete, so the caller can persist each run at once:
:class:`SerialExecutor` (this process), :class:`LocalExecutor` (a local
process pool) and :class:`DaskExecutor` (``dask.distributed``, imported only
when one is made).  :func:`make_executor` picks one by name.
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
        """Yield ``(item, fn(item))`` for each item, in order."""
        for item in items:
            yield item, fn(item)

    def close(self):
        """Nothing to release."""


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
        """Yield ``(item, fn(item))`` as the workers finish them."""
        futures = {self._pool.submit(fn, item): item for item in items}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()

    def close(self):
        """Shut the pool down, cancelling the runs not started."""
        self._pool.shutdown(wait=False, cancel_futures=True)


class DaskExecutor:
    """Run through ``dask.distributed``: a local cluster, or an existing scheduler.

    ``dask.distributed`` is imported when an executor is made, so the other
    executors do not need it.

    Parameters
    ----------
    workers : int or None
        Workers of the local cluster started when no ``scheduler`` is given
        (one thread each, on loopback).
    scheduler : str or None
        Address of a running scheduler (``tcp://host:8786``).
    """

    name = "dask"

    def __init__(self, workers=None, scheduler=None):
        from dask.distributed import Client, LocalCluster

        single_thread_env()
        self._cluster = None
        if scheduler:
            self.client = Client(scheduler)
        else:
            self._cluster = LocalCluster(
                n_workers=workers or os.cpu_count() or 1,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
            )
            self.client = Client(self._cluster)

    def map_unordered(self, fn, items):
        """Yield ``(item, fn(item))`` as the Dask workers finish them."""
        from dask.distributed import as_completed as dask_as_completed

        items = list(items)
        futures = self.client.map(fn, items, pure=False)
        index = {f.key: k for k, f in enumerate(futures)}
        for fut in dask_as_completed(futures):
            yield items[index[fut.key]], fut.result()

    def close(self):
        """Close the client, and the local cluster if this executor started it."""
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(kind="local", workers=None, scheduler=None):
    """An executor by name.

    Parameters
    ----------
    kind : {"local", "dask"}
        ``local``: a process pool of ``workers`` processes (1: serial, in this
        process); ``dask``: :class:`DaskExecutor`.
    workers : int or None
        Number of workers; None: one per core.
    scheduler : str or None
        Address of a running Dask scheduler (``dask`` only).

    Returns
    -------
    SerialExecutor, LocalExecutor or DaskExecutor

    Raises
    ------
    SpecError
        ``kind`` is neither.
    """
    workers = workers or os.cpu_count() or 1
    if kind == "local":
        return SerialExecutor() if workers == 1 else LocalExecutor(workers)
    if kind == "dask":
        return DaskExecutor(workers=workers, scheduler=scheduler)
    from reduction.errors import SpecError

    raise SpecError(f"--executor: expected 'local' or 'dask', got {kind!r}")
