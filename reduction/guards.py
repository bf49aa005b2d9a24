"""Guards of the strategy contract: arrays handed to a strategy read-only, parameters of their kind and range."""

from __future__ import annotations

import numbers
import traceback

import numpy as np

from dynamics.errors import StrategyError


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


def range_mismatch(value, bounds):
    """What a number ``value`` should be, given its parameter's ``bounds = (low, high)``; empty if it is within.

    A number is within if it is finite and ``low <= value <= high`` (either
    bound may be infinite: ``(0.0, inf)`` is "a finite number >= 0"); a bool is no number.
    """
    low, high = bounds
    number = isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)
    if number and np.isfinite(value) and low <= value <= high:
        return ""
    if np.isfinite(low) and np.isfinite(high):
        return f"a finite number in [{low:g}, {high:g}]"
    if np.isfinite(low):
        return f"a finite number >= {low:g}"
    return f"a finite number <= {high:g}" if np.isfinite(high) else "a finite number"


def last_frame(exc):
    """``file:line`` of the innermost frame of ``exc``'s traceback (where it was raised), ``""`` if none."""
    frames = traceback.extract_tb(exc.__traceback__)
    if not frames:
        return ""
    return f"{frames[-1].filename.rsplit('/', 1)[-1]}:{frames[-1].lineno}"


def raised(name, method, exc):
    """The message of a strategy's failure: ``strategy 'x' reset() raised ValueError: bad (at plugin.py:12)``."""
    where, method = last_frame(exc), f"{method} " if method else ""
    return f"strategy {name!r} {method}raised {type(exc).__name__}: {exc}" + (f" (at {where})" if where else "")


def typed_arrays(red, where):
    """``held`` (bool), ``values`` and ``S`` (float) of a strategy's :class:`~reduction.base.Reduction` ``red``.

    Raises
    ------
    StrategyError
        Prefixed by ``where``, if ``held`` is not boolean, ``values`` or
        ``S`` not real numbers (strings, complex, ragged lists), or
        ``info`` not a dict.
    """
    held = np.asarray(red.held)
    if held.dtype != np.bool_:
        raise StrategyError(f"{where}: held must be booleans, got dtype {held.dtype}")
    try:
        values, S = np.asarray(red.values), np.asarray(red.S)
    except (TypeError, ValueError) as exc:  # ragged lists
        raise StrategyError(f"{where}: values and S must be arrays of numbers ({exc})") from None
    for name, arr in (("values", values), ("S", S)):
        if arr.dtype.kind not in "biuf":
            raise StrategyError(f"{where}: {name} must be real numbers, got dtype {arr.dtype}")
    if not isinstance(red.info, dict):
        raise StrategyError(f"{where}: info must be a dict, got {type(red.info).__name__}")
    return held, values.astype(float), S.astype(float)
