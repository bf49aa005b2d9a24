"""Comparison reports of a stored study: ``report.html`` and ``report.md``.

Everything here reads the results folder alone (``runs.parquet``,
``timeseries.parquet``, ``manifest.json``); nothing is rerun.  The steps:
:func:`load_results` (a :class:`StudyResults`) -> :func:`comparison_table`,
:func:`failed_runs`, :func:`missing_notes` (pure) -> :func:`build_figures`
(writes ``figures/*.png``) -> :func:`render_markdown`, :func:`render_html`
(pure, text); :func:`build_report` chains them and writes both files.
Figures are palette PNGs without metadata, so an unchanged study gives
byte-identical reports.

Vocabulary
----------
variant
    What the report compares: the strategy name with its non-default
    parameters (``qp[backend=clarabel]``); in a study of labelled cases, the
    case label in front (``C: seed``).  One colour per variant, shared by
    every figure.
swept axis
    A run parameter (not a metric, not the strategy) that takes more than
    one value within some variant.  Parameters that vary together (a
    ``zip`` axis) form one axis (``gains.P / gains.D``).
grid point
    One combination of values of the swept axes.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.colors import LogNorm, Normalize  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from .figures import time_histories  # noqa: E402
from .metrics import TRANSIENT  # noqa: E402
from .spec import Scenario  # noqa: E402
from .storage import MANIFEST, RUNS, ResultStore, atomic_write_text  # noqa: E402

FIGURES = "figures"
REPORT_HTML = "report.html"
REPORT_MD = "report.md"
#: Prefixes of the figure files the report writes (stale ones are removed).
FIGURE_PREFIXES = ("metrics_vs_", "heatmap_", "pareto", "time_histories")
#: At most this many runs are drawn as time histories.
MAX_TIME_HISTORIES = 12
DPI = 100

#: Top-level scenario fields that are run parameters (columns ``field`` or ``field.sub``).
PARAMETER_FIELDS = tuple(f for f in Scenario.model_fields if f not in ("label", "strategy", "strategy_params"))

_PALETTE = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
    "#bcbd22", "#7f7f7f", "#393b79", "#ad494a", "#637939", "#8c6d31", "#7b4173", "#3182bd",
]  # fmt: skip
_MARKERS = ["o", "s", "^", "D", "v", "P", "X", "<", ">", "*", "h", "p"]


# ----------------------------------------------------------------------------- metrics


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
    def kind(self):
        return self.metric.kind


def _count(runs, pattern):
    js = [int(m.group(1)) for c in runs.columns if (m := re.fullmatch(pattern, c))]
    return max(js, default=0)


def table_columns(runs):
    """The metric columns of the comparison table for the rows/actuators present."""
    n_s, n_u = _count(runs, r"s(\d+)_rms"), _count(runs, r"u(\d+)_peak")
    cols = []
    for m in METRICS:
        for j in range(1, (n_s if m.template.startswith("s") else n_u) + 1):
            if m.column(j) in runs:
                cols.extend(TableColumn(m, j, agg) for agg in m.aggs)
    return cols


# ----------------------------------------------------------------------------- loading


@dataclass(frozen=True)
class Axis:
    """A swept axis: one or more parameter columns that vary together."""

    columns: tuple
    values: tuple  # the distinct values of the first column, in plotting order
    numeric: bool
    ticks: tuple  # text of each value ("9 / 6" for a zip axis)

    @property
    def name(self):
        return " / ".join(self.columns)

    @property
    def key(self):
        """Column of :attr:`StudyResults.runs` holding each run's value on this axis."""
        return f"axis:{self.name}"

    def position(self, value):
        """x coordinate of ``value`` in plots."""
        return float(value) if self.numeric else float(self.values.index(value))


@dataclass(frozen=True)
class StudyResults:
    """A stored study prepared for the report.

    ``runs`` is ``runs.parquet`` with columns ``variant`` and one
    ``axis:<name>`` per swept axis added.
    """

    root: Path
    runs: pd.DataFrame
    manifest: dict
    variants: tuple
    axes: tuple
    colours: dict
    markers: dict
    case_parameters: tuple = ()  # parameters that differ between variants but not within one
    notes: tuple = field(default=())

    @property
    def name(self):
        return self.manifest.get("study") or self.root.name

    @property
    def ok(self):
        return self.runs[self.runs["status"] == "ok"]

    def timeseries(self, run_ids):
        """Tidy time-series rows of ``run_ids`` (empty if none are stored)."""
        return ResultStore(self.root).timeseries(run_ids)


