"""The report's numbers: metric columns, the comparison table, failed runs and what they leave out."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .load import PARAMETER_FIELDS
from .score import SCORE, rank_key, run_scores, score_value
from .values import clean, sort_key, tie_values, ties_first


@dataclass(frozen=True)
class Metric:
    """A per-run metric family of ``runs.parquet`` as the report shows it.

    ``template`` has ``{j}`` for the servo row or actuator (1-based).
    Values are multiplied by ``scale`` into ``unit``; lower is better for
    every metric shown.  ``aggs`` are the aggregates over the sweep:
    ``mean`` and, for the maxima, ``worst`` (the largest value).
    """

    template: str
    title: str
    unit: str
    scale: float
    kind: str  # "tracking" or "utilisation"
    aggs: tuple = ("mean",)
    log: bool = False

    def column(self, j):
        return self.template.format(j=j)


METRICS = (
    Metric("s{j}_rms", "s{j} RMS", "mm", 1e3, "tracking", ("mean",), True),
    Metric("s{j}_max_late", "s{j} max", "mm", 1e3, "tracking", ("mean", "worst"), True),
    Metric("u{j}_saturated_fraction", "u{j} time at limit", "%", 100.0, "utilisation"),
    Metric("u{j}_mean_utilisation", "u{j} mean |u|/U", "%", 100.0, "utilisation"),
    Metric("u{j}_clipped", "u{j} clipped", "N m s", 1.0, "utilisation"),
)


@dataclass(frozen=True)
class TableColumn:
    """One value column of the comparison table."""

    metric: Metric
    j: int
    agg: str

    @property
    def source(self):
        """The ``runs.parquet`` column it aggregates."""
        return self.metric.column(self.j)

    @property
    def header(self):
        base = f"{self.metric.title.format(j=self.j)} ({self.metric.unit})"
        return base if self.metric.aggs == ("mean",) else f"{base} {self.agg}"

    @property
    def label(self):
        """``title (unit)`` without the aggregate."""
        return f"{self.metric.title.format(j=self.j)} ({self.metric.unit})"

    @property
    def kind(self):
        return self.metric.kind


def count(runs, pattern):
    """The largest ``j`` among the columns matching ``pattern`` (one group: j); 0 if none."""
    js = [int(m.group(1)) for c in runs.columns if (m := re.fullmatch(pattern, c))]
    return max(js, default=0)


def table_columns(runs):
    """The metric columns of the comparison table for the rows/actuators present."""
    n_s, n_u = count(runs, r"s(\d+)_rms"), count(runs, r"u(\d+)_peak")
    cols = []
    for m in METRICS:
        for j in range(1, (n_s if m.template.startswith("s") else n_u) + 1):
            if m.column(j) in runs:
                cols.extend(TableColumn(m, j, agg) for agg in m.aggs)
    return cols


def metric_columns(runs):
    """Every table metric once (its first aggregate): what figures and the list of runs show."""
    seen, out = set(), []
    for c in table_columns(runs):
        if c.source not in seen:
            seen.add(c.source)
            out.append(c)
    return out


def comparison_table(res):
    """Per-variant aggregates over the sweep, with a ranking.

    Only ok runs enter the aggregates.  Each metric column is the mean over
    the variant's ok runs of ``scale * runs.parquet[column]`` (``worst``: the
    maximum).  The :data:`SCORE` column is the study's score
    (:mod:`studies.report.score`, ``res.score``).  ``rank`` orders by score as
    displayed (3 significant digits; ``priority``: then the later rows),
    lowest first, except that a variant with
    failed runs ranks after every variant whose runs all succeeded (its
    aggregates cover fewer grid points).  Reference variants get no rank.

    Ties: variants whose keys are equal (their scores equal as shown) tie
    and get the same rank number, the next one counting every variant ahead
    (competition ranking: 1, 1, 3); none of them is ranked above the other.

    Parameters
    ----------
    res : StudyResults

    Returns
    -------
    pandas.DataFrame
        Index: variant (in rank order); columns ``rank``, ``runs``,
        ``ok``, ``failed``, :data:`SCORE`, one per :func:`table_columns`
        (named by its header).
    """
    runs = res.runs
    cols = table_columns(runs)
    n_s = count(runs, r"s(\d+)_rms")
    ok = res.ok
    rows = []
    for v in res.variants:
        all_v = runs[runs["variant"] == v]
        ok_v = ok[ok["variant"] == v]
        row = {"variant": v, "runs": len(all_v), "ok": len(ok_v), "failed": len(all_v) - len(ok_v)}
        row[SCORE] = score_value(ok_v, res.score, n_s)
        for c in cols:
            vals = ok_v[c.source].astype(float) * c.metric.scale
            row[c.header] = (vals.max() if c.agg == "worst" else vals.mean()) if vals.notna().any() else np.nan
        rows.append(row)
    table = pd.DataFrame(rows).set_index("variant")
    rms = [c.header for c in cols if c.metric.template == "s{j}_rms"]
    ref = table.index.isin(res.reference)
    tied = table[[SCORE, *rms]].apply(tie_values)  # shown values, values within REL_TIE made equal
    keys = [(f > 0, *rank_key(r, res.score, n_s, rms)) for (_, r), f in zip(tied.iterrows(), table["failed"])]
    ranked = [k for k, r in zip(keys, ref) if not r]
    table.insert(0, "rank", [np.nan if r else 1 + sum(k < mine for k in ranked) for mine, r in zip(keys, ref)])
    return table.sort_values("rank", kind="stable", na_position="last")  # references after the ranked


def metric_ranks(table, columns):
    """The rank of each ranked variant on each metric column (1 = lowest as shown).

    Values equal as shown tie and share a rank number, the next one counting
    every variant ahead (1, 1, 3), as :func:`comparison_table` ranks.

    Parameters
    ----------
    table : pandas.DataFrame
        :func:`comparison_table`'s result.
    columns : list of str
        Headers of the columns to rank.

    Returns
    -------
    pandas.DataFrame
        Index: the ranked variants (references left out), in the table's
        order; one integer column per header (missing values rank last).
    """
    ranked = table[table["rank"].notna()]
    out = pd.DataFrame(index=ranked.index)
    for c in columns:
        shown = tie_values(ranked[c])
        out[c] = [1 + int((shown < x).sum()) for x in shown]
    return out


def repetition_spread(res, table, columns):
    """The repetition spread of each mean column: sd over the seeds at a grid point, mean over the points.

    Parameters
    ----------
    res : StudyResults
        With ``res.repeat_key`` (None: nothing repeated, the result is None).
    table : pandas.DataFrame
        :func:`comparison_table`'s result (its index and score).
    columns : list of TableColumn

    Returns
    -------
    pandas.DataFrame or None
        Index as ``table``; :data:`SCORE` and each ``mean`` column's header
        (same unit as the table); NaN where no grid point has two ok runs.
    """
    if not res.repeat_key:
        return None
    ok = res.ok.copy()
    n_s = count(res.runs, r"s(\d+)_rms")
    ok["_score"] = run_scores(ok, res.score, n_s) if n_s else np.nan
    sources = {SCORE: ("_score", 1.0)} | {c.header: (c.source, c.metric.scale) for c in columns if c.agg == "mean"}
    out = pd.DataFrame(index=table.index, columns=list(sources), dtype=float)
    for header, (src, scale) in sources.items():
        out[header] = seed_spread(ok, ok[src].astype(float) * scale, res.repeat_key).reindex(out.index)
    return out


def seed_spread(runs, values, repeat_key):
    """Per variant: the sd of ``values`` over the repetitions (``repeat_key``) at a grid point, mean over the points.

    Parameters
    ----------
    runs : pandas.DataFrame
        Rows of ``runs.parquet`` with ``variant`` (the points: :func:`point_columns`).
    values : pandas.Series
        One value per row of ``runs``.
    repeat_key : str
        The column the runs are repeated over (``measurement.seed``).

    Returns
    -------
    pandas.Series
        Index variant; NaN where no grid point has two values.
    """
    point = [c for c in point_columns(runs) if c not in (repeat_key, "variant")]
    keys = pd.Series("", index=runs.index)
    for k, c in enumerate(point):  # column by column ("a|b|c"): a row-wise join takes minutes at 10^5 runs
        keys = keys + ("|" if k else "") + runs[c].map(str).astype(str)
    return values.groupby([runs["variant"], keys]).std(ddof=1).groupby(level=0).mean()


def point_columns(runs):
    """The parameter columns that place a run: its grid point and variant (everything but metrics and ids)."""
    return [c for c in runs.columns if c.split(".")[0] in PARAMETER_FIELDS or c in ("variant", "label")]


def best_cells(table, columns):
    """``{column: set of variants}`` holding the lowest value as displayed.

    Only variants whose runs all succeeded compete (the aggregates of one
    with failed runs cover fewer grid points), unless every variant has
    failed runs.  A column where every value is the same marks nothing.
    """
    table = table[table["rank"].notna()]  # a reference is shown, never marked best
    complete = table[table["failed"] == 0]
    if not complete.empty:
        table = complete
    best = {}
    for c in columns:
        vals = table[c].dropna()
        if vals.empty or vals.nunique() == 1 and len(table) > 1 and table[c].notna().all():
            best[c] = set()  # all equal: nothing to single out
            continue
        best[c] = set(ties_first(table[c]))
    return best


def sorted_runs(res, runs):
    """``runs`` in report order: by variant, then by the swept axes' values."""
    order = {v: i for i, v in enumerate(res.variants)}
    keys = ["_o", *[a.key for a in res.axes]]
    return runs.assign(_o=runs["variant"].map(order)).sort_values(keys, kind="stable", key=sort_key)


