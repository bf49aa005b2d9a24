"""Rankings of the variants: per study by its score, and overall by the mean of those ranks.

Ties are named as ties: two values equal within a relative :data:`TIE`
share a rank, and the next rank counts every variant ahead (competition
ranking: 1, 1, 3).  Within a study a variant with failed runs ranks after
every variant whose runs all succeeded (its score covers fewer grid points),
as in the study's own report.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

#: Relative tolerance under which two scores (or two mean ranks) are equal.
TIE = 1e-9


def tied(a, b):
    """Whether ``a`` and ``b`` are equal within a relative :data:`TIE` (``inf`` ties with ``inf``)."""
    if a == b:
        return True
    return math.isfinite(a) and math.isfinite(b) and abs(a - b) <= TIE * max(abs(a), abs(b))


def competition_ranks(keys):
    """Ranks of ``keys`` (lower is better; ties share a rank, the next counts every key ahead).

    Parameters
    ----------
    keys : sequence of (int, float)
        ``(group, value)``: a lower group ranks first whatever the value
        (failed runs: group 1); within a group, lower values first, NaN as
        ``inf``.

    Returns
    -------
    list of int
        1-based ranks, in the order of ``keys``.

    Examples
    --------
    >>> competition_ranks([(0, 2.0), (0, 1.0), (0, 2.0 + 1e-12), (1, 0.5)])
    [2, 1, 2, 4]
    """
    keys = [(g, math.inf if v is None or math.isnan(v) else float(v)) for g, v in keys]

    def ahead(a, b):
        return a[0] < b[0] or (a[0] == b[0] and a[1] < b[1] and not tied(a[1], b[1]))

    return [1 + sum(ahead(other, mine) for other in keys) for mine in keys]


def study_ranking(runs):
    """The ranking of one study's variants by the study's score.

    Parameters
    ----------
    runs : pandas.DataFrame
        Rows of :func:`studies.compare.problems.study_runs` of one study.

    Returns
    -------
    pandas.DataFrame
        One row per variant, ranked first, then the references: ``rank``
        (an int, None for a reference), ``variant``, ``score`` (mean of the
        runs' scores over the variant's ok runs, mm), ``runs``, ``ok``,
        ``failed``, ``points`` (grid points with an ok run).
    """
    rows = []
    for v, g in runs.groupby("variant", sort=False):
        ok = g[g["status"] == "ok"]
        rows.append(
            {
                "variant": v,
                "score": float(ok["score"].mean()) if len(ok) else np.nan,
                "runs": len(g),
                "ok": len(ok),
                "failed": len(g) - len(ok),
                "points": ok["point"].nunique(),
                "reference": bool(g["reference"].iloc[0]),
            }
        )
    table = pd.DataFrame(rows)
    ranked = ~table["reference"]
    keys = [(int(f > 0), s) for f, s in zip(table.loc[ranked, "failed"], table.loc[ranked, "score"])]
    table["rank"] = None
    table.loc[ranked, "rank"] = competition_ranks(keys)
    table["_order"] = [r if r is not None else math.inf for r in table["rank"]]
    table = table.sort_values("_order", kind="stable").drop(columns="_order")
    return table[["rank", "variant", "score", "runs", "ok", "failed", "points", "reference"]].reset_index(drop=True)


def overall_ranking(rankings, ratios):
    """The variants over all studies, by their mean rank over the studies that run them.

    Parameters
    ----------
    rankings : dict
        ``{study: study_ranking(...)}``.
    ratios : pandas.DataFrame
        The score's performance ratios (:func:`studies.compare.profiles.performance_ratios`),
        problems by variants.

    Returns
    -------
    pandas.DataFrame
        One row per ranked variant, in rank order: ``rank`` (ties share it),
        ``variant``, ``mean rank``, ``studies`` (how many run it), ``wins``
        (studies it ranks 1st in, ties included), ``best on`` (fraction of
        all problems it is best on, ``rho(1)``), ``solved`` (fraction of all
        problems with an ok run) and one column per study: its rank there
        (None where the study does not run it).
    """
    per = {}
    for study, table in rankings.items():
        for rank, v in zip(table["rank"], table["variant"]):
            if rank is not None:
                per.setdefault(v, {})[study] = int(rank)
    r = ratios.reindex(columns=list(per)).to_numpy(dtype=float)  # (n_p, n_v)
    n_p = max(len(ratios), 1)
    rows = []
    for k, (v, ranks) in enumerate(per.items()):
        row = {"variant": v, "mean rank": float(np.mean(list(ranks.values()))), "studies": len(ranks)}
        row["wins"] = sum(x == 1 for x in ranks.values())
        row["best on"] = float((r[:, k] == 1.0).sum() / n_p) if len(ratios) else np.nan
        row["solved"] = float(np.isfinite(r[:, k]).sum() / n_p) if len(ratios) else np.nan
        row.update({s: ranks.get(s) for s in rankings})
        rows.append(row)
    table = pd.DataFrame(rows)
    if table.empty:
        return table
    table.insert(0, "rank", competition_ranks([(0, m) for m in table["mean rank"]]))
    return table.sort_values(["rank", "studies"], ascending=[True, False], kind="stable").reset_index(drop=True)