def _clean(v):
    """A stored value normalised for comparisons and display (NaN/None -> None)."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return None
    if isinstance(v, np.generic):
        return v.item()
    return v


def _text(v):
    v = _clean(v)
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def strategy_defaults(name):
    """Default parameters of a built-in or installed strategy; None if unknown.

    Strategies loaded from a loose plugin file are treated as unknown, so a
    variant's name does not depend on whether the plugin happens to be
    loaded.
    """
    from reduction.errors import ServoreduceError
    from reduction.registry import get_strategy

    try:
        cls = get_strategy(name)
    except ServoreduceError:
        return None
    return None if getattr(cls, "source_digest", None) else dict(cls.parameters)


def strategy_variant(strategy, params, defaults=None):
    """``name[key=value,...]`` with the parameters that differ from ``defaults``.

    Parameters
    ----------
    strategy : str
    params : dict
        Stored strategy parameters (None/NaN where the run did not set one;
        lists may be JSON text).
    defaults : dict or None
        The strategy's defaults; None shows every parameter set.

    Examples
    --------
    >>> strategy_variant("qp", {"backend": "clarabel", "regularization": 1e-6}, {"backend": "osqp", "regularization": 1e-6})
    'qp[backend=clarabel]'
    """
    shown = []
    for key in sorted(params):
        value = _clean(params[key])
        if value is None:
            continue
        if isinstance(value, str) and value[:1] in "[{":
            try:
                value = json.loads(value)
            except ValueError:
                pass
        if defaults is not None and key in defaults and _same(value, defaults[key]):
            continue
        shown.append(f"{key}={_format_param(value)}")
    return f"{strategy}[{','.join(shown)}]" if shown else strategy


def _same(a, b):
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return math.isclose(a, b, rel_tol=1e-12, abs_tol=0.0) or a == b
    return a == b


def _format_param(v):
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list):
        return "[" + ",".join(_format_param(x) for x in v) + "]"
    return str(v)


def _is_parameter(column):
    return column.split(".")[0] in PARAMETER_FIELDS


def _key_series(frame, column):
    """Hashable, comparable keys of a column (NaN/None -> None)."""
    return frame[column].map(_clean).astype(object)


def find_axes(runs, group="variant", order=()):
    """Swept axes of a study.

    A parameter column is swept if it takes more than one value within at
    least one ``group``; columns whose values map one-to-one onto each other
    (a zip axis) form one :class:`Axis`.

    Parameters
    ----------
    runs : pandas.DataFrame
        ``runs.parquet`` with a ``group`` column.
    group : str
        Column naming the compared variant.
    order : sequence of str
        Preferred order of the columns (the spec's axes).

    Returns
    -------
    axes : list of Axis
    case_parameters : list of str
        Parameter columns that differ between groups but are constant within
        each (what defines a labelled case).
    """
    params = [c for c in runs.columns if _is_parameter(c)]
    keyed = {c: _key_series(runs, c).map(_text) for c in params}
    varying = [c for c in params if keyed[c].nunique() > 1]
    swept = [c for c in varying if (keyed[c].groupby(runs[group]).nunique() > 1).any()]
    case_params = [c for c in varying if c not in swept]
    rank = {c: i for i, c in enumerate(order)}
    swept.sort(key=lambda c: (rank.get(c, len(rank)), params.index(c)))
    groups = []
    for c in swept:
        for g in groups:
            lead = g[0]
            pairs = pd.DataFrame({"a": keyed[lead], "b": keyed[c]}).drop_duplicates()
            if len(pairs) == keyed[lead].nunique() == keyed[c].nunique():
                g.append(c)
                break
        else:
            groups.append([c])
    axes = []
    for g in groups:
        lead = runs[g[0]]
        values = [_clean(v) for v in pd.unique(lead)]
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values)
        if numeric:
            values = sorted(values)
        else:
            values = sorted(values, key=lambda v: (v is None, _text(v)))
        ticks = []
        for v in values:
            mask = lead.map(_clean) == v
            ticks.append(" / ".join(_text(runs.loc[mask, c].iloc[0]) for c in g))
        axes.append(Axis(tuple(g), tuple(values), numeric, tuple(ticks)))
    return axes, case_params


def load_results(root):
    """Read a results folder and prepare it for the report.

    Parameters
    ----------
    root : path-like
        Folder with ``runs.parquet`` (``timeseries.parquet`` and
        ``manifest.json`` are used if present).

    Returns
    -------
    StudyResults

    Raises
    ------
    FileNotFoundError
        If there is no ``runs.parquet``.
    """
    root = Path(root)
    runs = pd.read_parquet(root / RUNS)
    manifest = json.loads((root / MANIFEST).read_text()) if (root / MANIFEST).exists() else {}
    spec = manifest.get("spec") or {}
    runs = runs.copy()
    for col, default in (("label", ""), ("message", ""), ("strategy", "none"), ("status", "ok")):
        if col not in runs:
            runs[col] = default
    runs["label"] = runs["label"].fillna("").astype(str)
    runs["message"] = runs["message"].fillna("").astype(str)
    pcols = sorted(c for c in runs.columns if c.startswith("strategy_params."))
    defaults = {s: strategy_defaults(s) for s in runs["strategy"].unique()}
    names = []
    for _, row in runs.iterrows():
        params = {c.split(".", 1)[1]: row[c] for c in pcols}
        v = strategy_variant(row["strategy"], params, defaults[row["strategy"]])
        names.append(f"{row['label']}: {v}" if row["label"] else v)
    runs["variant"] = names
    # order: labels, then the spec's strategy order, then the default variant first
    strat_order = {e.get("name"): i for i, e in enumerate(spec.get("strategies", []))}
    first = runs.drop_duplicates("variant")
    keys = {
        r["variant"]: (r["label"], strat_order.get(r["strategy"], len(strat_order)), r["strategy"], "[" in r["variant"], r["variant"])
        for _, r in first.iterrows()
    }
    variants = tuple(sorted(keys, key=keys.get))
    axes_spec = spec.get("axes") or {}
    order = [*(axes_spec.get("product") or {}), *(axes_spec.get("zip") or {})]
    axes, case_params = find_axes(runs, "variant", order)
    for ax in axes:
        runs[ax.key] = runs[ax.columns[0]].map(_clean).astype(object)
    colours = {v: _PALETTE[i % len(_PALETTE)] for i, v in enumerate(variants)}
    markers = {v: _MARKERS[i % len(_MARKERS)] for i, v in enumerate(variants)}
    notes = []
    if not manifest:
        notes.append(f"No {MANIFEST}: the spec and provenance are unknown.")
    if (root / "parts").exists() and any((root / "parts").glob("*.run.parquet")):
        n = len(list((root / "parts").glob("*.run.parquet")))
        notes.append(f"{n} finished runs are still under parts/ (not consolidated) and are not in this report.")
    return StudyResults(root, runs, manifest, variants, tuple(axes), colours, markers, tuple(case_params), tuple(notes))


# ----------------------------------------------------------------------------- tables


#: Column of the comparison table that ranks the variants.
SCORE = "score: mean s_j RMS (mm)"


def comparison_table(res):
    """Per-variant aggregates over the sweep, with a ranking.

    Only ok runs enter the aggregates.  Each metric column is the mean over
    the variant's ok runs of ``scale * runs.parquet[column]`` (``worst``: the
    maximum).  The score (:data:`SCORE`) is the variant's tracking error:
    the mean over servo rows j of its ``s_j RMS`` column (mm).  ``rank``
    orders by score, lowest first, except that a variant with failed runs
    ranks after every variant whose runs all succeeded (its aggregates
    cover fewer grid points).

    Parameters
    ----------
    res : StudyResults

    Returns
    -------
    pandas.DataFrame
        Index: variant (in rank order); columns ``rank``, ``runs``,
        ``ok``, ``failed``, :data:`SCORE`, one per :func:`table_columns`
        (named by its header).  Ranks compare the scores as displayed (3
        significant digits): equal scores share a rank.
    """
    runs = res.runs
    cols = table_columns(runs)
    ok = res.ok
    rows = []
    for v in res.variants:
        all_v = runs[runs["variant"] == v]
        ok_v = ok[ok["variant"] == v]
        row = {"variant": v, "runs": len(all_v), "ok": len(ok_v), "failed": len(all_v) - len(ok_v)}
        for c in cols:
            vals = ok_v[c.source].astype(float) * c.metric.scale
            row[c.header] = (vals.max() if c.agg == "worst" else vals.mean()) if vals.notna().any() else np.nan
        rows.append(row)
    table = pd.DataFrame(rows).set_index("variant")
    rms = [c.header for c in cols if c.metric.template == "s{j}_rms"]
    table.insert(3, SCORE, table[rms].mean(axis=1, skipna=False) if rms else np.nan)
    shown = table[SCORE].map(lambda v: float(fmt(v)) if fmt(v) not in ("-", "inf") else np.inf)  # rank what is shown
    keys = list(zip(table["failed"] > 0, shown))
    table.insert(0, "rank", [1 + sum(k < mine for k in keys) for mine in keys])
    table = table.sort_values("rank", kind="stable")
    return table


def best_cells(table, columns):
    """``{column: set of variants}`` holding the lowest value as displayed.

    Only variants whose runs all succeeded compete (the aggregates of one
    with failed runs cover fewer grid points), unless every variant has
    failed runs.  A column where every value is the same marks nothing.
    """
    complete = table[table["failed"] == 0]
    if not complete.empty:
        table = complete
    best = {}
    for c in columns:
        shown = table[c].map(fmt)
        vals = table[c].dropna()
        if vals.empty or vals.nunique() == 1 and len(table) > 1 and table[c].notna().all():
            best[c] = set()  # all equal: nothing to single out
            continue
        target = fmt(vals.min())
        best[c] = set(shown.index[shown == target])
    return best


def fmt(v):
    """Display text of a table value: 3 significant digits, integers as such, ``-`` for missing."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    v = float(v)
    if v == 0:
        return "0"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return f"{v:.3g}"


