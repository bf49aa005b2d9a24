"""Reading the Markdown tables of a report back."""

import re

import pandas as pd


def _read(lines, start):
    """The table starting at ``lines[start]``: (frame, index of the first line after it)."""
    rows = []
    i = start
    while i < len(lines) and lines[i].startswith("|"):
        rows.append([c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", lines[i].strip())[1:-1]])
        i += 1
    return pd.DataFrame(rows[2:], columns=rows[0]), i


def md_table(text, first_header, having=""):
    """The Markdown table whose first header cell is ``first_header`` (and whose header has ``having``).

    A table the report split to fit the page (consecutive tables starting
    with the same leading columns, before the next heading) is joined back
    into one frame.
    """
    lines = text.splitlines()
    start = next(
        i for i, x in enumerate(lines) if re.match(rf"^\|\s*{re.escape(first_header)}\s*\|", x) and having in x
    )
    frame, i = _read(lines, start)
    while i < len(lines) and not lines[i].startswith("#"):
        if re.match(rf"^\|\s*{re.escape(first_header)}\s*\|", lines[i]):
            part, i = _read(lines, i)
            new = [c for c in part.columns if c not in frame.columns]
            assert list(part[first_header]) == list(frame[first_header]), "a split table's parts list other rows"
            frame = pd.concat([frame, part[new]], axis=1)
        elif lines[i].strip():
            break  # text after the table: it ended
        else:
            i += 1
    return frame


def num(cell):
    return float(cell.strip("*").split(" ± ")[0].strip("*"))


def score_column(frame):
    """The header of the comparison table's score column."""
    return next(c for c in frame.columns if c.startswith("score:"))
