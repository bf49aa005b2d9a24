"""The Dask executor: the runs of a study on ``dask.distributed`` workers, every wait bounded.

``dask.distributed`` is imported when a :class:`DaskExecutor` is made, so the
other executors (:mod:`studies.executors`, which re-exports this class) do not
need it.

Nothing here waits without a bound: the loop polls the chunks in flight
(:data:`POLL`), fetches a result with a time limit (a result whose worker died
after it finished is recomputed by Dask, and fetched again later), kills the
worker of a chunk still going ``grace`` seconds past the time limit of its
items and of the chunk queued ahead of it, and ends the sweep when the cluster
has had no worker for ``worker_wait`` seconds (:func:`studies.chunks.give_up`).
"""

from __future__ import annotations

import os
import time
from concurrent.futures import CancelledError
from functools import partial

from .chunks import (
    CLUSTER_LOST,
    TIMED_OUT,
    WORKER_DIED,
    WORKER_WAIT,
    Chunker,
    _fallback,
    give_up,
    run_chunk,
    single_thread_env,
)

#: How long to wait for a Dask scheduler given by address before saying none answers.
SCHEDULER_TIMEOUT = "10s"

#: Seconds between looks at the chunks in flight; seconds to fetch a finished chunk's results.
POLL, FETCH_WAIT = 0.5, 30.0

#: The most tasks (chunks) in flight at once, whatever the number of workers: a sweep of 10^5-10^6 runs goes to
#: the scheduler in waves, a new chunk as one comes back, so the scheduler never holds more than this.
MAX_TASKS = 10_000

#: Scheduler settings of the cluster this executor starts: a task whose worker dies errs at once
#: (:class:`KilledWorker`; the executor reruns its items alone, as the local pool does) rather than
#: being retried on other workers, which it may kill too; each worker holds one task at a time.
CLUSTER_CONFIG = {"distributed.scheduler.allowed-failures": 0, "distributed.scheduler.worker-saturation": 1.0}


