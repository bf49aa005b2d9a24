"""Reading the Markdown tables of a report back."""

import re

import pandas as pd


def md_table(text, first_header, having=""):
    """The Markdown table whose first header cell is ``first_header`` (and whose header has ``having``)."""
    lines = text.splitlines()
    start = next(
        i for i, x in enumerate(lines) if re.match(rf"^\|\s*{re.escape(first_header)}\s*\|", x) and having in x
    )
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]])
    return pd.DataFrame(rows[2:], columns=rows[0])


def num(cell):
    return float(cell.strip("*"))
