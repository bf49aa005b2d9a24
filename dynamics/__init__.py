"""Models in descriptor (natural) coordinates, reference paths, the CTC step,
the plant and the closed loop.  No I/O, printing or plotting here."""

from .ctc import CTCStep, StepResult
from .model import ConstrainedModel, NaturalCoordinateModel, two_link_arm
from .plant import Measurement, Plant, actuator_bounds, project
from .servo import ArctanPath, PointTracking, QuinticPath, SinusoidPath, make_path
from .simulate import Controller, SimulationResult, simulate

__all__ = [
    "ArctanPath", "CTCStep", "ConstrainedModel", "Controller", "Measurement", "NaturalCoordinateModel",
    "Plant", "PointTracking", "QuinticPath", "SimulationResult", "SinusoidPath", "StepResult",
    "actuator_bounds", "make_path", "project", "simulate", "two_link_arm",
]
