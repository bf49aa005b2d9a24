"""The strategy registry: built-ins, installed entry points, loose plugin files."""

from __future__ import annotations

from .errors import UnknownNameError
from .seed import IgnoreLimits, SeedClampPriority

BUILTINS = (IgnoreLimits, SeedClampPriority)

_registry = {cls.name: (cls, "built-in") for cls in BUILTINS}


def get_strategy(name):
    """The strategy class registered as ``name``; the error lists the available ones."""
    try:
        return _registry[name][0]
    except KeyError:
        raise UnknownNameError(f"unknown strategy {name!r}; available: {sorted(_registry)}") from None


def make_strategy(name, **params):
    """An instance of strategy ``name`` with ``params`` over its defaults."""
    return get_strategy(name)(**params)


def strategy_identity(cls):
    """A stable identity of a strategy class for run ids: name, module, qualname."""
    return f"{cls.name}:{cls.__module__}.{cls.__qualname__}"


def registered():
    """``{name: (class, origin)}`` of every registered strategy."""
    return dict(_registry)
