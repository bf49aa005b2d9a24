"""What the executors share: chunks of items and their sizes, and what a sweep records when no worker is left.

:class:`Chunker` sizes the chunks that :func:`run_chunk` computes in a
worker; :func:`give_up` reports the unfinished items of a pool or cluster
that has had no live worker for :data:`WORKER_WAIT` seconds.
"""

from __future__ import annotations

import logging
import os
import time

logger = logging.getLogger("studies.executors")

#: Thread variables set to 1 so that workers do not oversubscribe the cores.
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def single_thread_env():
    """Make BLAS single-threaded in processes started from now on."""
    for var in THREAD_VARS:
        os.environ.setdefault(var, "1")


#: Seconds a pool or cluster may have no live worker before the sweep ends.
WORKER_WAIT = 60.0

#: Work a chunk of items aims at (s), the most items in one, the chunks each worker gets of what is left.
CHUNK_SECONDS, MAX_CHUNK, CHUNKS_PER_WORKER = 1.0, 16, 4


def run_chunk(fn, items):
    """In a worker: ``fn`` over ``items``; returns ``(seconds taken, [fn(item) for item in items])``."""
    t0 = time.perf_counter()
    results = [fn(item) for item in items]
    return time.perf_counter() - t0, results


class Chunker:
    """How many items the next chunk holds, from the time the items took so far.

    Parameters
    ----------
    workers : int
        Workers the items are shared among.
    """

    def __init__(self, workers):
        self.workers, self.seconds, self.items = max(1, workers), 0.0, 0

    def observe(self, seconds, items):
        """A chunk of ``items`` items took ``seconds`` in its worker."""
        self.seconds += seconds
        self.items += items

    def size(self, remaining):
        """Items of the next chunk when ``remaining`` are left (1 until a chunk has come back)."""
        if not self.items:
            return 1
        per_item = self.seconds / self.items
        by_time = int(CHUNK_SECONDS / per_item) if per_item > 0 else MAX_CHUNK
        by_share = -(-remaining // (self.workers * CHUNKS_PER_WORKER))
        return max(1, min(MAX_CHUNK, by_time, by_share))


#: Messages of the runs a local pool or a Dask cluster could not finish.
WORKER_DIED = (
    "the worker process running this run died (os._exit, a signal or out of memory) while no other run was "
    "in flight; no result"
)
TIMED_OUT = (
    "the run was still going {grace:g} s after its time limit of {t:g} s (resources.timeout) and its worker was killed"
)

#: Why a sweep ends before its runs: no worker is left (:func:`give_up`).
POOL_LOST = (
    "the local pool cannot start or keep workers: a new pool of {n} ran nothing within {wait:g} s, twice ({why})"
)
CLUSTER_LOST = "the Dask cluster has lost all its workers: none came back within {wait:g} s"


class WorkersLost(ConnectionError):
    """A pool or cluster has no worker left, and the caller has no ``fallback`` to record what is unfinished."""


def give_up(items, fallback, reason):
    """Report each of ``items`` through ``fallback`` as ``worker_died`` because of ``reason``, in one log line.

    Parameters
    ----------
    items : list
        What was not finished.
    fallback : callable or None
        ``fallback(item, status, message)``; None: raise instead.
    reason : str
        Why no worker is left.

    Returns
    -------
    list of (item, result)

    Raises
    ------
    WorkersLost
        ``fallback`` is None.
    """
    if fallback is None:
        raise WorkersLost(reason)
    logger.error(f"{reason}; the sweep ends, {len(items)} unfinished runs are recorded as worker_died")
    message = f"{reason}; the run did not finish"
    return [(item, fallback(item, "worker_died", message)) for item in items]


def _fallback(fallback, item, status, message):
    if fallback is None:
        raise RuntimeError(f"{status}: {message}")
    return fallback(item, status, message)
