"""``report.md``: the report's :class:`~studies.report.sections.Document` as Markdown, figures linked.

Each heading carries its section's anchor (``## Study <a id="study"></a>``),
the ids ``report.html`` has; best cells are bold; a table wider than
:data:`MAX_WIDTH` is split (:func:`md_table`); a folded table or block is
an HTML ``<details>`` element, which code-hosting sites show folded.
"""

from __future__ import annotations

import html
import re

from .outline import comparison_table
from .tables import SCORE, best_cells, repetition_spread, table_columns
from .tables import comparison_table as comparison_frame

#: Widest a Markdown table may render (characters of a row): what a code-hosting site shows without cutting.
MAX_WIDTH = 120


def comparison_markdown(res):
    """The comparison table as ``report.md`` shows it (best bold), from the stored results alone."""
    table = comparison_frame(res)
    cols = table_columns(res.runs)
    best = best_cells(table, [SCORE] + [c.header for c in cols])
    return markdown_table(comparison_table(res, table, cols, best, repetition_spread(res, table, cols)))


def _md_escape(s):
    return str(s).replace("|", "\\|").replace("\n", " ")


def md_table(frame, keep=1, width=MAX_WIDTH):
    """A frame of text as Markdown tables (pipes escaped, no number parsing), split to fit ``width``.

    A table wider than ``width`` characters is cut into consecutive tables
    of whole columns, each starting with the first ``keep`` columns (the
    variant, its rank, ...), so that every part fits a code-hosting site's
    page; a single column wider than ``width`` stays as it is.

    Parameters
    ----------
    frame : pandas.DataFrame
        Text cells.
    keep : int
        Leading columns repeated in every part.
    width : int
        Widest rendered row (characters).

    Returns
    -------
    str
        The tables, separated by blank lines.
    """
    frame = frame.copy()
    frame.columns = [_md_escape(c) for c in frame.columns]
    for c in frame.columns:
        frame[c] = frame[c].map(_md_escape)
    widths = {c: len(_render(frame[[c]]).splitlines()[0]) - 1 for c in frame.columns}  # "| cell   " without "|"
    head, rest = list(frame.columns[:keep]), list(frame.columns[keep:])
    parts, part = [], []
    for c in rest:
        if part and sum(widths[x] for x in head + part + [c]) + 1 > width:
            parts.append(part)
            part = []
        part.append(c)
    parts.append(part)
    return "\n\n".join(_render(frame[head + p]) for p in parts)


def _render(frame):
    return frame.to_markdown(index=False, disable_numparse=True)


def markdown_table(table):
    """A :class:`~studies.report.sections.Table` as Markdown: marked values bold, split by :func:`md_table`.

    A marked cell's value is bold, a repetition spread after it (``± sd``) is not.
    """
    frame = table.frame()
    for k, c in table.marks:
        value, pm, spread = frame.iloc[k, frame.columns.get_loc(c)].partition(" ± ")
        frame.iloc[k, frame.columns.get_loc(c)] = f"**{value}**{pm}{spread}"  # the value is best, not its spread
    text = md_table(frame, keep=table.keep)
    if table.collapsed is None:
        return text
    return f"<details><summary>{html.escape(table.collapsed)}</summary>\n\n{text}\n\n</details>"


def _fence(text):
    """A code fence longer than every run of backticks in ``text``."""
    return "`" * max(3, 1 + max((len(m) for m in re.findall(r"`+", text)), default=0))


def _section(s):
    lines = [f'{"#" * s.level} {s.title} <a id="{s.id}"></a>', ""]
    for p in s.paragraphs:
        lines += [p, ""]
    for t in s.tables:
        lines += [markdown_table(t), ""]
    if s.items:
        lines += [f"- {x}" for x in s.items] + [""]
    for n in s.notes:
        lines += [f"> {n}", ""]
    for f in s.figures:
        lines += [f"![{f.caption}]({f.file})", "", f"*{f.caption}*", ""]
    for d in s.details:
        fence = _fence(d.text)
        lines += [f"<details><summary>{html.escape(d.summary)}</summary>", "", fence + d.language, d.text, fence, "",
                  "</details>", ""]  # fmt: skip
    return lines


def render_markdown(doc):
    """``report.md``: a :class:`~studies.report.sections.Document` as Markdown (text)."""
    lines = [f"# {doc.title}", ""]
    for p in doc.intro:
        lines += [p, ""]
    for s in doc.sections:
        lines += _section(s)
    return "\n".join(lines).rstrip() + "\n"
