"""Reduction strategies and the closed loop that applies them.

Strategies (:mod:`reduction.base` and the built-ins) are pure algebra on a
:class:`ServoTask`: how the servo constraints phi_s (l rows) become
phi_sc = S phi_s (l_c rows) when torques saturate.  The closed loop
(:class:`Controller`, :func:`simulate`, :class:`SimulationResult`) applies a
strategy to the CTC step of :mod:`dynamics`.
"""

from dynamics.errors import (
    ParameterError,
    QPError,
    ServoreduceError,
    SpecError,
    StrategyError,
    UnknownNameError,
    WorkspaceError,
)

from .base import Preview, Reduction, ReductionStrategy, RunContext, ServoTask
from .loop import Controller, RunSetup, SimulationResult, simulate
from .seed import IgnoreLimits, SeedClampPriority

__all__ = [
    "Controller",
    "IgnoreLimits",
    "Preview",
    "ParameterError",
    "QPError",
    "Reduction",
    "ReductionStrategy",
    "RunContext",
    "RunSetup",
    "SeedClampPriority",
    "ServoTask",
    "ServoreduceError",
    "SimulationResult",
    "SpecError",
    "StrategyError",
    "UnknownNameError",
    "WorkspaceError",
    "simulate",
]
