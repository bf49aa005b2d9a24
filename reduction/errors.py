"""The project's exception hierarchy.

One root type, :class:`ServoreduceError`; each subclass also inherits the
matching builtin so that callers may catch either.  Exceptions are for bad
arguments and bad input; numerical failures during a run become a recorded
status instead (see :class:`dynamics.SimulationResult`).
"""


class ServoreduceError(Exception):
    """Root of every exception raised by servoreduce."""


class SpecError(ServoreduceError, ValueError):
    """A study spec or argument is malformed; the message names the field."""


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


class UnknownNameError(ServoreduceError, KeyError):
    """A registry lookup failed; the message lists the available names."""

    def __str__(self):  # KeyError quotes its argument; keep the text readable
        return str(self.args[0]) if self.args else ""
