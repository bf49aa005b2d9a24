"""Guards of the strategy contract: arrays handed to a strategy read-only, parameters of their default's kind."""

from __future__ import annotations

import numbers

import numpy as np


def read_only(record):
    """Replace each array field of a frozen dataclass ``record`` by a read-only view of it."""
    for name, value in vars(record).items():
        if isinstance(value, np.ndarray) and value.flags.writeable:
            view = value.view()
            view.flags.writeable = False
            object.__setattr__(record, name, view)


def kind_mismatch(default, value):
    """What ``value`` should be, given the kind of its parameter's ``default``; empty if it is of that kind.

    A bool default takes bools; a number default numbers that are not NaN (an
    integer default integers); a string default strings; a list default lists
    or tuples.  Other defaults (None, objects) take anything: the strategy checks.
    """
    if isinstance(default, bool):
        return "" if isinstance(value, bool | np.bool_) else "true or false"
    if isinstance(default, numbers.Integral):
        ok = isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)
        return "" if ok else "an integer"
    if isinstance(default, numbers.Real):
        ok = isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_) and not np.isnan(value)
        return "" if ok else "a number"
    if isinstance(default, str):
        return "" if isinstance(value, str) else "a string"
    if isinstance(default, list | tuple):
        return "" if isinstance(value, list | tuple) else "a list"
    return ""
