"""report.md and report.html render one section list: same sections, order, table cells, marks and figures.

Both files are parsed back independently (the Markdown's headings and pipe
tables, the HTML with :class:`html.parser.HTMLParser`) and compared.
"""

import html.parser
import re
from pathlib import Path

import pandas as pd
import pytest

from studies import report as rp
from studies.report.markdown import MAX_WIDTH

HEADING = re.compile(r'^(#{2,3}) (.+) <a id="([^"]+)"></a>$')
FIGURE = re.compile(r"^!\[(.*)\]\((.+)\)$")


def _md_row(line):
    cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
    return cells


def _unbold(cell):
    """A cell's text and whether its value (before a `` ± `` spread) is bold."""
    value, pm, spread = cell.partition(" ± ")
    bold = len(value) > 4 and value.startswith("**") and value.endswith("**")
    return (value[2:-2] + pm + spread, True) if bold else (cell, False)


def _md_part(lines):
    """A pipe table (header, delimiter, rows) as (columns, rows, marks)."""
    header = _md_row(lines[0])
    rows, marks = [], set()
    for k, line in enumerate(lines[2:]):
        cells = []
        for c, cell in zip(header, _md_row(line)):
            text, bold = _unbold(cell)
            cells.append(text)
            if bold:
                marks.add((k, c))
        rows.append(tuple(cells))
    return header, rows, marks


def _join(parts):
    """Parts of a table split to fit the page: consecutive parts listing the same first column are one table."""
    tables = []
    for header, rows, marks, adjacent in parts:
        last = tables[-1] if tables else None
        if adjacent and last and last[0][0] == header[0] and [r[0] for r in last[1]] == [r[0] for r in rows]:
            new = [i for i, c in enumerate(header) if c not in last[0]]
            last[0].extend(header[i] for i in new)
            last[1][:] = [tuple(a) + tuple(b[i] for i in new) for a, b in zip(last[1], rows)]
            last[2].update((k, c) for k, c in marks if c in {header[i] for i in new})
        else:
            tables.append((list(header), list(rows), set(marks)))
    return [(tuple(h), tuple(r), frozenset(m)) for h, r, m in tables]


def parse_markdown(text):
    """``[(id, title, level, tables, figures)]`` of a ``report.md``; tables as (columns, rows, marks)."""
    sections, lines, i, fenced = [], text.splitlines(), 0, None
    parts, previous = [], None
    while i < len(lines):
        line = lines[i]
        if fenced is None and line.startswith("```"):
            fenced = re.match("`+", line).group(0)  # closed by a line of the same backticks alone
        elif fenced is not None and line.strip() == fenced:
            fenced = None
        elif fenced is not None:
            pass
        elif m := HEADING.match(line):
            if sections:
                sections[-1][3].extend(_join(parts))
            parts, previous = [], None
            sections.append((m.group(3), m.group(2), len(m.group(1)), [], []))
        elif line.startswith("|"):
            j = i
            while j < len(lines) and lines[j].startswith("|"):
                j += 1
            parts.append((*_md_part(lines[i:j]), previous == "table"))
            previous, i = "table", j
            continue
        elif (m := FIGURE.match(line)) and sections:
            sections[-1][4].append((m.group(2), m.group(1)))
        if line.strip():
            previous = "text"
        i += 1
    if sections:
        sections[-1][3].extend(_join(parts))
    return [(s, t, lv, tuple(tb), tuple(f)) for s, t, lv, tb, f in sections]


class _Page(html.parser.HTMLParser):
    """Sections (h2/h3 with an id), their tables (cells' text, best cells) and figures (alt text)."""

    def __init__(self):
        super().__init__()
        self.sections, self.heading, self.table, self.cell, self.best = [], None, None, None, False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag in ("h2", "h3") and "id" in a:
            self.sections.append([a["id"], "", int(tag[1]), [], []])
            self.heading = tag
        elif tag == "table":
            self.table = {"head": [], "rows": [], "marks": set()}
        elif tag == "tr" and self.table is not None:
            self.table["rows"].append([])
        elif tag in ("td", "th") and self.table is not None:
            self.cell, self.best = "", "best" in (a.get("class") or "").split()
        elif tag == "img" and self.sections:
            self.sections[-1][4].append(a.get("alt", ""))

    def handle_endtag(self, tag):
        if tag == self.heading:
            self.heading = None
        elif tag in ("td", "th") and self.cell is not None:
            row = self.table["rows"][-1]
            if self.best:
                self.table["marks"].add((len(self.table["rows"]) - 2, len(row)))
            row.append(self.cell)
            self.cell = None
        elif tag == "table" and self.table is not None:
            head, *rows = self.table["rows"]
            marks = frozenset((k, head[n]) for k, n in self.table["marks"])
            self.sections[-1][3].append((tuple(head), tuple(map(tuple, rows)), marks))
            self.table = None

    def handle_data(self, data):
        if self.heading:
            self.sections[-1][1] += data
        elif self.cell is not None:
            self.cell += data


