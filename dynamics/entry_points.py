"""Installed plugins: the entry points of a group, loaded once, their failures kept with the reason.

Shared by the strategy registry (:mod:`reduction.registry`, group
``servoreduce.strategies``) and the estimators (:mod:`dynamics.estimators`,
group ``servoreduce.estimators``).
"""

from __future__ import annotations

from importlib import metadata


def load_entry_points(group, base, register, unavailable):
    """Register every class of entry-point ``group`` that subclasses ``base``.

    Parameters
    ----------
    group : str
    base : type
    register : callable
        ``register(cls, origin)``; returns why it refused the class, or None.
    unavailable : dict
        ``{name: reason}``, filled with the entry points that failed to load
        or to register (a broken package must not break the CLI).
    """
    for ep in metadata.entry_points(group=group):
        origin = f"entry point {ep.value}"
        try:
            obj = ep.load()
        except Exception as exc:  # a broken package must not break the CLI
            unavailable[ep.name] = f"{origin}: {type(exc).__name__}: {exc}"
            continue
        ok = isinstance(obj, type) and issubclass(obj, base)
        why = register(obj, origin) if ok else f"not a {base.__name__} subclass"
        if why:
            unavailable[ep.name] = f"{origin}: {why}"
