"""Naming the variants a report compares, from what the results folder stores.

A variant is the strategy with the parameters that set it apart, e.g.
``qp[backend=clarabel]``; in a study of labelled cases, the case label in
front (``C: seed``).  The names are read from the run rows (``label``,
``strategy`` and the ``strategy_params.*`` columns of ``runs.parquet``,
which hold the parameters the spec set) and from the strategies' defaults
that ``servoreduce run`` records in ``manifest.json`` under
``strategy_defaults``.  The strategies installed now are never asked, so
a stored report does not change when a default changes in the code.

* A strategy whose defaults the manifest records: the parameters set to
  something other than the default are named (``qp`` for the default
  backend, ``qp[backend=clarabel]``).
* One recorded as ``null`` (a strategy from a loose plugin file): every
  parameter set is named.
* One the manifest does not record (a folder written before defaults were
  recorded, or without a manifest): the stored parameters that take more
  than one value among that strategy's runs are named
  (``qp[backend=osqp]``, ``qp[backend=clarabel]``).
"""

from __future__ import annotations

import json
import math

from ..storage import STRATEGY_DEFAULTS
from .values import clean, text

#: Prefix of the ``runs.parquet`` columns holding the strategy parameters a run set.
PARAM_PREFIX = "strategy_params."
_NONFINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def strategy_variant(strategy, params, defaults=None):
    """``name[key=value,...]`` with the parameters that differ from ``defaults``.

    Parameters
    ----------
    strategy : str
    params : dict
        Stored strategy parameters (None/NaN where the run did not set one;
        lists may be JSON text).
    defaults : dict or None
        The strategy's defaults; None shows every parameter set.

    Examples
    --------
    >>> strategy_variant("qp", {"backend": "clarabel"}, {"backend": "osqp", "regularization": 1e-6})
    'qp[backend=clarabel]'
    """
    shown = []
    for key in sorted(params):
        value = _decoded(params[key])
        if value is None:
            continue
        if defaults is not None and key in defaults and _same(value, defaults[key]):
            continue
        shown.append(f"{key}={format_param(value)}")
    return f"{strategy}[{','.join(shown)}]" if shown else strategy


def _decoded(value):
    """A stored parameter value with JSON text (how ``runs.parquet`` stores lists) decoded."""
    value = clean(value)
    if isinstance(value, str) and value[:1] in "[{":
        try:
            return json.loads(value)
        except ValueError:
            pass
    return value


def _same(a, b):
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return math.isclose(a, b, rel_tol=1e-12, abs_tol=0.0) or a == b
    return a == b


def format_param(v):
    """Text of a parameter value in a variant's name (``1e-06``, ``[1,0]``)."""
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list):
        return "[" + ",".join(format_param(x) for x in v) + "]"
    return str(v)


def _from_manifest(v):
    """A value of ``manifest.json`` with non-finite numbers (spelled ``"inf"``, ``"nan"``) as floats."""
    if isinstance(v, str) and v in _NONFINITE:
        return _NONFINITE[v]
    if isinstance(v, list):
        return [_from_manifest(x) for x in v]
    return v


def recorded_defaults(manifest):
    """``{strategy: defaults}`` as ``manifest.json`` records them (None: from a plugin file).

    A strategy missing from the result is not recorded (see the module's
    docstring for how its variants are named).
    """
    recorded = (manifest or {}).get(STRATEGY_DEFAULTS) or {}
    return {name: None if d is None else {k: _from_manifest(x) for k, x in d.items()} for name, d in recorded.items()}


def param_columns(runs):
    """The ``strategy_params.*`` columns of ``runs``, sorted."""
    return sorted(c for c in runs.columns if c.startswith(PARAM_PREFIX))


def _params(row, pcols):
    return {c[len(PARAM_PREFIX) :]: row[c] for c in pcols}


def _varying(runs, strategy, pcols):
    """Parameters whose stored value is not the same in every run of ``strategy``."""
    mine = runs[runs["strategy"] == strategy]
    return [c[len(PARAM_PREFIX) :] for c in pcols if mine[c].map(_key).nunique(dropna=False) > 1]


def _key(v):
    v = _decoded(v)
    return None if v is None else text(v)


def variant_names(runs, manifest):
    """The variant of each run (a list in the order of ``runs``' rows).

    Parameters
    ----------
    runs : pandas.DataFrame
        ``runs.parquet`` with ``label`` (text) and ``strategy`` columns.
    manifest : dict
        ``manifest.json`` ({} if there is none).
    """
    pcols = param_columns(runs)
    recorded = recorded_defaults(manifest)
    varying = {s: _varying(runs, s, pcols) for s in runs["strategy"].unique() if s not in recorded}
    names = []
    for _, row in runs.iterrows():
        s = row["strategy"]
        params = _params(row, pcols)
        if s in recorded:
            v = strategy_variant(s, params, recorded[s])
        else:
            v = strategy_variant(s, {k: params[k] for k in varying[s]}, None)
        names.append(f"{row['label']}: {v}" if row["label"] else v)
    return names


def variant_order(runs, manifest):
    """The variants of ``runs`` (with a ``variant`` column) in report order.

    Labels first, then the spec's order of the strategies, then the variant
    without bracketed parameters before the others, then by name.
    """
    spec = (manifest or {}).get("spec") or {}
    strat_order = {e.get("name"): i for i, e in enumerate(spec.get("strategies", []))}
    first = runs.drop_duplicates("variant")
    keys = {
        r["variant"]: (
            r["label"], strat_order.get(r["strategy"], len(strat_order)), r["strategy"], "[" in r["variant"],
            r["variant"],
        )
        for _, r in first.iterrows()
    }  # fmt: skip
    return tuple(sorted(keys, key=keys.get))


def parameters_text(row, pcols, manifest):
    """Every parameter of a run's strategy, the recorded defaults spelled out: ``key=value, ...`` or ``-``.

    Parameters the manifest does not record defaults for show as stored.
    """
    stored = {c[len(PARAM_PREFIX) :]: clean(row[c]) for c in pcols}
    stored = {k: x for k, x in stored.items() if x is not None}
    defaults = recorded_defaults(manifest).get(row["strategy"]) or {}
    params = {**defaults, **stored}
    return ", ".join(f"{k}={format_param(x) if not isinstance(x, str) else x}" for k, x in params.items()) or "-"


def without_label(variant, label):
    """The strategy part of a variant name: ``"C: seed"`` with label ``"C"`` -> ``"seed"``."""
    return variant.removeprefix(f"{label}: ") if label else variant
