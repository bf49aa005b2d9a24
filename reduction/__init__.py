"""Reduction strategies: how the servo constraints phi_s (l rows) become
phi_sc = S phi_s (l_c rows) when torques saturate."""

from .base import Reduction, ReductionStrategy, ServoTask
from .errors import QPError, ServoreduceError, SpecError, StrategyError, UnknownNameError, WorkspaceError
from .seed import IgnoreLimits, SeedClampPriority

__all__ = [
    "IgnoreLimits", "QPError", "Reduction", "ReductionStrategy", "SeedClampPriority", "ServoTask",
    "ServoreduceError", "SpecError", "StrategyError", "UnknownNameError", "WorkspaceError",
]
