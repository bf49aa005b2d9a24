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


def shown_value(v):
    """A value as the report shows it (:func:`fmt`, 3 significant digits) as a number; missing is ``inf``.

    Two values tie when their shown values are equal: the report never names
    one of them better than the other.
    """
    s = fmt(v)
    return math.inf if s in ("-", "inf") else float(s)


def ties_first(values):
    """The labels of ``values`` (a Series, lower is better) that tie with the lowest, as shown.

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
    """
    shown = values.map(shown_value)
    if shown.empty:
        return []
    return list(shown.index[shown == shown.min()])
