"""The closed loop: measurement -> CTC step with reduction -> actuator -> plant.

* :func:`simulate` (:mod:`.simulate`) runs one run, in the engine
  :mod:`.engine` chooses: the compiled loop (:mod:`.compiled`, numba) where
  every part of the run has kernels, else the step-by-step Python loop of
  :class:`Controller` (:mod:`.controller`), which stays the reference;
* :class:`RunSetup` (:mod:`.setup`) is a run's setup, built once and handed whole;
* :class:`SimulationResult` (:mod:`.result`) is what a run returns;
* :mod:`.preview`: the nominal linearization along the reference for
  predictive strategies; :mod:`.audit`: per-step servo costs of strategies
  on a reference trajectory.

The strategies it applies live one level up (:mod:`reduction`): they see
only the :class:`~reduction.base.ServoTask` this loop hands them.
"""

from .controller import Controller, ControlOutput
from .result import SimulationResult
from .setup import RunSetup
from .simulate import simulate

__all__ = ["ControlOutput", "Controller", "RunSetup", "SimulationResult", "simulate"]
