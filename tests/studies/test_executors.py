"""Chunked executors: short items go out several to a task, yet a worker's death or a hang is pinned on one item."""

import logging
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

from studies.executors import MAX_CHUNK, Chunker, DaskExecutor, LocalExecutor, WorkersLost


def _work(item):
    """``("ok", i)``: i * i after 20 ms; ``("kill", i)``: its worker dies; ``("hang", i)``: never returns;
    ``("doom PATH", i)``: it creates PATH and its worker dies, and so does every worker that starts after it
    (:func:`_die_if_doomed`)."""
    kind, i = item
    if kind.startswith("doom "):
        Path(kind.removeprefix("doom ")).touch()
    if kind == "kill" or kind.startswith("doom "):
        os._exit(3)
    if kind == "hang":
        time.sleep(1000)
    time.sleep(0.02)
    return i * i


def _items(n, odd=None, at=None):
    return [(odd if k == at else "ok", k) for k in range(n)]


def _collect(executor, items, after=None):
    """``{item: result or status}``, each item delivered exactly once (``after(out)`` called after each)."""
    out = {}
    for item, result in executor.map_unordered(_work, items, fallback=lambda item, status, message: status):
        assert item not in out, f"{item} delivered twice"
        out[item] = result
        if after is not None:
            after(out)
    return out


def _die_if_doomed(path):
    """A worker's start: it dies at once if ``path`` exists (a doom item has run)."""
    if os.path.exists(path):
        os._exit(4)


@pytest.fixture
def doom(tmp_path):
    """The path a doom item creates, after which no worker can start."""
    return tmp_path / "doom"


def _ended_for_good(out, items, doom_at):
    """The finished items kept with their results, every other one ``worker_died``, none after the doom ran."""
    assert set(out) == set(items)
    assert all(out[item] in (item[1] ** 2, "worker_died") for item in items)
    assert out[items[doom_at]] == "worker_died"
    assert all(out[item] == "worker_died" for item in items[doom_at + 2 * MAX_CHUNK + 1 :])  # never handed out
    return sum(out[item] != "worker_died" for item in items)


def test_chunk_sizes_grow_from_one_item_to_about_a_second_of_work():
    chunker = Chunker(2)
    assert chunker.size(1000) == 1  # nothing measured yet
    chunker.observe(0.5, 10)  # 50 ms an item
    assert chunker.size(1000) == MAX_CHUNK and chunker.size(24) == 3  # each worker still gets 4 chunks
    chunker.observe(30.0, 10)  # now about 1.5 s an item: one at a time
    assert chunker.size(1000) == 1


@pytest.fixture(scope="module")
def pool():
    executor = LocalExecutor(2)
    assert _collect(executor, _items(2)) == {("ok", 0): 0, ("ok", 1): 1}  # the fork server is up
    yield executor
    executor.close()


def test_a_chunked_pool_delivers_every_result_and_pins_a_worker_death_on_its_item(pool):
    items = _items(80, "kill", at=41)
    pool.tasks = pool.reruns = 0
    out = _collect(pool, items)
    assert out == {item: ("worker_died" if item[0] == "kill" else item[1] ** 2) for item in items}
    assert pool.tasks - pool.reruns < 40  # first runs: several items a task (each rerun is a task of one)
    assert pool.reruns > 1  # the dead worker's chunk (and the other in flight) were in doubt, rerun one by one


def test_a_pool_whose_idle_workers_died_is_replaced_before_it_is_given_work(pool):
    for process in list(pool._pool._processes.values()):
        process.kill()  # the OOM killer, between two sweeps
    deadline = time.monotonic() + 60
    while not pool._pool._broken and time.monotonic() < deadline:
        time.sleep(0.05)
    assert pool._pool._broken  # submitting to it raises BrokenProcessPool
    assert _collect(pool, _items(10)) == {item: item[1] ** 2 for item in _items(10)}


def test_a_chunk_that_hangs_is_killed_and_its_items_rerun_to_find_the_one(pool):
    pool.timeout, pool.grace = 1.0, 2.0  # an item alone is killed after 3 s, a chunk of n after n + 2 s
    try:
        items = _items(60, "hang", at=33)
        pool.tasks = pool.reruns = 0
        t0 = time.monotonic()
        out = _collect(pool, items)
    finally:
        pool.timeout, pool.grace = None, 30.0
    assert out == {item: ("timeout" if item[0] == "hang" else item[1] ** 2) for item in items}
    assert pool.tasks - pool.reruns < 40 and pool.reruns > 1  # it hung inside a chunk of several
    assert time.monotonic() - t0 < 60


