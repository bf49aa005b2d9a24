"""The runs of every study in one table, and the *problems* the profiles count.

A problem is a (study, grid point) pair: a study is a dataset in benchopt's
sense, a grid point one combination of its swept axes' values
(:class:`studies.report.load.Axis`; repetitions over noise seeds are the same
point).  Variants are matched across studies by their name
(:mod:`studies.report.variants`: ``qp[backend=clarabel]``, ``C: seed``).
A study's ``[report] reference`` variants are shown, never ranked or counted
in a profile, as in its own report.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..report.score import run_scores
from ..report.tables import count
from ..report.values import text

#: (runs.parquet column, explorer header, scale) of the whole-run metrics the explorer shows where present.
RUN_METRICS = (
    ("norm_rms_late", "‖s‖ RMS (mm)", 1e3),
    ("norm_max_late", "‖s‖ max (mm)", 1e3),
    ("ise", "ISE (mm^2 s)", 1e6),
    ("u_tv", "torque variation (N m)", 1.0),
    ("wall_time", "wall time (s)", 1.0),
)
#: Columns of :func:`study_runs` before the metrics and axes.
KEYS = ("study", "variant", "strategy", "label", "status", "point", "reference", "run_id")


def point_labels(res):
    """The grid point of each run as text (``limits=0.03, trajectory.speed=2``; ``all`` if nothing is swept).

    Returns
    -------
    pandas.Series
        Index of ``res.runs``.
    """
    runs = res.runs
    if not res.axes:
        return pd.Series("all", index=runs.index, dtype=object)
    parts = []
    for ax in res.axes:
        tick = {text(v): t for v, t in zip(ax.values, ax.ticks)}
        parts.append(ax.name + "=" + runs[ax.key].map(lambda v, tick=tick: tick.get(text(v), text(v))).astype(str))
    label = parts[0]
    for p in parts[1:]:
        label = label + ", " + p
    return label


def study_runs(study):
    """One row per run of a :class:`~studies.compare.load.Study`, as the comparison and its explorer use it.

    Returns
    -------
    pandas.DataFrame
        Columns :data:`KEYS`; ``score`` (mm: the study's score of the run,
        :func:`studies.report.score.run_scores`), ``gap`` (ISE over the
        offline optimum's at the point; NaN without a bound) and
        ``bounded`` (the point has a bound); the :data:`RUN_METRICS` present
        (scaled, named by their header); the swept axes' columns as stored.
    """
    res = study.res
    runs = res.runs
    n_s = count(runs, r"s(\d+)_rms")
    out = pd.DataFrame(
        {
            "study": study.name,
            "variant": runs["variant"].astype(str),
            "strategy": runs["strategy"].astype(str),
            "label": runs["label"].astype(str),
            "status": runs["status"].astype(str),
            "point": point_labels(res),
            "reference": runs["variant"].isin(res.reference),
            "run_id": runs["run_id"].astype(str),
            "score": run_scores(runs, res.score, n_s).astype(float) if n_s else np.nan,
            "gap": runs["gap"].astype(float) if "gap" in runs else np.nan,
            "bounded": runs["bound_ise"].notna() if "bound_ise" in runs else False,
        },
        index=runs.index,
    )
    for col, header, scale in RUN_METRICS:
        if col in runs:
            out[header] = runs[col].astype(float) * scale
    for ax in res.axes:
        for c in ax.columns:
            out[c] = runs[c]
    return out.reset_index(drop=True)


def problem_values(runs, value="score"):
    """The problems' table: the mean of ``value`` over each variant's ok runs at each (study, grid point).

    Parameters
    ----------
    runs : pandas.DataFrame
        Rows of :func:`study_runs` (several studies).
    value : str
        ``score`` or ``gap``.  For ``gap`` only the points with a bound are
        problems.

    Returns
    -------
    pandas.DataFrame
        Index ``(study, point)``, one column per ranked variant (reference
        variants left out), in order of first appearance; NaN where the
        variant has no ok run at the problem (it failed, or the study does
        not run it): a problem it did not solve.
    """
    ranked = runs[~runs["reference"].astype(bool)]
    if value == "gap":
        ranked = ranked[ranked["bounded"].astype(bool)]
    variants = list(dict.fromkeys(ranked["variant"]))
    problems = list(dict.fromkeys(zip(ranked["study"], ranked["point"])))
    index = pd.MultiIndex.from_arrays([[p[0] for p in problems], [p[1] for p in problems]], names=["study", "point"])
    ok = ranked[ranked["status"] == "ok"]
    means = ok.groupby(["study", "point", "variant"], sort=False)[value].mean()
    if means.empty:
        return pd.DataFrame(np.nan, index=index, columns=variants)
    return means.unstack("variant").reindex(index=index, columns=variants)
