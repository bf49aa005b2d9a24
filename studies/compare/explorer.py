"""``explorer.html``: every run of the compared studies in one self-contained page.

The page is one file: the CSS and the script (``explorer.css``,
``explorer.js`` beside this module) inline, the data as two JSON blocks
(``explorer-data``: the table, column by column, text columns as a
dictionary and codes; ``explorer-series``: the drill-down time histories of
:func:`studies.compare.series.run_series`, parsed on the first drill-down).
Nothing is fetched.  In the page: a filter box under each header (text:
a substring, ``=exact``, ``a,b`` for either, ``-`` for missing; numbers:
``<2``, ``>=0.5``, ``1..3``, ``=0.03`` as shown, ``!=0``), a click on a
header sorts (again: descending; missing values last), *group by* any
column lists one row per value (its runs counted, numbers averaged) and a
click on a group filters to it; a click on a run opens its fields and its
time history (``||s||`` and each ``u_j``) drawn as SVG.  Only one page of
:data:`PAGE` rows is in the document at a time, so 10^4 runs open at once.
When the page is ready, the script writes ``performance.now()`` (ms since
navigation started) into ``#load-ms``.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from .problems import RUN_METRICS
from .series import run_series

#: Rows (or groups) of the table in the document at once.
PAGE = 100
EXPLORER_HTML = "explorer.html"
_HERE = Path(__file__).resolve().parent


def explorer_columns(runs, ratios):
    """The explorer's table: one row per run, the columns in display order.

    Parameters
    ----------
    runs : pandas.DataFrame
        :func:`studies.compare.problems.study_runs` of every study, stacked.
    ratios : pandas.DataFrame
        The score's performance ratios, index ``(study, point)``, one column per variant.

    Returns
    -------
    pandas.DataFrame
        ``study``, ``variant``, ``strategy``, ``label`` (where any is set),
        ``status``, ``grid point``, ``score (mm)``, ``ratio to best`` (the
        variant's performance ratio at the point), ``gap to bound`` (where
        any folder has a bound), the run metrics present, the swept axes'
        columns, ``run_id``.
    """
    if not len(ratios):
        ratios = pd.DataFrame(index=pd.MultiIndex.from_tuples([], names=["study", "point"]))
    long = ratios.rename_axis(columns="variant").reset_index().melt(["study", "point"], value_name="ratio")
    lookup = pd.MultiIndex.from_arrays([runs["study"], runs["point"], runs["variant"]])
    ratio = long.set_index(["study", "point", "variant"])["ratio"].reindex(lookup).to_numpy(dtype=float)
    out = pd.DataFrame({"study": runs["study"], "variant": runs["variant"], "strategy": runs["strategy"]})
    if (runs["label"] != "").any():
        out["label"] = runs["label"]
    out["status"] = runs["status"]
    out["grid point"] = runs["point"]
    out["score (mm)"] = runs["score"]
    out["ratio to best"] = np.where(np.isfinite(ratio), ratio, np.nan)
    if runs["gap"].notna().any():
        out["gap to bound"] = runs["gap"]
    for _, header, _ in RUN_METRICS:
        if header in runs and runs[header].notna().any():
            out[header] = runs[header]
    skip = {"study", "variant", "strategy", "label", "status", "point", "reference", "run_id", "score", "gap",
            "bounded", *(h for _, h, _ in RUN_METRICS)}  # fmt: skip
    for c in runs.columns:
        if c not in skip and c not in out:
            out[c] = runs[c]
    out["run_id"] = runs["run_id"]
    return out.reset_index(drop=True)


def _number(x):
    """A JSON number (6 significant digits) or None for a missing or non-finite value."""
    if x is None or isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        return None
    x = float(x)
    return float(f"{x:.6g}") if math.isfinite(x) else None


def _column(name, series):
    """One column of the page's data: ``num``/``int`` values, or ``text`` as a dictionary and codes."""
    values = series.tolist()
    present = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    numeric = bool(present) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present)
    if numeric:
        integral = all(isinstance(v, int) for v in present)
        nums = [None if (v is None or (isinstance(v, float) and math.isnan(v))) else v for v in values]
        return {"name": name, "kind": "int" if integral else "num",
                "values": [int(v) if integral and v is not None else _number(v) for v in nums]}  # fmt: skip
    texts = ["" if v is None or (isinstance(v, float) and math.isnan(v)) else _text(v) for v in values]
    codes, uniques = pd.factorize(pd.Series(texts, dtype=object))
    return {"name": name, "kind": "text", "dict": [str(u) for u in uniques], "codes": codes.tolist()}


