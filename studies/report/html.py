"""``report.html``: one self-contained page (images as data URIs, inline CSS, one inline script, no network).

The script (:data:`SORT_SCRIPT`) makes the tables of class ``sortable``
sortable by clicking a header (numbers by value, text after them) and keeps
the order in the address (``#sort=<table>.<column>[.desc]``, 0-based), so a
sorted view can be linked; without script the page reads the same.
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

import pandas as pd

from .content import (
    NO_AXIS,
    RANKS_TEXT,
    axes_rows,
    pareto_text,
    provenance_frame,
    ranking_text,
    ranks_display,
    study_summary,
    table_display,
    variant_rows,
)
from .figures import FIGURES
from .score import SCORE
from .spec_toml import spec_toml
from .tables import metric_columns, sorted_runs
from .values import clean, fmt, text
from .verdict import VERDICT_TEXT
from .whole_run import GAP_GRID_TEXT, REPETITION_TEXT, WHOLE_RUN_TEXT, display, gap_display

CSS = "\n".join(
    [
        "",
        (
            'body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,Helvetica,Arial,sans-serif;'
            "max-width:1180px;margin:1.5em auto;padding:0 1em;color:#222;line-height:1.45}"
        ),
        (
            "h1{font-size:1.6em;border-bottom:2px solid #ccc;padding-bottom:.2em}"
            "h2{margin-top:1.8em;border-bottom:1px solid #ddd}"
        ),
        (
            "table{border-collapse:collapse;margin:.6em 0;font-size:.86em}"
            "th,td{border:1px solid #ccc;padding:.25em .5em;text-align:right;vertical-align:top}"
        ),
        (
            "th{background:#f3f3f3}td:first-child,th:first-child{text-align:left;white-space:nowrap}"
            "table.text td,table.text th{text-align:left}"
        ),
        (
            "td.best,td .best{font-weight:bold;background:#dff0d8}"
            ".swatch{display:inline-block;width:.9em;height:.9em;border-radius:2px;margin-right:.35em;vertical-align:-.1em}"
        ),
        (
            "figure{margin:1em 0}figure img{max-width:100%;height:auto;border:1px solid #eee}"
            "figcaption{font-size:.88em;color:#444}"
        ),
        (
            "pre{background:#f7f7f7;padding:.6em;overflow:auto;font-size:.8em}"
            ".note{background:#fff8e1;border-left:4px solid #f0ad4e;padding:.3em .7em}"
        ),
        "nav a{margin-right:1em}details{margin:.6em 0}",
        'table.sortable th{cursor:pointer}table.sortable th[aria-sort="ascending"]::after{content:" \\25B2"}',
        'table.sortable th[aria-sort="descending"]::after{content:" \\25BC"}',
        "",
    ]
)

SORT_SCRIPT = """(function () {
  function key(cell) {
    var m = cell.textContent.replace(/[*\\s]/g, "").match(/^[-+]?(\\d+\\.?\\d*|\\.\\d+)(e[-+]?\\d+)?/i);
    return m ? parseFloat(m[0]) : cell.textContent.trim().toLowerCase();
  }
  function cmp(a, b) {
    if (typeof a === typeof b) return a < b ? -1 : a > b ? 1 : 0;
    return typeof a === "number" ? -1 : 1;
  }
  function sortBy(table, col, desc) {
    var body = table.tBodies[0];
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (r, s) { var c = cmp(key(r.cells[col]), key(s.cells[col])); return desc ? -c : c; });
    rows.forEach(function (r) { body.appendChild(r); });
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th, i) {
      th.setAttribute("aria-sort", i === col ? (desc ? "descending" : "ascending") : "none");
    });
  }
  var tables = document.querySelectorAll("table.sortable");
  function fromAddress() {
    var m = location.hash.match(/^#sort=(\\d+)\\.(\\d+)(\\.desc)?$/);
    if (m && tables[+m[1]] && +m[2] < tables[+m[1]].tHead.rows[0].cells.length) sortBy(tables[+m[1]], +m[2], !!m[3]);
  }
  Array.prototype.forEach.call(tables, function (table, t) {
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th, i) {
      th.title = "click to sort";
      th.addEventListener("click", function () {
        var desc = th.getAttribute("aria-sort") === "ascending";
        history.replaceState(null, "", "#sort=" + t + "." + i + (desc ? ".desc" : ""));
        sortBy(table, i, desc);
      });
    });
  });
  fromAddress();
  window.addEventListener("hashchange", fromAddress);
})();"""

NAV = (
    '<nav><a href="#study">Study</a><a href="#comparison">Comparison</a><a href="#metrics">Metrics</a>'
    '<a href="#heatmaps">Heat maps</a><a href="#tradeoff">Error vs utilisation</a>'
    '<a href="#time">Time histories</a><a href="#failed">Failed runs</a></nav>'
)
SECTIONS = (
    ("metrics", "Metrics against the swept axes"),
    ("heatmaps", "Heat maps"),
    ("tradeoff", "Tracking error against utilisation"),
    ("time", "Time histories"),
)


def _h(s):
    return html.escape(str(s), quote=True)


def _html_table(frame, classes="", cell_class=None, raw_cols=(), names=None):
    """A table from a frame of text; ``cell_class(row, col) -> class or None``.

    ``names`` (one plain text per row) makes each value cell's hover text
    ``name · column``, so a value deep in a wide table says what it is.
    """
    out = [f'<table class="{_h(classes)}">', "<thead><tr>"]
    out += [f"<th>{_h(c)}</th>" for c in frame.columns]
    out.append("</tr></thead><tbody>")
    for k, (i, row) in enumerate(frame.iterrows()):
        out.append("<tr>")
        for n, c in enumerate(frame.columns):
            cls = cell_class(i, c) if cell_class else None
            attr = f' class="{cls}"' if cls else ""
            if names is not None and n:
                attr += f' title="{_h(names[k])} · {_h(c)}"'
            val = row[c] if c in raw_cols else _h(row[c])
            out.append(f"<td{attr}>{val}</td>")
        out.append("</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def _verdict(rep):
    """The verdict list: Markdown's `code` and **bold** as HTML."""
    if not rep.verdict:
        return []
    items = []
    for line in rep.verdict:
        text = _h(line.removeprefix("- "))
        text = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", text)
        items.append("<li>" + re.sub(r"`(.+?)`", r"<code>\1</code>", text) + "</li>")
    return [f'<h2 id="verdict">Verdict</h2><p>{_h(VERDICT_TEXT)}</p><ul>{"".join(items)}</ul>']


