"""Chunked executors: short items go out several to a task, yet a worker's death or a hang is pinned on one item."""

import os
import time

import pytest

from studies.executors import MAX_CHUNK, Chunker, DaskExecutor, LocalExecutor


def _work(item):
    """``("ok", i)``: i * i after 20 ms; ``("kill", i)``: its worker dies; ``("hang", i)``: never returns."""
    kind, i = item
    if kind == "kill":
        os._exit(3)
    if kind == "hang":
        time.sleep(1000)
    time.sleep(0.02)
    return i * i


def _items(n, odd=None, at=None):
    return [(odd if k == at else "ok", k) for k in range(n)]


def _collect(executor, items):
    """``{item: result or status}``, each item delivered exactly once."""
    out = {}
    for item, result in executor.map_unordered(_work, items, fallback=lambda item, status, message: status):
        assert item not in out, f"{item} delivered twice"
        out[item] = result
    return out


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
    assert pool.tasks < 40  # several items a task
    assert pool.reruns > 1  # the dead worker's chunk (and the other in flight) were in doubt, rerun one by one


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
    assert pool.tasks < 40 and pool.reruns > 1  # it hung inside a chunk of several
    assert time.monotonic() - t0 < 60


def test_dask_chunks_deliver_every_result_and_pin_a_worker_death_on_its_item():
    executor = DaskExecutor(workers=2)
    try:
        items = _items(80, "kill", at=41)
        out = _collect(executor, items)
    finally:
        executor.close()
    assert out == {item: ("worker_died" if item[0] == "kill" else item[1] ** 2) for item in items}
    assert executor.tasks < 50  # chunks, and the killer's chunk again one item a task
