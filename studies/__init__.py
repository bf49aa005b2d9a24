"""Study specs, sweeps, runner, metrics, storage, reports and the CLI.

From Python, :func:`load` reads a results folder::

    import studies
    res = studies.load("results/predictive")
    res.runs            # one row per run: parameters, status, metrics, variant (and gap, with a bound)
    res.signals()       # time series, wide: index (run_id, t), columns variant, label, s1, u1, held1, ...
"""


def load(root):
    """A results folder written by ``servoreduce run`` as DataFrames.

    Parameters
    ----------
    root : path-like
        The folder (``runs.parquet``, ``manifest.json``, optionally
        ``timeseries.parquet`` and ``bound.parquet``).

    Returns
    -------
    studies.report.load.StudyResults
        ``runs`` (with ``variant``; ``bound_ise`` and ``gap`` where a bound
        is stored), ``ok`` (the ok runs), ``variants``, ``axes``,
        ``manifest``, ``timeseries(run_ids)`` (tidy: run_id, t, signal,
        value) and ``signals(run_ids)`` (wide).
    """
    from .report.load import load_results

    return load_results(root)