def parse_html(text):
    """``[(id, title, level, tables, figure captions)]`` of a ``report.html``."""
    page = _Page()
    page.feed(text)
    return [(s, t, lv, tuple(tb), tuple(f)) for s, t, lv, tb, f in page.sections]


def assert_same(md_text, html_text):
    """The two renderings agree section by section; returns the parsed Markdown."""
    md, page = parse_markdown(md_text), parse_html(html_text)
    assert [s[:3] for s in md] == [s[:3] for s in page]  # ids, titles, levels, in order
    for a, b in zip(md, page):
        assert a[3] == b[3], a[0]  # every table: header, cells, marked cells
        assert [caption for _, caption in a[4]] == list(b[4]), a[0]
    return md


def test_the_written_report_md_and_html_agree(small):
    md = assert_same((small / "report.md").read_text(), (small / "report.html").read_text())
    ids = [s[0] for s in md]
    assert ids[:3] == ["comparison", "ranks", "verdict"] and ids[-3:] == ["failed", "provenance", "runs"]
    assert {"variants", "axes", "provenance", "comparison", "ranks", "metrics", "time"} <= set(ids)
    tables = {s[0]: s[3] for s in md}
    columns, rows, marks = tables["comparison"][0]
    assert len(columns) > 10 and len(rows) == 4 and marks  # a split table, joined back, with its best cells
    assert len(tables["runs"][0][1]) == 16 and len(tables["failed"][0][1]) == 2
    assert sum(len(s[4]) for s in md) == len(list((small / "figures").glob("*.png")))


def _document(cell="1.5", root=Path(".")):
    values = {f"column {k}": [cell, "2"] for k in range(12)}
    wide = pd.DataFrame({"variant": ["a", "b|c"], "rank": ["1", "1"], **values})
    sections = (
        rp.Section("one", "First", paragraphs=("Some `code` and **bold**.",), items=("`a` and `b|c` tie.",)),
        rp.Section("two", "Second", 3, tables=(rp.Table.of(wide, marks={(0, "column 3")}, keep=2, numeric=True),)),
        rp.Section("three", "Third", notes=("A note.",), details=(rp.Details("Spec", "x = 1\n```\ny = 2", "toml"),)),
        rp.Section("four", "Fourth", tables=(rp.Table.of(wide.iloc[:, :3], collapsed="folded", sortable=True),)),
    )
    return rp.Document("synthetic", ("Intro.",), sections, root)


def test_one_document_renders_the_same_in_both_and_a_difference_is_caught():
    doc = _document()
    md_text, html_text = rp.render_markdown(doc), rp.render_html(doc)
    md = assert_same(md_text, html_text)
    assert [s[0] for s in md] == ["one", "two", "three", "four"]
    columns, rows, marks = md[1][3][0]
    assert columns == doc.sections[1].tables[0].columns and rows[1][0] == "b|c" and marks == {(0, "column 3")}
    table_lines = [x for x in md_text.splitlines() if x.startswith("|")]
    assert md_text.count("| variant") >= 2 and max(map(len, table_lines)) <= MAX_WIDTH  # split to fit
    assert "<code>code</code>" in html_text and "<strong>bold</strong>" in html_text
    assert "x = 1\n```\ny = 2\n````" in md_text  # a fence longer than the text's backticks
    assert '<details><summary>folded</summary><table class="text sortable">' in html_text
    with pytest.raises(AssertionError):  # one cell differs: the comparison sees it
        assert_same(rp.render_markdown(_document(cell="1.6")), html_text)
    with pytest.raises(AssertionError):  # a section left out
        assert_same(md_text, rp.render_html(rp.Document("synthetic", (), doc.sections[1:], doc.root)))
