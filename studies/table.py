"""The run matrix ``servoreduce validate`` prints, as plain text, without pandas.

It prints what ``pandas.DataFrame(rows)[varying].head(n).to_string(index=False)``
printed (pandas 3: column types inferred from the values, floats with six
decimals and their trailing zeros trimmed alike, exponents when a value would
show as 0, numeric headers one space wider), and picks the columns as
``frame[c].astype(str).nunique() > 1`` did; ``tests/studies/test_table.py``
compares the two.  Importing pandas (and pyarrow with it) took longer than
the rest of ``validate``.
"""

from __future__ import annotations

import math
import re

#: A key a row does not have (pandas: NaN).
MISSING = object()
#: Always shown, varying or not.
ALWAYS = ("run_id", "label")
_DIGITS = 6  # pandas' display.precision
_DECIMAL = re.compile(r"^\s*[+-]?[0-9]+\.[0-9]*$")
_INT64 = 2**63


def varying_columns(rows):
    """The columns of ``rows`` (dicts, keys in order of first appearance) that take two values or more, and ALWAYS."""
    columns = _columns(rows)
    return [c for c, values in columns.items() if c in ALWAYS or len(_distinct(values)) > 1]


def run_matrix(rows, columns, n_rows):
    """``columns`` of the first ``n_rows`` rows (``rows[:n_rows]``) as a right-justified text table.

    Column types are inferred from all the rows, the formats from the rows shown.
    """
    every = _columns(rows)
    shown = rows[:n_rows]
    if not shown:
        return f"Empty DataFrame\nColumns: [{', '.join(columns)}]\nIndex: []"
    texts = []
    for c in columns:
        kind = _kind(every[c])
        cells = _format(every[c][: len(shown)], kind)
        header = (" " if kind in ("float", "int", "bool") else "") + _escape(str(c))
        width = max(len(header), *map(len, cells))
        texts.append([s.rjust(width) for s in (header, *cells)])
    return "\n".join(" ".join(line) for line in zip(*texts))


def _columns(rows):
    keys = {}
    for row in rows:
        keys.update(dict.fromkeys(row))
    return {k: [row.get(k, MISSING) for row in rows] for k in keys}


def _is_na(v):
    return v is MISSING or v is None or (isinstance(v, float) and math.isnan(v))


def _kind(values):
    """pandas' column type of ``values``: ``float``, ``int``, ``bool``, ``str`` or ``object``."""
    present = [v for v in values if not _is_na(v)]
    complete = len(present) == len(values)
    if not present:
        return "object" if all(v is None for v in values) else "float"
    if all(isinstance(v, bool) for v in present):
        return "bool" if complete else "object"
    numbers = [v for v in present if isinstance(v, (int, float)) and not isinstance(v, bool)]
    if len(numbers) == len(present):
        if all(isinstance(v, int) for v in numbers):
            if not all(-_INT64 <= v < _INT64 for v in numbers):
                return "object"
            return "int" if complete else "float"
        return "float"
    return "str" if all(isinstance(v, str) for v in present) else "object"


def _distinct(values):
    """The distinct ``astype(str)`` texts of a column, NA left out (``nunique``)."""
    kind = _kind(values)
    return {str(float(v)) if kind == "float" else str(v) for v in values if not _is_na(v)}


def _escape(text):
    return text.replace("\t", r"\t").replace("\n", r"\n").replace("\r", r"\r")


def _format(values, kind):
    """The cells of one column, as pandas formats them (before justification)."""
    if kind == "float":
        return _floats([math.nan if _is_na(v) else float(v) for v in values])
    if kind == "int":
        return [f"{v:d}" for v in values]
    if kind == "bool":
        return [str(v) for v in values]
    if kind == "str":
        return ["NaN" if _is_na(v) else _escape(v) for v in values]
    return [_object_cell(v) for v in values]


def _object_cell(v):
    if v is None:
        return "None"
    if _is_na(v):
        return "NaN"
    if isinstance(v, float):
        text = f"{v: .{_DIGITS}f}".rstrip("0")
        return text + "0" if text.endswith(".") else text
    return _escape(str(v))


def _floats(values):
    """A float column: fixed six decimals trimmed alike, or exponents for tiny (or long and huge) values."""
    cells = _trim_zeros([_float_cell(v, "f") for v in values])
    finite_or_inf = [abs(v) for v in values if not math.isnan(v)]
    too_long = max(map(len, cells)) > _DIGITS + 6
    large = any(a > 1e6 for a in finite_or_inf)
    small = any(0 < a < 10**-_DIGITS for a in finite_or_inf)
    if small or (too_long and large):
        cells = _trim_zeros([_float_cell(v, "e") for v in values])
    return cells


def _float_cell(v, style):
    return "NaN" if math.isnan(v) else f"{v:.{_DIGITS}{style}}"


def _trim_zeros(cells):
    """Trailing zeros trimmed equally from every number with decimals, one left after the point."""
    numbers = [_DECIMAL.match(x) is not None for x in cells]
    if not any(numbers):
        return cells
    while all(x.endswith("0") for x, is_num in zip(cells, numbers) if is_num):
        cells = [x[:-1] if is_num else x for x, is_num in zip(cells, numbers)]
    return [x + "0" if is_num and x.endswith(".") else x for x, is_num in zip(cells, numbers)]
