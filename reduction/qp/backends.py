"""The backends by name: which import, and an instance of one.

Each backend lives in its own module, which imports its library at the top;
a backend whose module does not import is unavailable, with the reason.
Modules are imported on first use: :func:`make_backend` imports only the one
asked for, :func:`available_backends` tries them all (once).
"""

from __future__ import annotations

import importlib

from dynamics.errors import ParameterError

#: ``{name: (module, class)}`` of every backend this package provides.
BACKEND_MODULES = {
    "active-set": ("active_set_backend", "ActiveSetBackend"),
    "osqp": ("osqp_backend", "OSQPBackend"),
    "clarabel": ("clarabel_backend", "ClarabelBackend"),
    "cvxpy": ("cvxpy_backend", "CvxpyBackend"),
    "daqp": ("daqp_backend", "DAQPBackend"),
}

_classes: dict[str, type] = {}
_reasons: dict[str, str] = {}


def _load(name):
    """The class of backend ``name``, or None (reason in ``_reasons``)."""
    if name not in _classes and name not in _reasons:
        module, cls = BACKEND_MODULES[name]
        try:
            _classes[name] = getattr(importlib.import_module(f"{__package__}.{module}"), cls)
        except Exception as exc:  # a broken library makes the backend unavailable, not the package
            _reasons[name] = f"{type(exc).__name__}: {exc}"
    return _classes.get(name)


def available_backends():
    """``{name: class}`` of the backends whose library imports.

    Returns
    -------
    dict
        Sorted by name.
    """
    return {name: cls for name in sorted(BACKEND_MODULES) if (cls := _load(name)) is not None}


def unavailable_backends():
    """``{name: reason}`` of the backends whose library does not import.

    Returns
    -------
    dict
    """
    available_backends()
    return dict(_reasons)


def make_backend(name):
    """A new instance of backend ``name``.

    Parameters
    ----------
    name : str
        One of :data:`BACKEND_MODULES`.

    Returns
    -------
    QPBackend

    Raises
    ------
    ParameterError
        ``name`` is unknown or its library does not import; the message lists
        the available backends.
    """
    cls = _load(name) if name in BACKEND_MODULES else None
    if cls is None:
        why = f" ({name} unavailable: {_reasons[name]})" if name in _reasons else ""
        raise ParameterError("backend", f"expected one of {sorted(available_backends())}, got {name!r}{why}")
    return cls()
