"""Stored values normalised for comparison, and their display text."""

from __future__ import annotations

import math

import numpy as np


def clean(v):
    """A stored value normalised for comparisons and display (NaN/None -> None)."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return None
    if isinstance(v, np.generic):
        return v.item()
    return v


def text(v):
    """Display text of a parameter value: ``-`` for missing, floats by ``%g``."""
    v = clean(v)
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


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


def sort_key(col):
    """Sort key of a column of axis values: missing values last, mixed types by their text."""
    if col.dtype != object:
        return col
    return col.map(lambda x: (x is None, x if isinstance(x, (int, float)) else math.inf, text(x)))


#: Relative difference within which two values tie even where their shown digits differ (1.18499... and 1.18500...).
REL_TIE = 1e-9


def shown_value(v):
    """A value as the report shows it (:func:`fmt`, 3 significant digits) as a number; missing is ``inf``.

    Two values tie when their shown values are equal (or they agree within
    :data:`REL_TIE`, :func:`same`): the report never names one of them
    better than the other.
    """
    s = fmt(v)
    return math.inf if s in ("-", "inf") else float(s)


def same(a, b):
    """Whether two values tie: equal as shown, or within a relative :data:`REL_TIE` (missing never ties)."""
    if fmt(a) == "-" or fmt(b) == "-":
        return False
    if shown_value(a) == shown_value(b):
        return True
    try:
        a, b = float(a), float(b)
    except (TypeError, ValueError):
        return False
    return math.isfinite(a) and math.isfinite(b) and abs(a - b) <= REL_TIE * max(abs(a), abs(b))


def tie_values(values):
    """``values`` (a Series) as the numbers ranks compare: shown values, ties (:func:`same`) made equal.

    Sorted ascending, a value that ties with the one before it takes that
    one's number, so ``1.1849999999`` and ``1.1850000001`` rank as one value
    though they are shown as ``1.18`` and ``1.19``; missing values are ``inf``.
    """
    out = values.map(shown_value).astype(float)
    order = sorted((k for k in values.index if fmt(values[k]) != "-"), key=lambda k: float(values[k]))
    for prev, k in zip(order, order[1:]):
        if same(values[prev], values[k]):
            out[k] = out[prev]
    return out


def ties_first(values):
    """The labels of ``values`` (a Series, lower is better) that tie with the lowest (:func:`same`).

    Parameters
    ----------
    values : pandas.Series
        Missing values never tie with a present one.

    Returns
    -------
    list
        The labels in the order of ``values``; empty if ``values`` is.

    Examples
    --------
    >>> import pandas as pd
    >>> ties_first(pd.Series({"a": 4.7345, "b": 4.731, "c": 4.74}))
    ['a', 'b']
    >>> ties_first(pd.Series({"a": 1.1849999999, "b": 1.1850000001, "c": 2.0}))
    ['a', 'b']
    """
    present = values.dropna()
    if present.empty:
        return []
    lowest = present.astype(float).min()
    return [k for k, v in present.items() if same(v, lowest)]


def tie_text(names, limit=3):
    """A tie as words: ``tie: qp, wls (2)``; more than ``limit`` names: ``tie: lex, qp, wls, ... (9)``.

    One name is returned as it is.
    """
    names = list(names)
    if len(names) == 1:
        return str(names[0])
    shown = ", ".join(map(str, names[:limit])) + (", ..." if len(names) > limit else "")
    return f"tie: {shown} ({len(names)})"
