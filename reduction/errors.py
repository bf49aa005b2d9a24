"""Re-export of :mod:`dynamics.errors`, where the exception hierarchy lives (kept for plugins)."""

from dynamics.errors import (
    ParameterError,
    QPError,
    ServoreduceError,
    SpecError,
    StrategyError,
    UnknownNameError,
    WorkspaceError,
)

__all__ = [
    "ParameterError",
    "QPError",
    "ServoreduceError",
    "SpecError",
    "StrategyError",
    "UnknownNameError",
    "WorkspaceError",
]
