"""A Dask cluster of batch jobs (Slurm, PBS) in one option: ``servoreduce run --cluster slurm``.

:func:`job_cluster` makes a ``dask_jobqueue`` cluster (an optional extra:
``pip install 'servoreduce[cluster]'``) from the spec's ``[cluster]`` table
(:class:`studies.spec.ClusterSpec`; what it leaves out comes from
dask-jobqueue's configuration file), with the scheduler settings of
:data:`studies.dask_executor.CLUSTER_CONFIG`.  Making it submits nothing:
:class:`~studies.dask_executor.DaskExecutor` asks for ``jobs`` worker jobs
when it starts (``cluster.scale(jobs=...)``), and the jobs end with the
sweep.  ``cluster.job_script()`` is the script each job runs.
"""

from __future__ import annotations

from dynamics.errors import SpecError

#: ``--cluster`` names and the dask-jobqueue class of each.
CLUSTERS = {"slurm": "SLURMCluster", "pbs": "PBSCluster"}
#: Seconds a cluster of batch jobs may have no worker before the sweep ends (jobs may wait in the queue).
JOB_WAIT = 3600.0
#: The extra that installs dask-jobqueue.
EXTRA = "pip install 'servoreduce[cluster]'"


def job_cluster(kind, resources, scheduler_options=None):
    """The dask-jobqueue cluster of ``kind`` with the job ``resources``; no job is submitted yet.

    Parameters
    ----------
    kind : {"slurm", "pbs"}
    resources : ClusterSpec
        The spec's ``[cluster]`` table (fields left None: dask-jobqueue's
        configuration, then its defaults).
    scheduler_options : dict or None
        Of the scheduler this process runs for the jobs (e.g. ``{"host":
        "127.0.0.1"}``); None: dask-jobqueue's (an address the jobs reach).

    Returns
    -------
    dask_jobqueue.JobQueueCluster

    Raises
    ------
    SpecError
        ``kind`` unknown, or dask-jobqueue not installed (naming the extra).
    """
    if kind not in CLUSTERS:
        raise SpecError(f"--cluster: expected one of {sorted(CLUSTERS)}, got {kind!r}")
    try:
        import dask_jobqueue
    except ImportError:
        raise SpecError(f"--cluster {kind}: needs dask-jobqueue, which is not installed; {EXTRA}") from None
    import dask

    from .dask_executor import CLUSTER_CONFIG

    options = {k: v for k, v in job_options(resources).items() if v is not None}
    # one single-threaded worker process per core of a job: a run's time limit needs its worker's main thread
    options["cores"] = resources.cores or dask.config.get(f"jobqueue.{kind}.cores", None) or 1
    with dask.config.set(CLUSTER_CONFIG):
        if scheduler_options:
            options["scheduler_options"] = dict(scheduler_options)
        return getattr(dask_jobqueue, CLUSTERS[kind])(processes=options["cores"], **options)


def job_options(resources):
    """The keyword arguments of a dask-jobqueue cluster for the ``[cluster]`` table (None: not set there)."""
    return {
        "cores": resources.cores,
        "memory": resources.memory,
        "walltime": resources.walltime,
        "queue": resources.queue,
        "account": resources.account,
        "interface": resources.interface,
        "job_extra_directives": list(resources.job_extra) or None,
    }
