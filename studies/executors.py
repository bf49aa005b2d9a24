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
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

#: Thread variables set to 1 so that workers do not oversubscribe the cores.
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def single_thread_env():
    """Make BLAS single-threaded in processes started from now on."""
    for var in THREAD_VARS:
        os.environ.setdefault(var, "1")


class SerialExecutor:
    """Runs in this process, one after the other (``-j 1``)."""

    name = "serial"

    def map_unordered(self, fn, items, fallback=None):
        """Yield ``(item, fn(item))`` for each item, in order (``fallback`` unused: nothing can die alone here)."""
        for item in items:
            yield item, fn(item)

    def close(self):
        """Nothing to release."""


class LocalExecutor:
    """A local process pool of ``workers`` processes, one BLAS thread each, that survives its workers.

    Workers fork from a server process that has imported the runner once
    (``forkserver`` with preload), so they start in milliseconds without
    inheriting this process's threads; they ignore Ctrl-C (this process
    handles it) and exit when this process is gone (:func:`worker_init`).
    At most ``workers`` runs are handed out at a time, so when a worker dies
    (``os._exit``, a signal, the OOM killer) only those runs are in doubt:
    the pool is replaced, they are rerun one at a time, and the one that
    kills its worker again is reported through ``fallback`` as
    ``worker_died``.  A run still going ``grace`` seconds after its
    ``timeout`` (one that does not let the worker's own time limit act) has
    its worker killed and is reported as ``timeout``.
    """

    name = "local"

    def __init__(self, workers, timeout=None, grace=30.0):
        single_thread_env()
        self.workers = workers
        self.timeout, self.grace = timeout, grace
        self._ctx = mp.get_context("forkserver")
        self._ctx.set_forkserver_preload(["studies._worker"])
        self._pool = self._new_pool()

    def _new_pool(self):
        return ProcessPoolExecutor(self.workers, mp_context=self._ctx, initializer=worker_init, initargs=(os.getpid(),))

    def map_unordered(self, fn, items, fallback=None):
        """Yield ``(item, fn(item))`` as the workers finish them (``fallback(item, status, message)`` if none can)."""
        self._pending, self._suspects, self._running = list(items)[::-1], [], {}
        while self._pending or self._suspects or self._running:
            self._fill(fn)
            done, _ = wait(self._running, timeout=0.5, return_when=FIRST_COMPLETED)
            out = [(self._running.pop(f)[0], f.result()) for f in done if not _broke(f)]
            if len(out) < len(done):  # the pool broke: a worker died
                broken = [self._running.pop(f)[0] for f in list(self._running)]
                self._replace_pool()
                if len(broken) == 1:
                    out.append((broken[0], _fallback(fallback, broken[0], "worker_died", WORKER_DIED)))
                else:
                    self._suspects.extend(broken[::-1])  # each rerun alone: the one that dies again is the cause
            late = [f for f, (_, t0) in self._running.items() if self._overdue(t0)]
            if late:
                message = TIMED_OUT.format(grace=self.grace, t=self.timeout)
                out += [
                    (item, _fallback(fallback, item, "timeout", message)) for item, _ in map(self._running.pop, late)
                ]
                self._pending.extend(item for item, _ in self._running.values())  # innocent: handed out again
                self._running.clear()
                self._replace_pool()
            self._fill(fn)  # the workers go on while the caller stores what came back
            yield from out

    def _fill(self, fn):
        """Hand out runs up to one per worker (one at a time while suspects of a dead worker are rerun)."""
        queue, limit = (self._suspects, 1) if self._suspects else (self._pending, self.workers)
        while queue and len(self._running) < limit:
            item = queue.pop()
            self._running[self._pool.submit(fn, item)] = (item, time.monotonic())

    def _overdue(self, t0):
        return self.timeout is not None and time.monotonic() - t0 > self.timeout + self.grace

    def _replace_pool(self):
        self._kill()
        self._pool = self._new_pool()

    def _kill(self):
        """End the workers now (they are owned by this process alone) and the pool with them."""
        for p in list((getattr(self._pool, "_processes", None) or {}).values()):
            p.kill()
        self._pool.shutdown(wait=False, cancel_futures=True)

    def close(self):
        """End the workers (a run still going is abandoned) and the pool."""
        self._kill()


#: How long to wait for a Dask scheduler given by address before saying none answers.
SCHEDULER_TIMEOUT = "10s"

#: Messages of the runs a local pool could not finish.
WORKER_DIED = (
    "the worker process running this run died (os._exit, a signal or out of memory) while no other run was "
    "in flight; no result"
)
TIMED_OUT = (
    "the run was still going {grace:g} s after its time limit of {t:g} s (resources.timeout) and its worker was killed"
)


def _broke(future):
    return isinstance(future.exception(), BrokenProcessPool)


def _fallback(fallback, item, status, message):
    if fallback is None:
        raise RuntimeError(f"{status}: {message}")
    return fallback(item, status, message)


def worker_init(parent):
    """In each worker: ignore Ctrl-C (the main process handles it) and exit when ``parent`` is gone."""
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch():
        while True:
            time.sleep(0.5)
            try:
                os.kill(parent, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:  # a process of another user took the pid: ours is gone
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="servoreduce-parent-watch").start()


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
            try:
                self.client = Client(scheduler, timeout=SCHEDULER_TIMEOUT)
            except (OSError, TimeoutError) as exc:
                from reduction.errors import SpecError

                raise SpecError(f"--scheduler {scheduler}: no Dask scheduler answers there ({exc})") from None
        else:
            self._cluster = LocalCluster(
                n_workers=workers or os.cpu_count() or 1,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
            )
            self.client = Client(self._cluster)

    def map_unordered(self, fn, items, fallback=None):
        """Yield ``(item, fn(item))`` as the Dask workers finish them.

        A run whose worker dies is retried by Dask on another worker
        (``allowed_failures``, default 3); after that it is reported through
        ``fallback(item, "worker_died", message)``.
        """
        from dask.distributed import as_completed as dask_as_completed

        items = list(items)
        futures = self.client.map(fn, items, pure=False)
        index = {f.key: k for k, f in enumerate(futures)}
        for fut in dask_as_completed(futures):
            item = items[index[fut.key]]
            try:
                yield item, fut.result()
            except Exception as exc:  # KilledWorker: the run took its workers down every time
                if type(exc).__name__ != "KilledWorker":
                    raise
                yield item, _fallback(fallback, item, "worker_died", f"{WORKER_DIED} ({exc})")

    def close(self):
        """Close the client, and the local cluster if this executor started it."""
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(kind="local", workers=None, scheduler=None, timeout=None):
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
    timeout : float or None
        Per-run time limit (s) the local pool enforces by killing a worker
        when a run ignores its own (see :class:`LocalExecutor`).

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
        return SerialExecutor() if workers == 1 else LocalExecutor(workers, timeout)
    if kind == "dask":
        return DaskExecutor(workers=workers, scheduler=scheduler)
    from reduction.errors import SpecError

    raise SpecError(f"--executor: expected 'local' or 'dask', got {kind!r}")