def failed_runs(res):
    """Rows of the runs whose status is not ``ok``: id, variant, axis values, status, message."""
    bad = res.runs[res.runs["status"] != "ok"]
    order = {v: i for i, v in enumerate(res.variants)}
    bad = bad.assign(_o=bad["variant"].map(order)).sort_values(["_o", *[a.key for a in res.axes]], kind="stable", key=_sort_key)
    cols = ["run_id", "variant", *[a.columns[0] for a in res.axes], "status", "steps", "message"]
    cols = [c for c in cols if c in bad]
    return bad[cols].reset_index(drop=True)


def _sort_key(col):
    """Sort key of a column of axis values: missing values last, mixed types by their text."""
    if col.dtype != object:
        return col
    return col.map(lambda x: (x is None, x if isinstance(x, (int, float)) else math.inf, _text(x)))


def grid_point(res, row):
    """``axis=value`` text of a run's grid point."""
    return ", ".join(f"{a.name}={a.ticks[a.values.index(_clean(row[a.key]))]}" for a in res.axes)


def missing_notes(res):
    """What the failed runs leave out, one sentence per variant."""
    notes = []
    bad = res.runs[res.runs["status"] != "ok"]
    if res.axes:
        bad = bad.sort_values([a.key for a in res.axes], kind="stable", key=_sort_key)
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


# ----------------------------------------------------------------------------- figures


def save_png(fig, path, dpi=DPI):
    """Save and close ``fig`` as a palette PNG without metadata (same bytes for the same figure)."""
    from PIL import Image

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    plt.close(fig)
    buf.seek(0)
    with Image.open(buf) as im:
        im.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(path, optimize=True)


def _g_formatter(axis):
    """Plain numbers (``2``, ``0.5``) on a log axis instead of powers of ten."""
    from matplotlib.ticker import FuncFormatter, NullFormatter

    f = FuncFormatter(lambda v, _: f"{v:g}")
    axis.set_major_formatter(f)
    lo, hi = axis.get_view_interval()
    axis.set_minor_formatter(f if lo > 0 and hi / lo < 5 else NullFormatter())


def _variant_handles(res, variants):
    return [
        Line2D([], [], color=res.colours[v], marker=res.markers[v], mfc="none", mew=1.2, lw=1.5, ms=6, label=v)
        for v in variants
    ]


def _plot_metrics(res):
    """Metrics shown in figures: every table metric, once (mean aggregate)."""
    seen, out = set(), []
    for c in table_columns(res.runs):
        if c.source not in seen:
            seen.add(c.source)
            out.append(c)
    return out


def metric_axis_figure(res, axis, path):
    """Each metric against one swept axis, one line per variant (mean over the other axes).

    Parameters
    ----------
    res : StudyResults
    axis : Axis
    path : path-like
        Output PNG.
    """
    metrics = _plot_metrics(res)
    ncol = 2
    nrow = math.ceil(len(metrics) / ncol)
    fig, axs = plt.subplots(nrow, ncol, figsize=(11, 2.7 * nrow + 1.0), squeeze=False)
    ok = res.ok
    drawn = []
    for ax, c in zip(axs.flat, metrics):
        logy = c.metric.log
        for v in res.variants:
            sub = ok[ok["variant"] == v]
            if sub.empty:
                continue
            y = (sub[c.source].astype(float) * c.metric.scale).groupby(sub[axis.key]).mean()
            y = y.dropna()
            if y.empty:
                continue
            xs = [axis.position(k) for k in y.index]
            o = np.argsort(xs)
            i = res.variants.index(v)
            # earlier variants wider, markers hollow: identical results stay visible on top of each other
            ax.plot(np.asarray(xs)[o], y.to_numpy()[o], color=res.colours[v], marker=res.markers[v], mfc="none",
                    ms=7 - 3 * i / max(len(res.variants), 1), mew=1.2, lw=2.6 - 1.6 * i / max(len(res.variants), 1))  # fmt: skip
            if v not in drawn:
                drawn.append(v)
            logy = logy and bool((y > 0).all())
        ax.set_ylabel(f"{c.metric.title.format(j=c.j)} ({c.metric.unit})", fontsize=9)
        ax.set_xlabel(_axis_label(axis), fontsize=9)
        if logy and ax.has_data():
            ax.set_yscale("log")
            _g_formatter(ax.yaxis)
        if not axis.numeric:
            ax.set_xticks(range(len(axis.values)), axis.ticks, fontsize=8)
            ax.set_xlim(-0.4, len(axis.values) - 0.6)
        elif len(axis.values) <= 12:
            ax.set_xticks(axis.values, axis.ticks, fontsize=8)
        ax.grid(alpha=0.3, which="both")
    for ax in list(axs.flat)[len(metrics):]:
        ax.set_visible(False)
    others = [a.name for a in res.axes if a is not axis]
    sub = f" (mean over {', '.join(others)})" if others else ""
    fig.suptitle(f"{res.name}: metrics against {axis.name}{sub}", fontsize=11)
    ordered = [v for v in res.variants if v in drawn]
    fig.legend(handles=_variant_handles(res, ordered), loc="lower center", ncol=min(len(ordered), 5), fontsize=8.5, frameon=False)
    legend_rows = math.ceil(len(ordered) / 5)
    fig.tight_layout(rect=(0, (0.3 * legend_rows + 0.15) / (2.7 * nrow + 1.0), 1, 1))
    save_png(fig, path)


AXIS_UNITS = {
    "limits": "N m",
    "trajectory.speed": "1/s",
    "h": "s",
    "duration": "s",
    "gains.P": "1/s^2",
    "gains.D": "1/s",
    "measurement.noise": "m",
    "measurement.quantization": "m",
    "trajectory.width": "m",
    "trajectory.y": "m",
    "trajectory.t_center": "s",
    "trajectory.x_center": "m",
}


def _axis_label(axis):
    units = [AXIS_UNITS.get(c) for c in axis.columns]
    if any(units):
        return " / ".join(f"{c} ({u})" if u else c for c, u in zip(axis.columns, units))
    return axis.name


