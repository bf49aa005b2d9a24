"""Physics: models in descriptor (natural) coordinates, the builder, reference paths,
the CTC step, the plant and the measurement.  No I/O, printing or plotting here;
nothing here knows of strategies or study specs (the closed loop is in
:mod:`reduction`)."""

from .builder import PlanarSystem
from .ctc import CTCStep, StepResult
from .errors import ParameterError, ServoreduceError, SpecError, StrategyError, UnknownNameError, WorkspaceError
from .model import ConstrainedModel, NaturalCoordinateModel
from .plant import Measurement, Plant, actuator_bounds, project
from .servo import ArctanPath, LinearServo, PointTracking, QuinticPath, SinusoidPath, make_path
from .systems import assemble, five_bar, passive_elbow, three_link_arm, two_link_arm

__all__ = [
    "ArctanPath",
    "CTCStep",
    "ConstrainedModel",
    "LinearServo",
    "Measurement",
    "NaturalCoordinateModel",
    "ParameterError",
    "PlanarSystem",
    "Plant",
    "PointTracking",
    "QuinticPath",
    "ServoreduceError",
    "SinusoidPath",
    "SpecError",
    "StepResult",
    "StrategyError",
    "UnknownNameError",
    "WorkspaceError",
    "actuator_bounds",
    "assemble",
    "five_bar",
    "make_path",
    "passive_elbow",
    "project",
    "three_link_arm",
    "two_link_arm",
]