def test_dask_chunks_deliver_every_result_and_pin_a_worker_death_on_its_item():
    executor = DaskExecutor(workers=2)
    try:
        items = _items(80, "kill", at=41)
        out = _collect(executor, items)
    finally:
        executor.close()
    assert out == {item: ("worker_died" if item[0] == "kill" else item[1] ** 2) for item in items}
    assert executor.tasks - executor.reruns < 40  # first runs: chunks (each rerun is a task of one)


class DoomedPool(LocalExecutor):
    """A local pool whose workers die at start once a doom item has run (a pool that cannot keep workers)."""

    def __init__(self, doom, workers, **kwargs):
        self.doom = str(doom)
        super().__init__(workers, **kwargs)

    def _new_pool(self):
        return ProcessPoolExecutor(
            self.workers, mp_context=self._ctx, initializer=_die_if_doomed, initargs=(self.doom,)
        )


def test_a_pool_that_cannot_start_workers_ends_the_sweep_with_the_unfinished_recorded(doom, caplog):
    executor = DoomedPool(doom, 2, worker_wait=10.0)
    items = _items(80, f"doom {doom}", at=41)
    t0 = time.monotonic()
    try:
        with caplog.at_level(logging.ERROR, logger="studies.executors"):
            out = _collect(executor, items)
        with pytest.raises(WorkersLost, match="cannot start or keep workers"):  # no fallback: nothing to record with
            list(executor.map_unordered(_work, _items(2)))
    finally:
        executor.close()
    assert time.monotonic() - t0 < 60
    assert _ended_for_good(out, items, 41) >= 41 - 2 * MAX_CHUNK  # those before the doom's chunk and the one beside
    assert executor.lost.startswith("the local pool cannot start or keep workers")
    [line] = [r.getMessage() for r in caplog.records if "the sweep ends" in r.getMessage()][:1]
    assert "unfinished runs are recorded as worker_died" in line


def test_a_dask_cluster_that_loses_every_worker_for_good_ends_the_sweep(doom, caplog, tmp_path):
    import dask
    from dask.distributed import LocalCluster

    from studies.dask_executor import CLUSTER_CONFIG

    preload = tmp_path / "die_if_doomed.py"  # imported by each worker as it starts, before it joins the scheduler
    preload.write_text(f"import os\nif os.path.exists({str(doom)!r}):\n    os._exit(4)\n")
    items = _items(80)
    with dask.config.set(CLUSTER_CONFIG):
        cluster = LocalCluster(
            n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None, preload=[str(preload)]
        )
    t0 = time.monotonic()
    try:
        executor = DaskExecutor(scheduler=cluster.scheduler_address, worker_wait=5.0)
        try:
            with caplog.at_level(logging.ERROR, logger="studies.executors"):
                out = _collect(executor, items, after=lambda out: len(out) == 20 and _kill_every_worker(executor, doom))
        finally:
            executor.close()
    finally:
        cluster.close(timeout=30)
    assert time.monotonic() - t0 < 120
    assert set(out) == set(items) and all(out[item] in (item[1] ** 2, "worker_died") for item in items)
    assert sum(out[item] == "worker_died" for item in items) >= 80 - 20 - 4 * MAX_CHUNK  # at most 4 chunks in flight
    assert executor.lost.startswith("the Dask cluster has lost all its workers")
    assert sum("the sweep ends" in r.getMessage() for r in caplog.records) == 1


def _kill_every_worker(executor, doom):
    """Every worker of the cluster dies, and none that its nanny starts again lives."""
    doom.touch()
    executor.client.run(_exit_soon)


def _exit_soon():
    """In a worker: end its process 0.1 s from now (after answering ``Client.run``)."""
    import threading

    threading.Timer(0.1, os._exit, (1,)).start()


def test_a_dask_chunk_past_its_time_limit_has_its_worker_restarted_and_the_hanging_item_found():
    executor = DaskExecutor(workers=2, timeout=1.0, grace=1.0)
    try:
        items = _items(30, "hang", at=17)
        t0 = time.monotonic()
        out = _collect(executor, items)
    finally:
        executor.close()
    assert out == {item: ("timeout" if item[0] == "hang" else item[1] ** 2) for item in items}
    assert executor.reruns > 1  # it hung inside a chunk of several
    assert time.monotonic() - t0 < 120


def test_dask_submits_in_waves_never_more_than_max_tasks_at_once(monkeypatch):
    import studies.dask_executor as dask_executor

    monkeypatch.setattr(dask_executor, "MAX_TASKS", 3)  # 2 workers would take 4 chunks at once
    executor = DaskExecutor(workers=2)
    try:
        items = _items(60)
        out = _collect(executor, items)
    finally:
        executor.close()
    assert out == {item: item[1] ** 2 for item in items}
    assert executor.peak == 3 and executor.tasks > 3  # the bound was reached, the rest went out in waves