def heatmap_figure(res, column, path):
    """A heat map per variant of one metric over a two-axis grid (shared colour scale).

    Parameters
    ----------
    res : StudyResults
        With exactly two swept axes.
    column : TableColumn
        The metric (its mean over runs at a grid point is shown).
    path : path-like
        Output PNG.
    """
    ax_x, ax_y = res.axes
    ok = res.ok
    grids = {}
    for v in res.variants:
        sub = ok[ok["variant"] == v]
        g = np.full((len(ax_y.values), len(ax_x.values)), np.nan)
        vals = (sub[column.source].astype(float) * column.metric.scale).groupby([sub[ax_y.key], sub[ax_x.key]]).mean()
        for (yv, xv), val in vals.items():
            g[ax_y.values.index(yv), ax_x.values.index(xv)] = val
        grids[v] = g
    allv = np.concatenate([g.ravel() for g in grids.values()])
    finite = allv[np.isfinite(allv)]
    positive = finite[finite > 0]
    use_log = column.metric.log and positive.size and positive.size == finite.size and positive.max() / positive.min() > 20
    if use_log:
        norm = LogNorm(vmin=positive.min(), vmax=positive.max())
    else:
        norm = Normalize(vmin=finite.min() if finite.size else 0, vmax=finite.max() if finite.size else 1)
    n = len(res.variants)
    ncol = min(n, 3)
    nrow = math.ceil(n / ncol)
    fig, axs = plt.subplots(nrow, ncol, figsize=(3.6 * ncol + 1.2, 2.9 * nrow + 0.8), squeeze=False)
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.85")
    image = None
    for ax, v in zip(axs.flat, res.variants):
        g = grids[v]
        image = ax.imshow(np.ma.masked_invalid(g), origin="lower", aspect="auto", cmap=cmap, norm=norm)
        for (r, c), val in np.ndenumerate(g):
            rgba = cmap(norm(val)) if np.isfinite(val) else (0.85, 0.85, 0.85, 1)
            light = 0.299 * rgba[0] + 0.587 * rgba[1] + 0.114 * rgba[2] > 0.55
            ax.text(c, r, fmt(val) if np.isfinite(val) else "failed", ha="center", va="center", fontsize=7, color="k" if light else "w")
        ax.set_xticks(range(len(ax_x.values)), ax_x.ticks, fontsize=8)
        ax.set_yticks(range(len(ax_y.values)), ax_y.ticks, fontsize=8)
        ax.set_xlabel(_axis_label(ax_x), fontsize=8.5)
        ax.set_ylabel(_axis_label(ax_y), fontsize=8.5)
        ax.set_title(v, fontsize=9.5, color=res.colours[v], fontweight="bold")
        for spine in ax.spines.values():
            spine.set_edgecolor(res.colours[v])
            spine.set_linewidth(2)
    for ax in list(axs.flat)[n:]:
        ax.set_visible(False)
    label = f"{column.metric.title.format(j=column.j)} ({column.metric.unit})"
    fig.suptitle(f"{res.name}: {label}, mean over runs at each grid point", fontsize=11)
    fig.tight_layout(rect=(0, 0, 0.9, 1))
    cax = fig.add_axes((0.92, 0.12, 0.018, 0.76))
    if image is not None:
        cb = fig.colorbar(image, cax=cax, label=label)
        if use_log:
            _g_formatter(cb.ax.yaxis)
    save_png(fig, path)


