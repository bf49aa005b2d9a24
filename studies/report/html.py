"""``report.html``: the report's :class:`~studies.report.sections.Document` as one self-contained page.

Images are data URIs, the CSS and one script are inline, and nothing is
fetched from the network.

The script (:data:`SORT_SCRIPT`) makes the tables of class ``sortable``
sortable by clicking a header (numbers by value, text after them) and keeps
the order in the address (``#sort=<table>.<column>[.desc]``, 0-based), so a
sorted view can be linked; without script the page reads the same.
"""

from __future__ import annotations

import base64
import html
import re

from .sections import Table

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


def _h(s):
    return html.escape(str(s), quote=True)


def _inline(text):
    """Escaped text with Markdown's ``code`` and **bold** as HTML."""
    text = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", _h(text))
    return re.sub(r"`(.+?)`", r"<code>\1</code>", text)


def html_table(t: Table):
    """A :class:`~studies.report.sections.Table` as HTML: classes, swatches, hover texts, best cells."""
    classes = " ".join(["comparison" if t.numeric else "text"] + (["sortable"] if t.sortable else []))
    out = [f'<table class="{classes}">', "<thead><tr>"]
    out += [f"<th>{_h(c)}</th>" for c in t.columns]
    out.append("</tr></thead><tbody>")
    for k, row in enumerate(t.rows):
        out.append("<tr>")
        for n, (c, val) in enumerate(zip(t.columns, row)):
            attr = ' class="best"' if (k, c) in t.marks else ""
            if t.hover and n:
                attr += f' title="{_h(row[0])} · {_h(c)}"'
            cell = _h(val)
            if n == 0 and t.swatches is not None:
                cell = f'<span class="swatch" style="background:{_h(t.swatches[k])}"></span>{cell}'
            out.append(f"<td{attr}>{cell}</td>")
        out.append("</tr>")
    out.append("</tbody></table>")
    table = "".join(out)
    return table if t.collapsed is None else f"<details><summary>{_h(t.collapsed)}</summary>{table}</details>"


def _img(path, alt):
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img src="data:image/png;base64,{data}" alt="{_h(alt)}">'


def _section(s, root):
    """A section: heading with its id, then its blocks in the order of :class:`~studies.report.sections.Section`."""
    body = [f'<h{s.level} id="{_h(s.id)}">{_h(s.title)}</h{s.level}>']
    body += [f"<p>{_inline(p)}</p>" for p in s.paragraphs]
    body += [html_table(t) for t in s.tables]
    if s.items:
        body.append("<ul>" + "".join(f"<li>{_inline(x)}</li>" for x in s.items) + "</ul>")
    body += [f'<p class="note">{_inline(n)}</p>' for n in s.notes]
    for f in s.figures:
        body.append(f"<figure>{_img(root / f.file, f.caption)}<figcaption>{_h(f.caption)}</figcaption></figure>")
    for d in s.details:
        body.append(f"<details><summary>{_h(d.summary)}</summary><pre>{_h(d.text)}</pre></details>")
    return body


def render_html(doc):
    """``report.html``: a :class:`~studies.report.sections.Document` as one self-contained page.

    Images are data URIs, the CSS and one script (:data:`SORT_SCRIPT`) are
    inline, nothing is fetched.  The script makes the tables of class
    ``sortable`` sortable by clicking a header (numbers by value, text after
    them) and keeps the order in the address (``#sort=<table>.<column>[.desc]``,
    0-based), so a sorted view can be linked; without script the page reads
    the same.  A navigation bar links the sections (level 2).
    """
    body = [f"<h1>{_h(doc.title)}</h1>"]
    body += [f"<p>{_inline(p)}</p>" for p in doc.intro]
    links = "".join(f'<a href="#{_h(s.id)}">{_h(s.title)}</a>' for s in doc.sections if s.level == 2)
    body.append(f"<nav>{links}</nav>")
    for s in doc.sections:
        body += _section(s, doc.root)
    title = f"servoreduce report: {doc.name}"
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{_h(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
        + "\n".join(body)
        + f"\n<script>\n{SORT_SCRIPT}\n</script>\n</body>\n</html>\n"
    )
