"""Models in descriptor (natural) coordinates, reference paths, the CTC step,
the plant and the closed loop.  No I/O, printing or plotting here."""

from .ctc import CTCStep, StepResult
from .builder import PlanarSystem
from .model import ConstrainedModel, NaturalCoordinateModel
from .plant import Measurement, Plant, actuator_bounds, project
from .servo import ArctanPath, LinearServo, PointTracking, QuinticPath, SinusoidPath, make_path
from .simulate import Controller, SimulationResult, simulate
from .systems import assemble, five_bar, passive_elbow, three_link_arm, two_link_arm

__all__ = [
    "ArctanPath", "CTCStep", "LinearServo", "ConstrainedModel", "Controller", "Measurement", "NaturalCoordinateModel",
    "Plant", "PlanarSystem", "PointTracking", "QuinticPath", "SimulationResult", "SinusoidPath", "StepResult",
    "actuator_bounds", "assemble", "five_bar", "make_path", "passive_elbow", "project", "simulate",
    "three_link_arm", "two_link_arm",
]
