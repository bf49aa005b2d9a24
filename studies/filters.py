"""``--filter KEY=V1,V2``: the runs of a study whose run-matrix column ``KEY`` takes one of the values.

``KEY`` is a column as ``servoreduce validate`` prints it (``strategy``,
``label``, ``limits``, ``trajectory.speed``, ``strategy_params.mode``, ...);
several filters must all hold.
"""

from __future__ import annotations

import math

from dynamics.errors import SpecError

from .runner import flat_parameters


def _matches(value, wanted):
    """Whether a run-matrix cell equals one of the wanted texts (numbers compared as numbers)."""
    for w in wanted:
        if str(value) == w:
            return True
        try:
            if isinstance(value, (int, float)) and math.isclose(float(value), float(w), rel_tol=1e-12, abs_tol=0.0):
                return True
        except ValueError:
            continue
    return False


def parse_filters(filters):
    """``["strategy=qp,seed", "limits=0.03"]`` -> ``{"strategy": ["qp", "seed"], "limits": ["0.03"]}``."""
    out = {}
    for item in filters:
        key, sep, values = item.partition("=")
        wanted = [v.strip() for v in values.split(",") if v.strip()]
        if not sep or not key.strip() or not wanted:
            raise SpecError(f"--filter {item!r}: expected KEY=VALUE[,VALUE...], e.g. strategy=qp,seed")
        out.setdefault(key.strip(), []).extend(wanted)
    return out


def select(scenarios, filters):
    """The scenarios whose run-matrix columns match every filter (see the module text).

    Raises
    ------
    SpecError
        A key no run has (the known keys listed), or no run left.
    """
    wanted = parse_filters(filters)
    if not wanted:
        return list(scenarios)
    flats = [flat_parameters(s) for s in scenarios]
    known = sorted({k for f in flats for k in f})
    for key in wanted:
        if key not in known:
            raise SpecError(f"--filter {key}: no such run parameter; expected one of {known}")
    kept = [s for s, f in zip(scenarios, flats) if all(_matches(f.get(k), v) for k, v in wanted.items())]
    if not kept:
        shown = "; ".join(f"{k}={','.join(v)}" for k, v in wanted.items())
        raise SpecError(f"--filter {shown}: matches none of the {len(scenarios)} runs")
    return kept