def pareto_front(x, y):
    """Mask of the points not dominated when both ``x`` and ``y`` are minimised.

    A point is dominated if another is no worse in both and better in one;
    points with a NaN are never on the front.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    front = np.zeros(x.shape, bool)
    for i in np.flatnonzero(ok):
        dominated = ok & (x <= x[i]) & (y <= y[i]) & ((x < x[i]) | (y < y[i]))
        front[i] = not dominated.any()
    return front


def tradeoff_points(res):
    """Per-run and per-variant (error, utilisation) of the trade-off plot.

    ``error`` is the mean over servo rows of ``s_j RMS`` (mm);
    ``utilisation`` the mean over actuators of ``u_j mean |u|/U`` (%).

    Returns
    -------
    per_run : pandas.DataFrame
        Columns ``variant``, ``utilisation``, ``error`` (ok runs).
    per_variant : pandas.DataFrame
        Index variant; the means of the ok runs, and ``pareto`` (bool).
    """
    ok = res.ok
    n_s, n_u = _count(ok, r"s(\d+)_rms"), _count(ok, r"u(\d+)_mean_utilisation")
    err = ok[[f"s{j}_rms" for j in range(1, n_s + 1)]].astype(float).mean(axis=1, skipna=False) * 1e3
    use = ok[[f"u{j}_mean_utilisation" for j in range(1, n_u + 1)]].astype(float).mean(axis=1, skipna=False) * 100
    per_run = pd.DataFrame({"variant": ok["variant"], "utilisation": use, "error": err})
    per_variant = per_run.groupby("variant")[["utilisation", "error"]].mean(numeric_only=True)
    per_variant = per_variant.reindex([v for v in res.variants if v in per_variant.index])
    per_variant["pareto"] = pareto_front(per_variant["utilisation"], per_variant["error"])
    return per_run, per_variant


def pareto_figure(res, path):
    """Tracking error against actuator utilisation: every run (left), the variant means with the Pareto front (right).

    Returns
    -------
    pandas.DataFrame
        The per-variant points (see :func:`tradeoff_points`).
    """
    per_run, per_variant = tradeoff_points(res)
    fig, (ax_r, ax_m) = plt.subplots(1, 2, figsize=(12, 5.4))
    for v in per_variant.index:
        pr = per_run[per_run["variant"] == v]
        ax_r.scatter(pr["utilisation"], pr["error"], s=30, facecolor="none", edgecolor=res.colours[v], marker=res.markers[v], alpha=0.75, lw=1.1)
    positive = per_run["error"][per_run["error"] > 0]
    if len(positive) and positive.max() / positive.min() > 20:
        ax_r.set_yscale("log")
        _g_formatter(ax_r.yaxis)
    ax_r.set_title("every ok run", fontsize=10)
    pts = per_variant.dropna(subset=["utilisation", "error"])
    front = pts[pts["pareto"]].sort_values("utilisation")
    if len(front):
        ax_m.step(front["utilisation"], front["error"], where="post", color="k", ls="--", lw=1, zorder=2)
        ax_m.scatter(front["utilisation"], front["error"], s=520, facecolor="none", edgecolor="k", lw=1.2, zorder=3)
    for k, (v, p) in enumerate(pts.iterrows()):
        ax_m.scatter(p["utilisation"], p["error"], s=200 - 110 * k / max(len(pts), 1), facecolor="none",
                     edgecolor=res.colours[v], marker=res.markers[v], lw=2, zorder=4)  # fmt: skip
    _label_points(ax_m, pts, res)
    ax_m.set_title("mean of each variant; Pareto front ringed", fontsize=10)
    for ax in (ax_r, ax_m):
        ax.set_xlabel("actuator utilisation: mean over actuators\nof mean |u_j| / U_j (%)", fontsize=9)
        ax.set_ylabel("tracking error: mean over rows of s_j RMS (mm)", fontsize=9)
        ax.grid(alpha=0.3, which="both")
    handles = _variant_handles(res, list(per_variant.index))
    for h in handles:
        h.set_linestyle("none")
        h.set_markersize(8)
        h.set_markeredgewidth(1.8)
    handles.append(Line2D([], [], color="k", marker="o", ms=14, mfc="none", mew=1.2, ls="--", lw=1, label="Pareto front"))
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 5), fontsize=8.5, frameon=False)
    missing = [v for v in res.variants if v not in pts.index]
    title = f"{res.name}: tracking error against actuator utilisation"
    if missing:
        title += f"\n(not drawn, no utilisation -- no finite limit -- or no ok run: {', '.join(missing)})"
    fig.suptitle(title, fontsize=11)
    rows = math.ceil(len(handles) / 5)
    fig.tight_layout(rect=(0, (0.3 * rows + 0.1) / 5.4, 1, 1))
    save_png(fig, path)
    return per_variant


def _label_points(ax, pts, res):
    """Name each point; points that coincide (within 1 % of the span) share one label."""
    if pts.empty:
        return
    x, y = pts["utilisation"].to_numpy(), pts["error"].to_numpy()
    sx = max(np.ptp(x), 1e-12 + 1e-3 * abs(x).max())
    sy = max(np.ptp(y), 1e-12 + 1e-3 * abs(y).max())
    groups = []
    for i in range(len(pts)):
        for g in groups:
            j = g[0]
            if abs(x[i] - x[j]) <= 0.01 * sx and abs(y[i] - y[j]) <= 0.01 * sy:
                g.append(i)
                break
        else:
            groups.append([i])
    for n, g in enumerate(groups):
        i = g[0]
        names = [pts.index[k] for k in g]
        ax.annotate("\n".join(names), (x[i], y[i]), xytext=(14, 10 - 26 * (n % 2)), textcoords="offset points",
                    fontsize=7.5, color=res.colours[names[0]], va="center",
                    arrowprops={"arrowstyle": "-", "color": "0.6", "lw": 0.6})  # fmt: skip
    ax.margins(0.25)


def select_time_histories(res):
    """Runs drawn as time histories, and notes on what is not drawn.

    The spec's ``[report] show`` (labels or run ids, from ``manifest.json``)
    selects them; without it, every variant at one grid point: the one,
    among the points where every variant has an ok run, with the largest
    spread of the tracking error (max/min over the variants of the mean
    over rows of ``s_j RMS``).  Without swept axes, every run.  At most
    :data:`MAX_TIME_HISTORIES` runs.

    Returns
    -------
    chosen : pandas.DataFrame
        Rows of ``runs`` in drawing order.
    how : str
        One sentence on how they were chosen.
    notes : list of str
    """
    runs = res.runs
    show = ((res.manifest.get("spec") or {}).get("report") or {}).get("show") or []
    notes = []
    if show:
        picked = []
        for s in show:
            hit = runs[(runs["label"] == s) | (runs["run_id"] == s)]
            if hit.empty:
                notes.append(f"[report] show names {s!r}, which matches no stored run.")
            picked.extend(i for i in hit.index if i not in picked)
        chosen = runs.loc[picked]
        how = f"The runs the spec's [report] show selects ({', '.join(map(str, show))})."
    elif not res.axes:
        chosen = runs
        how = "Every run (the study has no swept axis)."
    else:
        keys = [a.key for a in res.axes]
        ok = res.ok.copy()
        n_s = _count(ok, r"s(\d+)_rms")
        ok["_err"] = ok[[f"s{j}_rms" for j in range(1, n_s + 1)]].astype(float).mean(axis=1)
        best, best_key, best_spread = None, None, 0.0
        for point, grp in ok.groupby(keys, sort=True, dropna=False):
            per_v = grp.groupby("variant")["_err"].mean()
            complete = len(per_v) == len(res.variants)
            spread = float(np.log(per_v.max() / per_v.min())) if (per_v > 0).all() and len(per_v) > 1 else 0.0
            key = (complete, len(per_v), spread)
            if best_key is None or key > best_key:
                best, best_key, best_spread = point, key, spread
        if best is None:
            chosen = runs.iloc[:0]
            how = "No ok run to draw."
        else:
            point = best if isinstance(best, tuple) else (best,)
            mask = np.ones(len(ok), bool)
            for k, val in zip(keys, point):
                mask &= (ok[k] == val).to_numpy()
            sel = ok[mask].drop_duplicates("variant")
            order = {v: i for i, v in enumerate(res.variants)}
            chosen = runs.loc[sorted(sel.index, key=lambda i: order[runs.loc[i, "variant"]])]
            text = grid_point(res, runs.loc[chosen.index[0]])
            how = (
                f"Every variant at {text}: of the grid points where every variant ran ok, the one where the "
                f"variants' tracking errors differ most (max/min of the mean s_j RMS = {math.exp(best_spread):.3g})."
            )
    if len(chosen) > MAX_TIME_HISTORIES:
        notes.append(f"{len(chosen)} runs selected; only the first {MAX_TIME_HISTORIES} are drawn.")
        chosen = chosen.iloc[:MAX_TIME_HISTORIES]
    return chosen, how, notes


def time_history_figure(res, path):
    """Figure-2 style time histories of :func:`select_time_histories`; None if nothing to draw.

    Returns
    -------
    chosen : pandas.DataFrame
        The runs drawn.
    how : str
    notes : list of str
    """
    chosen, how, notes = select_time_histories(res)
    ts = res.timeseries(chosen["run_id"]) if len(chosen) else None
    if ts is not None and len(ts):
        has = set(ts["run_id"])
        for _, r in chosen[~chosen["run_id"].isin(has)].iterrows():
            notes.append(f"{r['label'] or r['run_id']} ({r['variant']}, {r['status']}) has no stored time series.")
        chosen = chosen[chosen["run_id"].isin(has)]
    else:
        if len(chosen):
            notes.append("None of the selected runs has a stored time series.")
        chosen = chosen.iloc[:0]
    for _, r in chosen[chosen["status"] != "ok"].iterrows():
        notes.append(f"{r['label'] or r['run_id']} ({r['variant']}) ended with {r['status']}: drawn up to where it stopped.")
    if chosen.empty:
        return chosen, how, notes
    titles = {}
    for _, r in chosen.iterrows():
        parts = [r["variant"]]
        if res.axes:
            parts.append(grid_point(res, r))
        elif not r["label"]:
            parts.append(r["run_id"])
        titles[r["run_id"]] = ", ".join(parts)
    colours = {r["run_id"]: res.colours[r["variant"]] for _, r in chosen.iterrows()}
    desc = res.manifest.get("description") or res.name
    time_histories(chosen, ts, path, title=desc, colours=colours, titles=titles, dpi=DPI, save=save_png)
    return chosen, how, notes


# ----------------------------------------------------------------------------- spec as TOML

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")
_NONFINITE = {"inf": "inf", "-inf": "-inf", "nan": "nan", "Infinity": "inf", "-Infinity": "-inf", "NaN": "nan"}


def _toml_key(k):
    return k if _BARE.match(k) else json.dumps(k)


def _toml_value(v):
    if v is None:
        return "null"  # not TOML: an old manifest's non-finite number
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "inf" if v == math.inf else "-inf" if v == -math.inf else "nan" if math.isnan(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return _NONFINITE.get(v, None) or json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }" if v else "{}"
    return json.dumps(str(v))


NULL_NOTE = "null in manifest.json (not set, or a non-finite number such as inf in a manifest written before non-finite numbers were kept)"


def _empty(v):
    return isinstance(v, (list, dict)) and not v


def spec_toml(spec):
    """A spec (as ``manifest.json`` records it) written back as TOML, empty tables and lists left out.

    Parameters
    ----------
    spec : dict

    Returns
    -------
    str
        TOML that :func:`studies.spec.parse_spec` reads into the same study
        (``null``, which old manifests wrote for ``inf``, is shown as is).
    """
    lines = []
    for k, v in spec.items():
        if not isinstance(v, dict) and not (isinstance(v, list) and v and all(isinstance(x, dict) for x in v)) and not _empty(v):
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")

    def table(path, d):
        if d and all(isinstance(x, dict) for x in d.values()):
            for k, x in d.items():
                if not _empty(x):
                    table(f"{path}.{_toml_key(k)}", x)
            return
        if all(_empty(x) for x in d.values()):
            return
        lines.extend(["", f"[{path}]"])
        lines.extend(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in d.items() if not _empty(x) and x is not None)
        lines.extend(f"# {_toml_key(k)}: {NULL_NOTE}" for k, x in d.items() if x is None)

    for k, v in spec.items():
        if isinstance(v, dict) and not _empty(v):
            table(_toml_key(k), v)
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for item in v:
                lines.extend(["", f"[[{_toml_key(k)}]]"])
                lines.extend(f"{_toml_key(a)} = {_toml_value(b)}" for a, b in item.items() if not _empty(b) and b is not None)
                lines.extend(f"# {_toml_key(a)}: {NULL_NOTE}" for a, b in item.items() if b is None)
    return "\n".join(lines).strip() + "\n"


# ----------------------------------------------------------------------------- documents


@dataclass
class Figure:
    """A figure of the report: file name (under ``figures/``), caption, section."""

    file: str
    caption: str
    section: str


@dataclass
class Report:
    """Everything the two documents show, computed once."""

    res: StudyResults
    table: pd.DataFrame
    columns: list
    best: dict
    failed: pd.DataFrame
    missing: list
    figures: list
    time_history_how: str = ""
    notes: dict = field(default_factory=dict)  # section -> list of notes
    tradeoff: pd.DataFrame | None = None


def _slug(text):
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_").lower()


def build_figures(res, folder):
    """Write every figure under ``folder``; return the :class:`Figure` list and notes per section."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    figs, notes = [], {"metrics": [], "heatmaps": [], "tradeoff": [], "time": []}
    tradeoff = None
    if res.ok.empty:
        notes["metrics"].append("No run ended ok: there is nothing to plot.")
    else:
        for ax in res.axes:
            f = f"metrics_vs_{_slug(ax.name)}.png"
            metric_axis_figure(res, ax, folder / f)
            others = [a.name for a in res.axes if a is not ax]
            avg = f", averaged over {', '.join(others)}" if others else ""
            figs.append(Figure(f, f"Every metric against {ax.name}, one line per variant (mean of its ok runs{avg}).", "metrics"))
        if not res.axes:
            notes["metrics"].append("The study sweeps no axis: the comparison table holds every value.")
        if len(res.axes) == 2:
            for c in _plot_metrics(res):
                if c.metric.template == "s{j}_rms":
                    f = f"heatmap_{c.source}.png"
                    heatmap_figure(res, c, folder / f)
                    figs.append(Figure(f, f"{c.metric.title.format(j=c.j)} ({c.metric.unit}) over the {res.axes[0].name} x {res.axes[1].name} grid, one panel per variant, one colour scale; grey cells: no ok run.", "heatmaps"))
        elif len(res.axes) > 2:
            notes["heatmaps"].append(f"The study sweeps {len(res.axes)} axes; heat maps are drawn for two-axis grids only.")
        else:
            notes["heatmaps"].append("Heat maps need a two-axis grid; this study sweeps " + (f"one axis ({res.axes[0].name})." if res.axes else "none."))
        tradeoff = pareto_figure(res, folder / "pareto.png")
        figs.append(Figure("pareto.png", "Tracking error (mean over rows of s_j RMS) against actuator utilisation (mean over actuators of mean |u_j|/U_j); small faint markers: each ok run; large hollow markers: the mean of each variant; black rings and dashed line: the Pareto front of the variant means (no other variant has both lower error and lower utilisation).", "tradeoff"))
    th = folder / "time_histories.png"
    chosen, how, th_notes = time_history_figure(res, th)
    notes["time"].extend(th_notes)
    if len(chosen):
        figs.append(Figure("time_histories.png", "Servo errors (mm, left) and applied torques (N m, right) against time: row / actuator 1 solid, 2 dashed; torque limits black; shaded: intervals where an actuator is at its limit (grey: actuator 1, hatched: actuator 2).", "time"))
    else:
        notes["time"].append("No time history to draw.")
    written = {f.file for f in figs}
    for p in folder.glob("*.png"):
        if p.name not in written and p.name.startswith(FIGURE_PREFIXES):
            p.unlink()
    return figs, notes, how, tradeoff