def _text(v):
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def _json(data):
    """JSON text safe inside a ``<script>`` element."""
    return json.dumps(data, separators=(",", ":"), allow_nan=False, ensure_ascii=False).replace("</", "<\\/")


def explorer_page(table, series, title):
    """The explorer as HTML text.

    Parameters
    ----------
    table : pandas.DataFrame
        :func:`explorer_columns`.
    series : list
        One entry per row of ``table``: :func:`studies.compare.series.run_series`.
    title : str
        What is explored (the studies' names).
    """
    columns = [_column(c, table[c]) for c in table.columns]
    names = list(table.columns)
    data = {
        "n": len(table),
        "page": PAGE,
        "columns": columns,
        **{k: names.index(c) for k, c in (("study", "study"), ("variant", "variant"), ("point", "grid point"),
                                          ("run_id", "run_id"))},
    }  # fmt: skip
    css = (_HERE / "explorer.css").read_text()
    script = (_HERE / "explorer.js").read_text()
    n_studies = table["study"].nunique()
    how = (
        f"{len(table)} runs of {n_studies} studies. Under each header a filter: text matches a part "
        "(<code>=text</code>: all of it, <code>a,b</code>: either, <code>-</code>: missing); numbers take "
        "<code>&lt;2</code>, <code>&gt;=0.5</code>, <code>1..3</code> or <code>=0.03</code> (as shown). "
        "A click on a header sorts by it (again: descending). <em>Group by</em> shows one row per value with "
        "its runs counted and the numbers averaged; a click on a group keeps its runs. A click on a run "
        "opens its fields and time history (||s|| and each u_j, at most 96 points: each the largest sample "
        "of its stretch of the run)."
    )
    h = html.escape
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>servoreduce explorer: {h(title)}</title>\n<style>\n{css}</style>\n</head>\n<body>\n"
        f'<h1>Runs across studies: {h(title)}</h1>\n<p class="how">{how}</p>\n'
        '<div id="controls">group by <select id="group"><option value="-1">(none)</option></select>'
        '<span id="count"></span> <button type="button" id="prev">previous</button><span id="page"></span>'
        '<button type="button" id="next">next</button><button type="button" id="clear">clear filters</button>'
        "</div>\n"
        '<section id="detail" hidden></section>\n'
        '<table id="runs"><thead><tr id="heads"></tr><tr id="filters"></tr></thead><tbody id="rows"></tbody></table>\n'
        '<p id="loadtime">ready after <output id="load-ms"></output> ms</p>\n'
        f'<script type="application/json" id="explorer-data">{_json(data)}</script>\n'
        f'<script type="application/json" id="explorer-series">{_json(series)}</script>\n'
        f"<script>\n{script}</script>\n</body>\n</html>\n"
    )


def write_explorer(studies, runs, ratios, path, title):
    """Write ``explorer.html`` of the stacked runs; returns its path.

    Parameters
    ----------
    studies : list of studies.compare.load.Study
        Their time series feed the drill-down (read study by study).
    runs : pandas.DataFrame
        :func:`studies.compare.problems.study_runs` of every study, stacked in the order of ``studies``.
    ratios : pandas.DataFrame
        The score's performance ratios.
    path : pathlib.Path
    title : str
    """
    from ..storage import atomic_write_text

    table = explorer_columns(runs, ratios)
    series = []
    for s in studies:
        ids = runs.loc[runs["study"] == s.name, "run_id"].tolist()
        ts = s.res.timeseries(None) if s.res.has_timeseries else None
        series += run_series(ts, ids)
    atomic_write_text(path, explorer_page(table, series, title))
    return path
