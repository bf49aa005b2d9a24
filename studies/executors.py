"""Executors: how the runs of a study are computed.

Each executor maps a function over items and yields ``(item, result)`` as
results complete, so the caller can persist each run at once:
:class:`SerialExecutor` (this process), :class:`LocalExecutor` (a local
process pool) and :class:`DaskExecutor` (``dask.distributed``, imported only
when one is made).  :func:`make_executor` picks one by name.

The pool and Dask hand out items in chunks (:func:`run_chunk`), sized by
:class:`Chunker` from the time items took so far: one item at first, then
about :data:`CHUNK_SECONDS` of work, at most :data:`MAX_CHUNK` items, and
small enough that each worker still gets :data:`CHUNKS_PER_WORKER` chunks of
what is left; so the cost of handing out a task stays a small share of
short runs while long runs still go one at a time.

No wait is unbounded: a chunk may take ``timeout`` (the run time limit) per
item plus ``grace`` before its worker is killed, and a pool or cluster that
has had no live worker for ``worker_wait`` seconds (:data:`WORKER_WAIT`) ends
the sweep: what is unfinished is reported through ``fallback`` as
``worker_died`` with the reason (:func:`give_up`), one line is logged, and
the executor's ``lost`` holds the reason (later maps give up at once).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from .chunks import (  # noqa: F401  (re-exported: the executors' shared names)
    CHUNK_SECONDS,
    CHUNKS_PER_WORKER,
    CLUSTER_LOST,
    MAX_CHUNK,
    POOL_LOST,
    THREAD_VARS,
    TIMED_OUT,
    WORKER_DIED,
    WORKER_WAIT,
    Chunker,
    WorkersLost,
    _fallback,
    give_up,
    run_chunk,
    single_thread_env,
)
from .limits import interrupted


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
    Items go out in chunks (:class:`Chunker`), at most one chunk per worker
    at a time, so when a worker dies (``os._exit``, a signal, the OOM
    killer) only the items of those chunks are in doubt: the pool is
    replaced, they are rerun one at a time, and the one that kills its
    worker again is reported through ``fallback`` as ``worker_died``.  A
    chunk still going ``grace`` seconds after ``timeout`` times its items
    (one that does not let the worker's own time limit act) has its worker
    killed; a single item is then reported as ``timeout``, a chunk's items
    are rerun one at a time to find the one that hangs.  Each new pool must
    run a no-op within ``worker_wait`` seconds (twice in a row at most): a
    pool that cannot start or keep workers ends the sweep (:func:`give_up`).
    """

    name = "local"

    def __init__(self, workers, timeout=None, grace=30.0, worker_wait=WORKER_WAIT):
        single_thread_env()
        self.workers = workers
        self.timeout, self.grace, self.worker_wait = timeout, grace, worker_wait
        self.lost = None  # why the pool has no worker left (then every map gives up at once)
        self.tasks = self.reruns = 0  # chunks handed out, items rerun alone as suspects (so far)
        self._ctx = mp.get_context("forkserver")
        self._ctx.set_forkserver_preload(["studies._worker"])
        self._pool = self._new_pool()

    def _new_pool(self):
        return ProcessPoolExecutor(self.workers, mp_context=self._ctx, initializer=worker_init, initargs=(os.getpid(),))

    def map_unordered(self, fn, items, fallback=None):
        """Yield ``(item, fn(item))`` as the workers finish them (``fallback(item, status, message)`` if none can)."""
        self._pending, self._suspects, self._running = list(items)[::-1], [], {}
        self._chunker = Chunker(self.workers)
        while not self.lost and (self._pending or self._suspects or self._running):
            self._fill(fn)
            done, _ = wait(self._running, timeout=0.5, return_when=FIRST_COMPLETED)
            out = []
            for f in done:
                if not _broke(f):
                    chunk, _ = self._running.pop(f)
                    seconds, results = f.result()
                    self._chunker.observe(seconds, len(chunk))
                    out += zip(chunk, results)
            if self._running and any(_broke(f) for f in done):  # the pool broke: a worker died
                out += self._after_death(fallback)
            out += self._after_timeouts(fallback)
            if self.lost:
                yield from out
                break
            self._fill(fn)  # the workers go on while the caller stores what came back
            yield from out
        if self.lost:
            yield from give_up(self._unfinished(), fallback, self.lost)

    def _unfinished(self):
        """The items not delivered yet (in flight, suspects, pending), which are then forgotten."""
        items = [item for chunk, _ in self._running.values() for item in chunk]
        items += self._suspects[::-1] + self._pending[::-1]
        self._running, self._suspects, self._pending = {}, [], []
        return items

    def _after_death(self, fallback):
        """Replace the broken pool; the items that were in flight become suspects (a lone one: ``worker_died``)."""
        broken = [item for chunk, _ in self._running.values() for item in chunk]
        self._running.clear()
        self._replace_pool()
        if len(broken) == 1:
            return [(broken[0], _fallback(fallback, broken[0], "worker_died", WORKER_DIED))]
        self._suspects.extend(broken[::-1])  # each rerun alone: the one that dies again is the cause
        self.reruns += len(broken)
        return []

    def _after_timeouts(self, fallback):
        """Kill the workers if a chunk is overdue: a lone item is a ``timeout``, a chunk's items suspects."""
        late = [f for f, (chunk, t0) in self._running.items() if self._overdue(t0, len(chunk))]
        if not late:
            return []
        message = TIMED_OUT.format(grace=self.grace, t=self.timeout)
        out = []
        for chunk, _ in map(self._running.pop, late):
            if len(chunk) == 1:
                out.append((chunk[0], _fallback(fallback, chunk[0], "timeout", message)))
            else:
                self._suspects.extend(chunk[::-1])
                self.reruns += len(chunk)
        self._pending.extend(item for chunk, _ in self._running.values() for item in chunk[::-1])  # innocent
        self._running.clear()
        self._replace_pool()
        return out

    def _fill(self, fn):
        """Hand out chunks up to one per worker (single items one at a time while suspects are rerun)."""
        queue, limit = (self._suspects, 1) if self._suspects else (self._pending, self.workers)
        while queue and len(self._running) < limit:
            n = 1 if queue is self._suspects else self._chunker.size(len(queue))
            chunk = [queue.pop() for _ in range(min(n, len(queue)))]
            try:
                future = self._pool.submit(run_chunk, fn, chunk)
            except BrokenProcessPool:  # a worker died since the last look: the chunks in flight will show it
                queue.extend(chunk[::-1])
                if not self._running:  # none will: a new pool now
                    self._replace_pool()
                return
            self._running[future] = (chunk, time.monotonic())
            self.tasks += 1

    def _overdue(self, t0, n):
        return self.timeout is not None and time.monotonic() - t0 > self.timeout * n + self.grace

    def _replace_pool(self):
        """A new pool that runs a no-op within ``worker_wait`` s (two tries); if none does, ``lost`` says why."""
        for _ in range(2):
            self._kill()
            self._pool = self._new_pool()
            try:
                self._pool.submit(os.getpid).result(timeout=self.worker_wait)
                return
            except (BrokenProcessPool, TimeoutError) as exc:
                why = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        self.lost = POOL_LOST.format(n=self.workers, wait=self.worker_wait, why=why)

    def _kill(self):
        """End the workers now (they are owned by this process alone) and the pool with them."""
        for p in list((getattr(self._pool, "_processes", None) or {}).values()):
            p.kill()
        self._pool.shutdown(wait=False, cancel_futures=True)

    def close(self):
        """End the workers (a run still going is abandoned) and the pool; after Ctrl-C the fork server too."""
        self._kill()
        if interrupted():
            stop_fork_server()


