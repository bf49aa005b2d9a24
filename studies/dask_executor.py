"""Dask distributed executor: a local cluster, or an existing scheduler."""

from __future__ import annotations

import os

from .executors import single_thread_env


class DaskExecutor:
    """Run through ``dask.distributed``.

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
                n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                host="127.0.0.1", dashboard_address=None,
            )
            self.client = Client(self._cluster)

    def map_unordered(self, fn, items):
        from dask.distributed import as_completed

        items = list(items)
        futures = self.client.map(fn, items, pure=False)
        index = {f.key: k for k, f in enumerate(futures)}
        for fut in as_completed(futures):
            yield items[index[fut.key]], fut.result()

    def close(self):
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()