def failed_runs(res):
    """Rows of the runs whose status is not ``ok``: id, variant, axis values, status, message."""
    bad = sorted_runs(res, res.runs[res.runs["status"] != "ok"])
    cols = ["run_id", "variant", *[a.columns[0] for a in res.axes], "status", "steps", "message"]
    cols = [c for c in cols if c in bad]
    return bad[cols].reset_index(drop=True)


def grid_point(res, row):
    """``axis=value`` text of a run's grid point."""
    return ", ".join(f"{a.name}={a.ticks[a.values.index(clean(row[a.key]))]}" for a in res.axes)


def missing_notes(res):
    """What the failed runs leave out, one sentence per variant."""
    notes = []
    bad = res.runs[res.runs["status"] != "ok"]
    if res.axes:
        bad = bad.sort_values([a.key for a in res.axes], kind="stable", key=sort_key)
    for v in res.variants:
        b = bad[bad["variant"] == v]
        if b.empty:
            continue
        n = int((res.runs["variant"] == v).sum())
        where = "; ".join(grid_point(res, r) for _, r in b.iterrows()) if res.axes else ""
        text = f"{v}: {len(b)} of {n} runs failed, so its aggregates cover {n - len(b)} run(s)"
        if where:
            text += f" and miss the grid points {where}"
        if n == len(b):
            text = f"{v}: all {n} runs failed; it has no aggregates and appears in no metric figure"
        notes.append(text + ".")
    return notes