def stop_fork_server():
    """Kill the fork server of the local pool, if it runs (Ctrl-C: no worker may start after this process ends).

    Workers it forks after their pool is gone (it was still preloading when
    Ctrl-C came, their requests queued) would fail to bootstrap and print a
    traceback.  The next pool starts a new server
    (``multiprocessing.forkserver`` restarts a server it finds dead).
    """
    from multiprocessing import forkserver

    pid = getattr(getattr(forkserver, "_forkserver", None), "_forkserver_pid", None)
    if pid:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def _broke(future):
    return isinstance(future.exception(), BrokenProcessPool)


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


def __getattr__(name):
    """:class:`DaskExecutor` lives in :mod:`studies.dask_executor`, imported only when asked for."""
    if name == "DaskExecutor":
        from .dask_executor import DaskExecutor

        return DaskExecutor
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def make_executor(kind="local", workers=None, scheduler=None, timeout=None, cluster=None, resources=None):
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
        Per-run time limit (s) the pool or cluster enforces by killing a
        worker when a run ignores its own (see :class:`LocalExecutor`).
    cluster : {"slurm", "pbs"} or None
        ``dask`` on a cluster of ``workers`` batch jobs
        (:func:`studies.jobqueue.job_cluster`, with the job ``resources``,
        a :class:`~studies.spec.ClusterSpec`).

    Returns
    -------
    SerialExecutor, LocalExecutor or DaskExecutor

    Raises
    ------
    SpecError
        ``kind`` is neither.
    """
    if cluster is not None:
        from .dask_executor import DaskExecutor
        from .jobqueue import JOB_WAIT, job_cluster
        from .spec import ClusterSpec

        jobs = job_cluster(cluster, resources or ClusterSpec())
        return DaskExecutor(workers=workers or 1, timeout=timeout, worker_wait=JOB_WAIT, cluster=jobs)
    workers = workers or os.cpu_count() or 1
    if kind == "local":
        return SerialExecutor() if workers == 1 else LocalExecutor(workers, timeout)
    if kind == "dask":
        from .dask_executor import DaskExecutor

        return DaskExecutor(workers=workers, scheduler=scheduler, timeout=timeout)
    from reduction.errors import SpecError

    raise SpecError(f"--executor: expected 'local' or 'dask', got {kind!r}")
