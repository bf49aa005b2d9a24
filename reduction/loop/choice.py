"""Which closed loop a run takes, and which kernel sources it runs, decided without numba.

``engine = "auto"`` runs the compiled loop (:mod:`reduction.loop.compiled.loop`)
when everything in the run has kernels: natural-coordinate models
(:class:`~dynamics.model.NaturalCoordinateModel`, the plant's too), linear
servo constraints (:class:`~dynamics.servo.LinearServo`), a
:class:`~dynamics.plant.Measurement` or :class:`~dynamics.sensors.Sensors`
whose estimator's :meth:`~dynamics.estimators.Estimator.kernel` names a
kernel (the built-ins, by exact type), and no strategy or one whose
:meth:`~reduction.base.ReductionStrategy.kernel` names a kernel.  Anything
else runs the Python loop, which stays the reference.  ``"compiled"``
insists (and says why it cannot), ``"python"`` never compiles.

The choice reads types and the strategy's declaration only: ``servoreduce
validate`` decides each run's engine, and :func:`kernel_digest` hashes the
kernel source files by path, without importing numba.  A run's id covers the
digest of the kernels its engine runs (:func:`studies.runner.run_id`).
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import dynamics
from dynamics import LinearServo, Measurement, NaturalCoordinateModel
from dynamics.errors import ParameterError
from dynamics.sensors import Sensors
from dynamics.source_digest import files_digest

from ..kernel_call import IGNORE, MPC, KernelCall

ENGINES = ("auto", "compiled", "python")
_DYNAMICS, _REDUCTION = Path(dynamics.__file__).parent, Path(__file__).resolve().parents[1]
#: The source files of the kernels each engine runs (the compiled ones' order: as ``engine.KERNEL_MODULES``).
KERNEL_SOURCES = {
    # the Python loop calls the dense kernels (CTC residual, plant step) for natural-coordinate models
    "python": (_DYNAMICS / "tolerances.py", _DYNAMICS / "compiled" / "kernels.py"),
    "compiled": (
        _DYNAMICS / "tolerances.py",
        _DYNAMICS / "joints.py",
        _DYNAMICS / "compiled" / "lu.py",
        _DYNAMICS / "compiled" / "inplace.py",
        _DYNAMICS / "compiled" / "ctc.py",
        _DYNAMICS / "compiled" / "sensing.py",
        _REDUCTION / "kernel_call.py",
        _REDUCTION / "loop" / "compiled" / "records.py",
        _REDUCTION / "loop" / "compiled" / "lsq.py",
        _REDUCTION / "loop" / "compiled" / "strategies.py",
        _REDUCTION / "loop" / "compiled" / "mpc_qp.py",
        _REDUCTION / "loop" / "compiled" / "mpc.py",
        _REDUCTION / "loop" / "compiled" / "actuator.py",
        _REDUCTION / "loop" / "compiled" / "loop.py",
        _REDUCTION / "loop" / "compiled" / "preview.py",
    ),
}


class LoopParts(NamedTuple):
    """What :func:`choose` reads of a run's setup: the types of its parts (a :class:`RunSetup` has them too).

    Attributes
    ----------
    model, plant : ConstrainedModel
        The controller's and the plant's model.
    servo : ServoConstraints
    measurement : Measurement
    actuator : Actuator or None
    """

    model: object
    plant: object
    servo: object
    measurement: object
    actuator: object = None


def kernel_of(strategy, l):
    """The :class:`~reduction.kernel_call.KernelCall` of ``strategy`` (``IGNORE`` for None), or None."""
    if strategy is None:
        return KernelCall(IGNORE)
    return strategy.kernel(l)


def compiled_reason(setup, strategy):
    """Why the compiled loop cannot run this setup and strategy, or None if it can.

    Parameters
    ----------
    setup : RunSetup or LoopParts
    strategy : ReductionStrategy or None

    Returns
    -------
    str or None
    """
    for what, obj, cls in (
        ("model", setup.model, NaturalCoordinateModel),
        ("plant model", setup.plant, NaturalCoordinateModel),
        ("servo constraints", setup.servo, LinearServo),
    ):
        if type(obj) is not cls:
            return f"{what} {type(obj).__name__} (it needs {cls.__name__})"
    reason = _measurement_reason(setup.measurement)
    if reason is not None:
        return reason
    call = kernel_of(strategy, setup.model.l)
    if call is None:
        kind = type(strategy)
        params = ", ".join(f"{k}={v!r}" for k, v in strategy.params.items())
        return f"strategy {strategy.name!r} ({kind.__module__}.{kind.__name__}) with {params or 'no parameters'}"
    if call.code == MPC and setup.actuator is not None and setup.actuator.known_rates(setup.model.l) is not None:
        return f"strategy {strategy.name!r} with a rate limit the controller knows (the rate rows between blocks)"
    return None


def _measurement_reason(meas):
    """Why the compiled loop has no kernel for the measurement ``meas``, or None."""
    if type(meas) is Measurement:
        return None
    if type(meas) is not Sensors:
        return f"measurement {type(meas).__name__} (it needs Measurement or Sensors)"
    if type(meas.model) is not NaturalCoordinateModel:
        return f"measurement Sensors on a {type(meas.model).__name__} (it needs NaturalCoordinateModel)"
    est = meas.estimator
    if est.kernel() is None:
        kind = type(est)
        params = ", ".join(f"{k}={v!r}" for k, v in getattr(est, "params", {}).items())
        return (
            f"measurement Sensors with estimator {est.name!r} ({kind.__module__}.{kind.__name__}) "
            f"with {params or 'no parameters'}"
        )
    return None


def choose(engine, setup, strategy):
    """``"compiled"`` or ``"python"`` for ``engine`` in :data:`ENGINES`.

    Parameters
    ----------
    engine : str
    setup : RunSetup or LoopParts
    strategy : ReductionStrategy or None

    Returns
    -------
    str

    Raises
    ------
    ParameterError
        For an unknown engine, or ``"compiled"`` where it does not apply.
    """
    if engine not in ENGINES:
        raise ParameterError("engine", f"expected one of {list(ENGINES)}, got {engine!r}")
    if engine == "python":
        return "python"
    reason = compiled_reason(setup, strategy)
    if reason is None:
        return "compiled"
    if engine == "compiled":
        raise ParameterError("engine", f"the compiled loop has no kernels for the {reason}; use 'auto' or 'python'")
    return "python"


def kernel_digest(chosen):
    """SHA-256 (16 hex digits) of the kernel sources engine ``chosen`` runs (:data:`KERNEL_SOURCES`).

    Parameters
    ----------
    chosen : {"compiled", "python"}

    Returns
    -------
    str
        ``"nosource"`` where a file cannot be read (a frozen install).
    """
    try:
        return files_digest(KERNEL_SOURCES[chosen], 16)
    except OSError:
        return "nosource"