def assemble(root):
    """Load a results folder, compute the tables and write the figures; the :class:`Report`."""
    res = load_results(root)
    table = comparison_table(res)
    cols = table_columns(res.runs)
    best = best_cells(table, [SCORE] + [c.header for c in cols])
    figs, notes, how, tradeoff = build_figures(res, Path(root) / FIGURES)
    return Report(res, table, cols, best, failed_runs(res), missing_notes(res), figs, how, notes, tradeoff)


# --- shared text


def _provenance(res):
    m = res.manifest
    rows = []
    if not m:
        return rows
    rows.append(("spec file", m.get("spec_path", "-")))
    if m.get("command"):
        rows.append(("command", shlex.join(map(str, m["command"]))))
    rows.append(("started", m.get("started", "-")))
    rows.append(("finished", m.get("finished", "-")))
    git = m.get("git") or {}
    if git.get("commit"):
        rows.append(("git commit", f"{git['commit']}" + (" (working tree dirty)" if git.get("dirty") else "")))
    versions = m.get("versions") or {}
    if versions:
        rows.append(("versions", ", ".join(f"{k} {v}" for k, v in versions.items() if v)))
    if m.get("platform"):
        rows.append(("platform", m["platform"]))
    return rows


def _study_summary(res):
    runs = res.runs
    n_ok = int((runs["status"] == "ok").sum())
    counts = runs["status"].value_counts()
    failed = ", ".join(f"{n} {s}" for s, n in counts.items() if s != "ok")
    text = f"{len(runs)} runs: {n_ok} ok" + (f", {len(runs) - n_ok} failed ({failed})" if n_ok < len(runs) else ", none failed") + "."
    expected = _expected_runs(res)
    if expected is not None and expected != len(runs):
        text += f" The spec expands to {expected} runs; {expected - len(runs)} are not stored (an interrupted sweep?)."
    return text


def _expected_runs(res):
    spec = res.manifest.get("spec")
    if not spec:
        return None
    from .spec import StudySpec, expand

    try:
        return sum(1 for _ in expand(StudySpec.model_validate(spec)))
    except Exception:  # an old or foreign manifest: the count is only informative
        return None


