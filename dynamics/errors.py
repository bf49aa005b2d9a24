"""The project's exception hierarchy, at the bottom so that every layer can use it.

One root type, :class:`ServoreduceError`; each subclass also inherits the
matching builtin so that callers may catch either.  Exceptions are for bad
arguments and bad input; numerical failures during a run become a recorded
status instead (see :class:`reduction.SimulationResult`).

The layers below ``studies`` know nothing of the study format: they raise
:class:`ParameterError` naming the quantity at fault (``"kind"``,
``"limits"``, ``"gravity"``); ``studies`` maps the quantity to the field path
of the spec (``measurement.kind``) and raises :class:`SpecError`.
"""


class ServoreduceError(Exception):
    """Root of every exception raised by servoreduce."""


class ParameterError(ServoreduceError, ValueError):
    """An argument has a bad value.

    Parameters
    ----------
    quantity : str
        Name of the quantity at fault, as the called object knows it
        (e.g. ``"kind"`` for :class:`dynamics.Measurement`).
    detail : str
        What was expected and what was given.
    """

    def __init__(self, quantity, detail):
        super().__init__(f"{quantity}: {detail}")
        self.quantity, self.detail = quantity, detail


class SpecError(ServoreduceError, ValueError):
    """A study spec is malformed; the message names the field path (raised by ``studies``)."""


class WorkspaceError(ServoreduceError, ValueError):
    """A reference path leaves the reachable workspace of the system."""


class StrategyError(ServoreduceError, RuntimeError):
    """A reduction strategy raised or returned an invalid reduction."""


class QPError(StrategyError):
    """A QP backend returned no optimal solution; the problem comes along.

    Attributes
    ----------
    reason : str
        ``"status <message>"`` and what failed, without the backend's name.
    backend : str or None
        Name of the backend.
    problem : reduction.qp.base.QPProblem or None
        The box QP (``P``, ``q``, ``lb``, ``ub``) that failed.
    solution : reduction.qp.base.QPSolution or None
        What the backend returned.
    """

    def __init__(self, message, reason=None, backend=None, problem=None, solution=None):
        super().__init__(message)
        self.reason = reason if reason is not None else message
        self.backend, self.problem, self.solution = backend, problem, solution


class MeasurementError(ParameterError):
    """A measurement the controller cannot use: encoder angles no configuration of the model has."""

    def __init__(self, detail):
        super().__init__("measurement", detail)


class UnknownNameError(ServoreduceError, KeyError):
    """A registry lookup failed; the message lists the available names."""

    def __str__(self):  # KeyError quotes its argument; keep the text readable
        return str(self.args[0]) if self.args else ""
