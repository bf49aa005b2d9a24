"""Physics: models in descriptor (natural) coordinates, the builder, reference paths,
the CTC step, the plant and the measurement.  No I/O, printing or plotting here;
nothing here knows of strategies or study specs (the closed loop is in
:mod:`reduction`)."""

from .builder import PlanarSystem
from .ctc import CTCStep, StepResult
from .errors import (
    MeasurementError,
    ParameterError,
    ServoreduceError,
    SpecError,
    StrategyError,
    UnknownNameError,
    WorkspaceError,
)
from .estimators import Estimator, EstimatorRun, make_estimator
from .friction import Friction, joint_rates
from .joints import Joint
from .model import ConstrainedModel, NaturalCoordinateModel
from .pick_and_place import PickAndPlacePath
from .plant import Measurement, Plant, actuator_bounds, project
from .sensors import Sensors, resolution_from_bits
from .servo import ArctanPath, LinearServo, PointTracking, QuinticPath, SinusoidPath, make_path
from .spatial import SpatialSystem
from .spatial_systems import delta, spatial_arm
from .systems import assemble, five_bar, passive_elbow, three_link_arm, two_link_arm

__all__ = [
    "ArctanPath",
    "CTCStep",
    "ConstrainedModel",
    "Estimator",
    "Friction",
    "EstimatorRun",
    "Joint",
    "MeasurementError",
    "Sensors",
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
    "SpatialSystem",
    "SpecError",
    "StepResult",
    "StrategyError",
    "UnknownNameError",
    "WorkspaceError",
    "actuator_bounds",
    "assemble",
    "delta",
    "five_bar",
    "joint_rates",
    "make_estimator",
    "make_path",
    "PickAndPlacePath",
    "resolution_from_bits",
    "passive_elbow",
    "project",
    "spatial_arm",
    "three_link_arm",
    "two_link_arm",
]
