"""Re-export of :mod:`dynamics.errors`, where the exception hierarchy lives (kept for plugins)."""

from dynamics.errors import (
    ParameterError,
    ServoreduceError,
    SpecError,
    StrategyError,
    UnknownNameError,
    WorkspaceError,
)

__all__ = ["ParameterError", "ServoreduceError", "SpecError", "StrategyError", "UnknownNameError", "WorkspaceError"]