def _variant_rows(res):
    """Variant, strategy, every parameter (defaults spelled out), case parameters, runs."""
    rows = []
    pcols = sorted(c for c in res.runs.columns if c.startswith("strategy_params."))
    for v in res.variants:
        r = res.runs[res.runs["variant"] == v].iloc[0]
        stored = {c.split(".", 1)[1]: _clean(r[c]) for c in pcols}
        stored = {k: x for k, x in stored.items() if x is not None}
        defaults = strategy_defaults(r["strategy"]) or {}
        params = {**defaults, **stored}
        case = ", ".join(f"{c}={_text(r[c])}" for c in res.case_parameters)
        rows.append({
            "variant": v,
            "strategy": r["strategy"],
            "parameters": ", ".join(f"{k}={_format_param(x) if not isinstance(x, str) else x}" for k, x in params.items()) or "-",
            **({"case parameters": case} if res.case_parameters else {}),
            "runs": int((res.runs["variant"] == v).sum()),
        })  # fmt: skip
    return pd.DataFrame(rows)


def _axes_rows(res):
    return pd.DataFrame([{"axis": a.name, "values": ", ".join(a.ticks), "count": len(a.values)} for a in res.axes])


RANKING_TEXT = (
    "Aggregates are over each variant's ok runs: the mean over the sweep, and for the maxima also the worst run. "
    f"s_j RMS: over the whole run; s_j max: the largest |s_j| after the initial transient (t >= {TRANSIENT:g} s); "
    "time at limit: the fraction of steps with |u_j| = U_j; mean |u|/U: the mean utilisation of actuator j. "
    "Lower is better in every column (utilisation: lower leaves more torque headroom; clipped: the torque the "
    "actuator cut off, h sum max(|u_cmd| - U, 0)); the best value of each column is marked (among the variants "
    "whose runs all succeeded). "
    "Score: the variant's tracking error, the mean over servo rows of its s_j RMS columns; rank orders by score, "
    "lowest first (equal scores as shown share a rank), a variant with failed runs after every variant whose runs "
    "all succeeded."
)


def _table_display(t, columns, best_of, marker):
    """The comparison table ``t`` as text cells, best values wrapped by ``marker(text)``."""
    value_cols = [c.header for c in columns]
    out = pd.DataFrame(index=t.index)
    out["rank"] = t["rank"].map(str)
    out["runs (ok/failed)"] = [f"{o}/{f}" for o, f in zip(t["ok"], t["failed"])]
    for c in [SCORE] + value_cols:
        best = best_of.get(c, set())
        out[c] = [marker(fmt(val)) if v in best else fmt(val) for v, val in t[c].items()]
    out.index.name = "variant"
    return out.reset_index()


def _failed_display(rep):
    f = rep.failed.copy()
    if f.empty:
        return f
    f["message"] = f["message"].map(lambda m: (m.strip().splitlines() or [""])[0][:240])
    return f.map(_text) if hasattr(f, "map") else f.applymap(_text)


# --- Markdown


def _bold(s):
    return f"**{s}**"


def comparison_markdown(res):
    """The comparison table of :func:`comparison_table` as ``report.md`` shows it (best values bold)."""
    table = comparison_table(res)
    cols = table_columns(res.runs)
    return _md_table(_table_display(table, cols, best_cells(table, [SCORE] + [c.header for c in cols]), _bold))


def _md_escape(s):
    return str(s).replace("|", "\\|").replace("\n", " ")


def _md_table(frame):
    frame = frame.copy()
    frame.columns = [_md_escape(c) for c in frame.columns]
    for c in frame.columns:
        frame[c] = frame[c].map(_md_escape)
    return frame.to_markdown(index=False, disable_numparse=True)


def render_markdown(rep):
    """``report.md``: the report as Markdown, figures linked from ``figures/``."""
    res = rep.res
    m = res.manifest
    lines = [f"# Comparison report: {res.name}", ""]
    if m.get("description"):
        lines += [m["description"], ""]
    lines += [
        "Generated by `servoreduce report` from the stored `runs.parquet`, `timeseries.parquet` and "
        "`manifest.json` of this folder; `report.html` holds the same content in one file.",
        "",
    ]
    lines += ["## Study", "", _study_summary(res), ""]
    for n in res.notes:
        lines += [f"> {n}", ""]
    lines += ["### Variants compared", "", _md_table(_variant_rows(res)), ""]
    if res.axes:
        lines += ["### Swept axes", "", _md_table(_axes_rows(res)), ""]
    else:
        lines += ["No swept axis: every variant is one run or a set of runs with the same parameters.", ""]
    prov = _provenance(res)
    if prov:
        lines += ["### Provenance", "", _md_table(pd.DataFrame(prov, columns=["", "value"])), ""]
    if m.get("spec"):
        lines += ["<details><summary>Spec (from manifest.json, as TOML)</summary>", "", "```toml",
                  spec_toml(m["spec"]).rstrip(), "```", "", "</details>", ""]  # fmt: skip
    lines += ["## Comparison of strategies", "", RANKING_TEXT + " Best values are in **bold**.", ""]
    lines += [_md_table(_table_display(rep.table, rep.columns, rep.best, _bold)), ""]
    for n in rep.missing:
        lines += [f"> {n}", ""]
    lines += _md_figures(rep, "metrics", "## Metrics against the swept axes")
    lines += _md_figures(rep, "heatmaps", "## Heat maps")
    lines += _md_figures(rep, "tradeoff", "## Tracking error against utilisation")
    if rep.tradeoff is not None and len(rep.tradeoff):
        front = [v for v, p in rep.tradeoff.iterrows() if p["pareto"]]
        lines += [f"Pareto front: {', '.join(front) if front else '-'}.", ""]
    lines += ["## Time histories", "", rep.time_history_how, ""]
    lines += _md_figures(rep, "time", None)
    lines += ["## Failed runs", ""]
    if rep.failed.empty:
        lines += ["None: every run ended ok.", ""]
    else:
        lines += [_md_table(_failed_display(rep)), ""]
        lines += [f"- {n}" for n in rep.missing] + [""]
    return "\n".join(lines).rstrip() + "\n"


def _md_figures(rep, section, heading):
    lines = [heading, ""] if heading else []
    for n in rep.notes.get(section, []):
        lines += [f"> {n}", ""]
    for f in rep.figures:
        if f.section == section:
            lines += [f"![{f.caption}]({FIGURES}/{f.file})", "", f"*{f.caption}*", ""]
    return lines


