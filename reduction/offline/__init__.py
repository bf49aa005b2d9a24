"""The offline optimum: the best torque sequence of a whole run, the future known.

:func:`offline_optimum` (:mod:`.optimum`: sequential convex programming on the
plant's own discrete map), its sparse QP (:mod:`.qp`) and the compiled
linearization of the plant map (:mod:`.kernels`).  A bound on every causal
strategy, not a strategy itself.
"""

from .optimum import OfflineResult, integrated_squared_error, offline_optimum

__all__ = ["OfflineResult", "integrated_squared_error", "offline_optimum"]