class DaskExecutor:
    """Run through ``dask.distributed``: a local cluster, or an existing scheduler.

    Parameters
    ----------
    workers : int or None
        Workers of the local cluster started when no ``scheduler`` is given
        (one thread each, on loopback, with :data:`CLUSTER_CONFIG`).
    scheduler : str or None
        Address of a running scheduler (``tcp://host:8786``).
    timeout : float or None
        Time limit of one item (s): a chunk of ``n`` items still going
        ``timeout * (n + m) + grace`` seconds after it was submitted behind
        chunks of at most ``m`` items has its worker restarted.  None: no limit.
    grace : float
        Seconds added to the time limit of a chunk.
    worker_wait : float or None
        Seconds the cluster may have no worker before the sweep ends
        (None: :data:`studies.chunks.WORKER_WAIT`).
    cluster : dask.distributed.SpecCluster or None
        A cluster to run on instead (e.g. of batch jobs,
        :func:`studies.jobqueue.job_cluster`), scaled to ``workers`` jobs
        here and closed with the executor.
    """

    name = "dask"

    def __init__(self, workers=None, scheduler=None, timeout=None, grace=30.0, worker_wait=None, cluster=None):
        import dask
        from dask.distributed import Client, LocalCluster

        single_thread_env()
        self.timeout, self.grace = timeout, grace
        self.worker_wait = WORKER_WAIT if worker_wait is None else worker_wait
        self.tasks = self.reruns = 0  # chunks handed out, items rerun alone as suspects (so far)
        self.peak = 0  # the most chunks in flight at once (at most MAX_TASKS)
        self.lost = None  # why the cluster has no worker left (then every map gives up at once)
        self._cluster = None
        if cluster is not None:
            self._cluster = cluster
            cluster.scale(jobs=workers or 1)
            self.client = Client(cluster)
        elif scheduler:
            try:
                self.client = Client(scheduler, timeout=SCHEDULER_TIMEOUT)
            except (OSError, TimeoutError) as exc:
                from reduction.errors import SpecError

                raise SpecError(f"--scheduler {scheduler}: no Dask scheduler answers there ({exc})") from None
        else:
            with dask.config.set(CLUSTER_CONFIG):
                self._cluster = LocalCluster(
                    n_workers=workers or os.cpu_count() or 1,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                )
            self.client = Client(self._cluster)

    def map_unordered(self, fn, items, fallback=None):
        """Yield ``(item, fn(item))`` as the Dask workers finish them, handed out in chunks (:class:`Chunker`).

        About two chunks per worker are in flight, at most :data:`MAX_TASKS`
        (waves: a new chunk is submitted as one comes back).  A chunk whose worker
        dies (:class:`KilledWorker`) has its items rerun one at a time with
        nothing else in flight (so no other task shares the dying worker),
        and the one whose worker dies again is reported through
        ``fallback(item, "worker_died", message)``; a single item that
        overruns its time limit as ``timeout``.  A cluster with no worker for
        ``worker_wait`` seconds ends the map: the unfinished items are
        reported as ``worker_died`` (:func:`studies.chunks.give_up`).
        """
        self._fn, self._pending, self._suspects, self._flight = fn, list(items)[::-1], [], {}
        if not self.lost:
            self._await_workers()
        if not self.lost:
            self._chunker = Chunker(max(1, sum(self.client.nthreads().values())))
            self._fill()
        while self._flight and not self.lost:
            out, idle = self._collect(fallback)
            out += self._after_timeouts(fallback)
            if idle:
                self._await_workers()
            if not self.lost:
                self._fill()
            yield from out
        if self.lost:
            yield from give_up(self._unfinished(), fallback, self.lost)

    def _collect(self, fallback):
        """What the chunks that ended within :data:`POLL` s gave, and whether none did."""
        deadline = time.monotonic() + POLL
        while not (done := [f for f in self._flight if f.done()]) and time.monotonic() < deadline:
            time.sleep(0.01)
        out = []
        for fut in done:
            chunk, _, ahead = self._flight[fut]
            try:
                seconds, results = fut.result(timeout=FETCH_WAIT)
            except TimeoutError:  # its worker died since it finished: Dask recomputes it, it stays in flight
                self._flight[fut] = chunk, time.monotonic(), ahead
                continue
            except Exception as exc:  # KilledWorker: its worker died while it ran (CancelledError: cancelled)
                if not isinstance(exc, CancelledError) and type(exc).__name__ != "KilledWorker":
                    raise
                del self._flight[fut]
                out += self._after_death(chunk, exc, fallback)
                continue
            del self._flight[fut]
            self._chunker.observe(seconds, len(chunk))
            out += zip(chunk, results)
        return out, not done

    def _after_death(self, chunk, exc, fallback):
        """A chunk's items become suspects (rerun alone); a single item is ``worker_died``."""
        if len(chunk) > 1:
            self._suspects.extend(chunk[::-1])
            self.reruns += len(chunk)
            return []
        return [(chunk[0], _fallback(fallback, chunk[0], "worker_died", f"{WORKER_DIED} ({exc})"))]

    def _after_timeouts(self, fallback):
        """Restart the workers of overdue chunks: a lone item is a ``timeout``, a chunk's items suspects."""
        if self.timeout is None:
            return []
        now = time.monotonic()
        late = [
            f
            for f, (chunk, t0, ahead) in self._flight.items()
            if now - t0 > self.timeout * (len(chunk) + ahead) + self.grace
        ]
        if not late:
            return []
        keys = {f.key for f in late}
        workers = [w for w, held in self.client.processing().items() if keys & set(held)]
        self.client.cancel(late)
        if workers:
            self.client.restart_workers(workers, timeout=self.worker_wait, raise_for_error=False)
        message = TIMED_OUT.format(grace=self.grace, t=self.timeout)
        out = []
        for chunk, _, _ in map(self._flight.pop, late):
            if len(chunk) == 1:
                out.append((chunk[0], _fallback(fallback, chunk[0], "timeout", message)))
            else:
                self._suspects.extend(chunk[::-1])
                self.reruns += len(chunk)
        return out

    def _await_workers(self):
        """Wait at most ``worker_wait`` s for a worker if there is none; if none comes, ``lost`` says so."""
        try:
            if not self.client.nthreads():
                self.client.wait_for_workers(1, timeout=self.worker_wait)
        except TimeoutError:
            self.lost = CLUSTER_LOST.format(wait=self.worker_wait)
        except OSError as exc:  # the scheduler is gone too (CommClosedError)
            self.lost = f"the Dask scheduler does not answer ({type(exc).__name__}: {exc})"

    def _unfinished(self):
        """The items not delivered yet (in flight, suspects, pending); their tasks are cancelled."""
        items = [item for chunk, _, _ in self._flight.values() for item in chunk]
        items += self._suspects[::-1] + self._pending[::-1]
        if self._flight:
            self.client.cancel(list(self._flight))
        self._flight, self._suspects, self._pending = {}, [], []
        return items

    def _fill(self):
        """Submit chunks up to two per worker in one batch; while there are suspects, one alone when nothing runs."""
        if self._suspects:
            chunks = [] if self._flight else [[self._suspects.pop()]]
        else:
            chunks = []
            limit = min(2 * self._chunker.workers, MAX_TASKS)
            while self._pending and len(self._flight) + len(chunks) < limit:
                n = min(self._chunker.size(len(self._pending)), len(self._pending))
                chunks.append([self._pending.pop() for _ in range(n)])
        if chunks:
            ahead = max((len(c) for c, _, _ in self._flight.values()), default=0)
            ahead = max(ahead, *map(len, chunks))  # a chunk may wait behind one of its batch
            futures = self.client.map(partial(run_chunk, self._fn), chunks, pure=False)
            now = time.monotonic()
            self._flight.update((f, (c, now, ahead)) for f, c in zip(futures, chunks))
            self.tasks += len(chunks)
            self.peak = max(self.peak, len(self._flight))

    def close(self):
        """Close the client, and the local cluster if this executor started it (each within a bound)."""
        self.client.close(timeout=self.worker_wait)
        if self._cluster is not None:
            self._cluster.close(timeout=self.worker_wait)
