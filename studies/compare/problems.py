"""The runs of every study in one table, and the *problems* the profiles count.

A problem is a (study, case, grid point): a study is a dataset in benchopt's
sense, a grid point one combination of its swept axes' values
(:class:`studies.report.load.Axis`; repetitions over noise seeds are the same
point), and in a study of labelled cases each case is a problem of its own
(as the study's verdict takes it).  Variants are matched across studies by
their name (:mod:`studies.report.variants`) without the case label:
``masses -20%: mpc`` of a study of cases is ``mpc`` on the problem
``masses -20%``, the same ``mpc`` as in a study without cases.  A study's
``[report] reference`` variants keep their full name and are shown, never
ranked or counted in a profile, as in its own report.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..report.score import run_scores
from ..report.tables import count
from ..report.values import text
from ..report.variants import without_label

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
    """The problem of each run as text: its case label, then its grid point (``B, limits=0.03``; ``all``).

    Returns
    -------
    pandas.Series
        Index of ``res.runs``.
    """
    runs = res.runs
    label = runs["label"].astype(str)
    parts = [label] if (label != "").any() else []
    for ax in res.axes:
        tick = {text(v): t for v, t in zip(ax.values, ax.ticks)}
        parts.append(ax.name + "=" + runs[ax.key].map(lambda v, tick=tick: tick.get(text(v), text(v))).astype(str))
    if not parts:
        return pd.Series("all", index=runs.index, dtype=object)
    joined = parts[0]
    for p in parts[1:]:
        joined = joined.where(joined == "", joined + ", ").astype(str) + p
    return joined.replace("", "all")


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
    reference = runs["variant"].isin(res.reference)
    variant = [v if ref else without_label(v, lab) for v, lab, ref in zip(runs["variant"], runs["label"], reference)]
    out = pd.DataFrame(
        {
            "study": study.name,
            "variant": variant,
            "strategy": runs["strategy"].astype(str),
            "label": runs["label"].astype(str),
            "status": runs["status"].astype(str),
            "point": point_labels(res),
            "reference": reference,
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