# --- HTML

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,Helvetica,Arial,sans-serif;max-width:1180px;margin:1.5em auto;padding:0 1em;color:#222;line-height:1.45}
h1{font-size:1.6em;border-bottom:2px solid #ccc;padding-bottom:.2em}h2{margin-top:1.8em;border-bottom:1px solid #ddd}
table{border-collapse:collapse;margin:.6em 0;font-size:.86em}th,td{border:1px solid #ccc;padding:.25em .5em;text-align:right;vertical-align:top}
th{background:#f3f3f3}td:first-child,th:first-child{text-align:left;white-space:nowrap}table.text td,table.text th{text-align:left}
td.best,td .best{font-weight:bold;background:#dff0d8}.swatch{display:inline-block;width:.9em;height:.9em;border-radius:2px;margin-right:.35em;vertical-align:-.1em}
figure{margin:1em 0}figure img{max-width:100%;height:auto;border:1px solid #eee}figcaption{font-size:.88em;color:#444}
pre{background:#f7f7f7;padding:.6em;overflow:auto;font-size:.8em}.note{background:#fff8e1;border-left:4px solid #f0ad4e;padding:.3em .7em}
nav a{margin-right:1em}details{margin:.6em 0}
"""


def _h(s):
    return html.escape(str(s), quote=True)


def _html_table(frame, classes="", cell_class=None, raw_cols=()):
    """A table from a frame of text; ``cell_class(row, col) -> class or None``."""
    out = [f'<table class="{_h(classes)}">', "<thead><tr>"]
    out += [f"<th>{_h(c)}</th>" for c in frame.columns]
    out.append("</tr></thead><tbody>")
    for i, row in frame.iterrows():
        out.append("<tr>")
        for c in frame.columns:
            cls = cell_class(i, c) if cell_class else None
            attr = f' class="{cls}"' if cls else ""
            val = row[c] if c in raw_cols else _h(row[c])
            out.append(f"<td{attr}>{val}</td>")
        out.append("</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def _img(path, alt):
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return f'<img src="data:image/png;base64,{data}" alt="{_h(alt)}">'


def render_html(rep):
    """``report.html``: one self-contained page (images as data URIs, inline CSS, no script)."""
    res = rep.res
    m = res.manifest
    folder = res.root / FIGURES
    body = [f"<h1>Comparison report: {_h(res.name)}</h1>"]
    if m.get("description"):
        body.append(f"<p>{_h(m['description'])}</p>")
    body.append(
        '<nav><a href="#study">Study</a><a href="#comparison">Comparison</a><a href="#metrics">Metrics</a>'
        '<a href="#heatmaps">Heat maps</a><a href="#tradeoff">Error vs utilisation</a>'
        '<a href="#time">Time histories</a><a href="#failed">Failed runs</a></nav>'
    )
    body.append(f'<h2 id="study">Study</h2><p>{_h(_study_summary(res))}</p>')
    body += [f'<p class="note">{_h(n)}</p>' for n in res.notes]
    vr = _variant_rows(res)
    vr["variant"] = [f'<span class="swatch" style="background:{res.colours[v]}"></span>{_h(v)}' for v in vr["variant"]]
    body.append("<h3>Variants compared</h3>" + _html_table(vr, "text", raw_cols=("variant",)))
    if res.axes:
        body.append("<h3>Swept axes</h3>" + _html_table(_axes_rows(res), "text"))
    else:
        body.append("<p>No swept axis: every variant is one run or a set of runs with the same parameters.</p>")
    prov = _provenance(res)
    if prov:
        body.append("<h3>Provenance</h3>" + _html_table(pd.DataFrame(prov, columns=["", "value"]), "text"))
    if m.get("spec"):
        body.append(f"<details><summary>Spec (from manifest.json, as TOML)</summary><pre>{_h(spec_toml(m['spec']))}</pre></details>")
    body.append(f'<h2 id="comparison">Comparison of strategies</h2><p>{_h(RANKING_TEXT)} Best values are highlighted.</p>')
    disp = _table_display(rep.table, rep.columns, rep.best, lambda s: s)
    best = rep.best

    def cls(i, c):
        return "best" if disp.loc[i, "variant"] in best.get(c, set()) else None

    disp_html = disp.copy()
    disp_html["variant"] = [f'<span class="swatch" style="background:{res.colours[v]}"></span>{_h(v)}' for v in disp["variant"]]
    body.append(_html_table(disp_html, "comparison", cell_class=cls, raw_cols=("variant",)))
    body += [f'<p class="note">{_h(n)}</p>' for n in rep.missing]
    body.append(_html_all_runs(res))
    for section, title in (("metrics", "Metrics against the swept axes"), ("heatmaps", "Heat maps"), ("tradeoff", "Tracking error against utilisation"), ("time", "Time histories")):
        body.append(f'<h2 id="{section}">{_h(title)}</h2>')
        if section == "time":
            body.append(f"<p>{_h(rep.time_history_how)}</p>")
        body += [f'<p class="note">{_h(n)}</p>' for n in rep.notes.get(section, [])]
        for f in rep.figures:
            if f.section == section:
                body.append(f"<figure>{_img(folder / f.file, f.caption)}<figcaption>{_h(f.caption)}</figcaption></figure>")
        if section == "tradeoff" and rep.tradeoff is not None and len(rep.tradeoff):
            front = [v for v, p in rep.tradeoff.iterrows() if p["pareto"]]
            body.append(f"<p>Pareto front: {_h(', '.join(front) if front else '-')}.</p>")
    body.append('<h2 id="failed">Failed runs</h2>')
    if rep.failed.empty:
        body.append("<p>None: every run ended ok.</p>")
    else:
        f = rep.failed.copy()
        f["message"] = [f"<pre>{_h(msg.strip())}</pre>" for msg in f["message"]]
        body.append(_html_table(f.map(lambda v: v if isinstance(v, str) and v.startswith("<pre>") else _text(v)), "text", raw_cols=("message",)))
        body.append("<ul>" + "".join(f"<li>{_h(n)}</li>" for n in rep.missing) + "</ul>")
    title = f"servoreduce report: {res.name}"
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{_h(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n" + "\n".join(body) + "\n</body>\n</html>\n"
    )


def _html_all_runs(res):
    """Every run with its grid point, status and the table's metrics (collapsed)."""
    cols = table_columns(res.runs)
    seen, metric_cols = set(), []
    for c in cols:
        if c.source not in seen:
            seen.add(c.source)
            metric_cols.append(c)
    rows = []
    order = {v: i for i, v in enumerate(res.variants)}
    runs = res.runs.assign(_o=res.runs["variant"].map(order))
    sort = ["_o", *[a.key for a in res.axes]]
    runs = runs.sort_values(sort, kind="stable", key=_sort_key)
    for _, r in runs.iterrows():
        row = {"run_id": r["run_id"], "variant": r["variant"]}
        if r["label"] and not r["variant"].startswith(r["label"] + ":"):
            row["label"] = r["label"]
        for a in res.axes:
            row[a.name] = a.ticks[a.values.index(_clean(r[a.key]))]
        row["status"] = r["status"]
        for c in metric_cols:
            row[f"{c.metric.title.format(j=c.j)} ({c.metric.unit})"] = fmt(_clean(r[c.source]) * c.metric.scale if _clean(r[c.source]) is not None else None)
        rows.append(row)
    frame = pd.DataFrame(rows).fillna("")
    return f"<details><summary>Every run ({len(frame)}), values as in runs.parquet in the table's units</summary>{_html_table(frame)}</details>"


def build_report(root):
    """Regenerate ``report.html``, ``report.md`` and ``figures/`` of a results folder.

    Parameters
    ----------
    root : path-like
        A results folder with ``runs.parquet`` (as written by ``servoreduce run``).

    Returns
    -------
    dict
        Paths: ``html``, ``md``, ``figures`` (list).
    """
    root = Path(root)
    rep = assemble(root)
    md = root / REPORT_MD
    page = root / REPORT_HTML
    atomic_write_text(md, render_markdown(rep))
    atomic_write_text(page, render_html(rep))
    return {"html": page, "md": md, "figures": [root / FIGURES / f.file for f in rep.figures]}