def _img(path, alt):
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return f'<img src="data:image/png;base64,{data}" alt="{_h(alt)}">'


def _swatched(res, variants):
    """Variant names with their colour swatch in front (HTML)."""
    return [f'<span class="swatch" style="background:{res.colours[v]}"></span>{_h(v)}' for v in variants]


def _notes(notes):
    return [f'<p class="note">{_h(n)}</p>' for n in notes]


def render_html(rep):
    """``report.html``: one self-contained page (images as data URIs, inline CSS, one inline script, no network).

    The script (:data:`SORT_SCRIPT`) makes the tables of class ``sortable``
    sortable by clicking a header (numbers by value, text after them) and keeps
    the order in the address (``#sort=<table>.<column>[.desc]``, 0-based), so a
    sorted view can be linked; without script the page reads the same.
    """
    res = rep.res
    body = [f"<h1>Comparison report: {_h(res.name)}</h1>"]
    if res.manifest.get("description"):
        body.append(f"<p>{_h(res.manifest['description'])}</p>")
    body.append(NAV)
    body += _verdict(rep)
    body += _study(res)
    body += _comparison(rep)
    body += _figures(rep)
    body += _failed(rep)
    title = f"servoreduce report: {res.name}"
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{_h(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
        + "\n".join(body)
        + f"\n<script>\n{SORT_SCRIPT}\n</script>\n</body>\n</html>\n"
    )


def _study(res):
    """The Study section: summary, notes, variants, axes, provenance, spec."""
    m = res.manifest
    body = [f'<h2 id="study">Study</h2><p>{_h(study_summary(res))}</p>']
    body += _notes(res.notes)
    vr = variant_rows(res)
    vr["variant"] = _swatched(res, vr["variant"])
    body.append("<h3>Variants compared</h3>" + _html_table(vr, "text", raw_cols=("variant",)))
    if res.axes:
        body.append("<h3>Swept axes</h3>" + _html_table(axes_rows(res), "text"))
    else:
        body.append(f"<p>{NO_AXIS}</p>")
    prov = provenance_frame(res)
    if prov is not None:
        body.append("<h3>Provenance</h3>" + _html_table(prov, "text"))
    if m.get("spec"):
        spec = _h(spec_toml(m["spec"]))
        body.append(f"<details><summary>Spec (from manifest.json, as TOML)</summary><pre>{spec}</pre></details>")
    return body


def _comparison(rep):
    """The comparison table (best cells highlighted), notes on what failed runs miss, and every run."""
    res = rep.res
    intro = f"<p>{_h(ranking_text(res))} Best values are highlighted; click a header to sort.</p>"
    body = [f'<h2 id="comparison">Comparison of strategies</h2>{intro}']
    disp = table_display(rep.table, rep.columns, rep.best, lambda s: s, res.score.header, rep.spread)
    best = {c if c != SCORE else res.score.header: v for c, v in rep.best.items()}

    def cls(i, c):
        return "best" if disp.loc[i, "variant"] in best.get(c, set()) else None

    names = list(disp["variant"])
    disp_html = disp.copy()
    disp_html["variant"] = _swatched(res, disp["variant"])
    body.append(_html_table(disp_html, "comparison sortable", cls, ("variant",), names))
    if rep.ranks is not None and len(rep.ranks) > 1:
        ranks = ranks_display(rep.ranks, res.score.header, rep.table)
        body.append(f"<h3>Rank on each metric</h3><p>{_h(RANKS_TEXT)}</p>")
        body.append(_html_table(ranks, "comparison sortable", names=list(ranks["variant"])))
    body += _notes(rep.missing)
    if rep.whole_run is not None:
        body.append(f'<h2 id="whole">Whole runs</h2><p>{_h(WHOLE_RUN_TEXT)}</p>')
        whole = display(rep.whole_run)
        body.append(_html_table(whole, "comparison sortable", names=list(whole["variant"])))
    if rep.gaps is not None:
        frame, best = gap_display(rep.gaps, bold=False)
        marked = set(best)
        body.append(f'<h3 id="gaps">Gap to the bound per grid point</h3><p>{_h(GAP_GRID_TEXT.split(" Bold")[0])}</p>')
        body.append(_html_table(frame, "comparison", cell_class=lambda i, c: "best" if (i, c) in marked else None))
    if rep.repetitions is not None:
        body.append(f'<h2 id="repetitions">Repetitions</h2><p>{_h(REPETITION_TEXT)}</p>')
        body.append(_html_table(display(rep.repetitions), "comparison sortable"))
    body.append(_all_runs(res))
    return body


def _figures(rep):
    """The figure sections, each figure embedded."""
    folder = rep.res.root / FIGURES
    body = []
    for section, title in SECTIONS:
        body.append(f'<h2 id="{section}">{_h(title)}</h2>')
        if section == "time":
            body.append(f"<p>{_h(rep.time_history_how)}</p>")
        body += _notes(rep.notes.get(section, []))
        for f in rep.figures:
            if f.section == section:
                image = _img(folder / f.file, f.caption)
                body.append(f"<figure>{image}<figcaption>{_h(f.caption)}</figcaption></figure>")
        if section == "tradeoff" and pareto_text(rep):
            body.append(f"<p>{_h(pareto_text(rep))}</p>")
    return body


def _failed(rep):
    """The failed runs with their whole messages."""
    body = ['<h2 id="failed">Failed runs</h2>']
    if rep.failed.empty:
        body.append("<p>None: every run ended ok.</p>")
        return body
    f = rep.failed.copy()
    f["message"] = [f"<pre>{_h(msg.strip())}</pre>" for msg in f["message"]]
    cells = f.map(lambda v: v if isinstance(v, str) and v.startswith("<pre>") else text(v))
    body.append(_html_table(cells, "text", raw_cols=("message",)))
    body.append("<ul>" + "".join(f"<li>{_h(n)}</li>" for n in rep.missing) + "</ul>")
    return body


def _all_runs(res):
    """Every run with its grid point, status and the table's metrics (collapsed)."""
    metric_cols = metric_columns(res.runs)
    rows = []
    for _, r in sorted_runs(res, res.runs).iterrows():
        row = {"run_id": r["run_id"], "variant": r["variant"]}
        if r["label"] and not r["variant"].startswith(r["label"] + ":"):
            row["label"] = r["label"]
        for a in res.axes:
            row[a.name] = a.ticks[a.values.index(clean(r[a.key]))]
        row["status"] = r["status"]
        for c in metric_cols:
            value = clean(r[c.source])
            row[c.label] = fmt(value * c.metric.scale if value is not None else None)
        rows.append(row)
    frame = pd.DataFrame(rows).fillna("")
    summary = f"Every run ({len(frame)}), values as in runs.parquet in the table's units"
    return f"<details><summary>{summary}</summary>{_html_table(frame, 'sortable')}</details>"
