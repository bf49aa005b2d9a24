"""The report as data: a :class:`Document` of :class:`Section` s, built once, rendered twice.

:func:`studies.report.outline.document` builds the document from the
stored results; :func:`studies.report.markdown.render_markdown` and
:func:`studies.report.html.render_html` only render it, so ``report.md``
and ``report.html`` have the same sections, in the same order, with the
same text and the same table cells.  What a renderer adds is presentation
alone: the HTML's colour swatches, hover texts, highlighted best cells,
sortable headers and navigation bar; the Markdown's bold best cells and
tables split at :data:`studies.report.markdown.MAX_WIDTH` characters.

Text (paragraphs, items, notes) may use Markdown's inline ```code``` and
``**bold**``, which the HTML renders as ``<code>`` and ``<strong>``;
table cells are plain text.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd


@dataclass(frozen=True)
class Table:
    """A table of text cells and how it is marked.

    Attributes
    ----------
    columns : tuple of str
        Header cells.
    rows : tuple of tuple of str
        Body cells, one tuple per row (as many cells as ``columns``).
    marks : frozenset of (int, str)
        ``(row position, column)`` of the best cells (bold in Markdown,
        highlighted in HTML).
    keep : int
        Leading columns repeated in every part of a Markdown table split to
        fit the page (the variant, its rank).
    numeric : bool
        Values right-aligned (HTML); else a table of text.
    sortable : bool
        Sortable by a click on a header (HTML).
    hover : bool
        Each value cell's hover text names its row (the first cell) and
        column (HTML).
    swatches : tuple of str or None
        A colour per row, drawn before the first cell (HTML).
    collapsed : str or None
        Shown folded under this summary (``<details>`` in both documents).
    """

    columns: tuple
    rows: tuple
    marks: frozenset = frozenset()
    keep: int = 1
    numeric: bool = False
    sortable: bool = False
    hover: bool = False
    swatches: tuple | None = None
    collapsed: str | None = None

    @classmethod
    def of(cls, frame, **how):
        """A :class:`Table` of a frame of text cells (its index is left out).

        ``how`` sets the other fields; ``marks`` may be any iterable.
        """
        how["marks"] = frozenset(how.get("marks", ()))
        if how.get("swatches") is not None:
            how["swatches"] = tuple(how["swatches"])
        rows = tuple(tuple(str(x) for x in r) for r in frame.itertuples(index=False, name=None))
        return cls(tuple(str(c) for c in frame.columns), rows, **how)

    def frame(self):
        """The cells as a :class:`pandas.DataFrame` (the marks left out)."""
        return pd.DataFrame(list(self.rows), columns=list(self.columns))


@dataclass(frozen=True)
class FigureRef:
    """A figure of a section: its file under the results folder (``figures/pareto.png``) and caption."""

    file: str
    caption: str


@dataclass(frozen=True)
class Details:
    """A folded block of preformatted text (the spec as TOML, a whole error message)."""

    summary: str
    text: str
    language: str = ""


@dataclass(frozen=True)
class Section:
    """One section of the report, rendered as a heading and its blocks in this order.

    Attributes
    ----------
    id : str
        Anchor of the heading (``report.html#comparison``; the same anchor
        in ``report.md``).
    title : str
        Heading text.
    level : int
        2 for a section, 3 for a subsection of the one before.
    paragraphs : tuple of str
        Text, first.
    tables : tuple of Table
        After the paragraphs.
    items : tuple of str
        A bullet list, after the tables.
    notes : tuple of str
        Highlighted remarks, after the items.
    figures : tuple of FigureRef
        After the notes.
    details : tuple of Details
        Last.
    """

    id: str
    title: str
    level: int = 2
    paragraphs: tuple = ()
    tables: tuple = ()
    items: tuple = ()
    notes: tuple = ()
    figures: tuple = ()
    details: tuple = ()


@dataclass(frozen=True)
class Document:
    """The whole report: the study's name, opening paragraphs, sections, and the folder its figures are in."""

    name: str
    intro: tuple
    sections: tuple
    root: Path

    @property
    def title(self):
        """The report's heading."""
        return f"Comparison report: {self.name}"
