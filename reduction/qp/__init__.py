"""``qp``: the torque box as a quadratic program, refined on the nonlinear step.

The strategy :class:`BoxQP` is defined here (its module, ``reduction.qp``, is
part of its identity in run ids).  The QP backends are one module each:

* :mod:`.base`: :class:`QPProblem`, :class:`QPSolution` and the checks,
  :class:`QPBackend` (the interface);
* :mod:`.backends`: :func:`available_backends`, :func:`make_backend`;
* :mod:`.active_set_backend`: the exact primal active-set method in NumPy
  (the default, and the Python reference of the compiled kernel);
* :mod:`.osqp_backend`, :mod:`.clarabel_backend`, :mod:`.cvxpy_backend`,
  :mod:`.daqp_backend`: one backend each, importing its library.
"""

from __future__ import annotations

import math

import numpy as np

from dynamics.errors import QPError, StrategyError
from dynamics.tolerances import ACTIVE_TOL

from ..base import Reduction, ReductionStrategy, ServoTask
from ..kernel_call import QP, KernelCall, declared_by
from ..wls import wls_reduction
from .backends import BACKEND_MODULES, available_backends, make_backend, unavailable_backends
from .base import CHECK_EPS, EPS, QPBackend, QPProblem, QPSolution

__all__ = [
    "ACTIVE_TOL",
    "BACKEND_MODULES",
    "BoxQP",
    "CHECK_EPS",
    "EPS",
    "QPBackend",
    "QPError",
    "QPProblem",
    "QPSolution",
    "available_backends",
    "make_backend",
    "servo_qp",
    "unavailable_backends",
]


def servo_qp(task, regularization):
    """The QP of the linearized task, as ``(P, q)`` of ``1/2 x^T P x + q^T x``.

    ``||W^(1/2) B (u - u*)||^2 + rho ||u - u_prev||^2`` gives
    ``P = 2 (B^T W B + rho I)`` and ``q = -2 (B^T W B u* + rho u_prev)``.

    Parameters
    ----------
    task : ServoTask
        ``B`` (l, l), ``weights``, ``u_star`` and ``u_prev`` (l,).
    regularization : float
        ``rho``.

    Returns
    -------
    P : ndarray, shape (l, l)
    q : ndarray, shape (l,)
    """
    BWB = task.B.T @ (task.weights[:, None] * task.B)
    I = np.eye(task.l)
    return 2 * (BWB + regularization * I), -2 * (BWB @ task.u_star + regularization * task.u_prev)


class BoxQP(ReductionStrategy):
    """Minimise the weighted servo-acceleration error within the torque box.

    ``min_u ||W^(1/2) B (u - u*)||^2 + rho ||u - u_prev||^2`` subject to
    ``lower <= u <= upper`` (inputs held by earlier rounds fixed), with
    ``B = d r_s/d u`` the task linearization.  The QP's optimality conditions
    then define the reduction refined on the nonlinear step: inputs at a
    bound (within ``ACTIVE_TOL``) are held there, and for the free inputs F
    the stationarity ``B_F^T W r_s = 0`` (``rho`` -> 0) gives ``S = B_F^T W``.
    A backend failure (:class:`~dynamics.errors.QPError`, or a returned
    solution not found) raises :class:`~dynamics.errors.StrategyError`.

    The default backend, ``"active-set"`` (:mod:`.active_set_backend`), is the
    exact method of the compiled kernel, which the compiled loop runs for it;
    any other backend runs the Python loop (``engine = "auto"``) or is
    refused (``"compiled"``): the backends agree to their tolerance, not
    exactly.  The backend is made at the first solve (its library imported
    then, not by ``servoreduce validate``).

    The term ``rho ||u - u_prev||^2`` is Härkegård's dynamic control
    allocation (O. Härkegård, "Dynamic control allocation using constrained
    quadratic programming", J. Guidance, Control, and Dynamics 27(6), 2004):
    a penalty on the torque rate ``(u - u_prev) / h`` that, among torques
    equally good for the task, picks the one nearest the previous command,
    and with a larger ``rho`` trades servo error for smoother torques (a
    frequency-dependent allocation).  It is a penalty, not a limit: a rate
    limit the controller knows shrinks the box instead
    (``task.lower/upper`` is then the reachable box, ``u_prev +- r h``).

    Parameters
    ----------
    backend : {"active-set", "osqp", "clarabel", "cvxpy", "daqp"}
    regularization : float
        ``rho`` ((m/s^2)^2 per (N m)^2); the default 1e-6 is small: it only
        breaks ties (the rate penalty of the dynamic allocation above).
    """

    name = "qp"
    parameters = {"backend": "active-set", "regularization": 1e-6}
    choices = {"backend": ("active-set", "osqp", "clarabel", "cvxpy", "daqp")}
    ranges = {"regularization": (0.0, math.inf)}

    def __init__(self, **params):
        super().__init__(**params)
        self._backend = None

    def kernel(self, l):
        """:data:`~reduction.kernel_call.QP` with ``rho`` for ``backend = "active-set"``, else None."""
        if not declared_by(self, BoxQP) or self.params["backend"] != "active-set":
            return None
        return KernelCall(QP, rho=float(self.params["regularization"]))

    def reduce(self, task: ServoTask) -> Reduction:
        if self._backend is None:
            self._backend = make_backend(self.params["backend"])
        P, q = servo_qp(task, float(self.params["regularization"]))
        # later rounds: the nonlinear step pushed these out; hold them too
        fixed, fixed_values = task.clamped() if task.round else (task.held, task.held_values)
        lb = np.where(fixed, fixed_values, task.lower)
        ub = np.where(fixed, fixed_values, task.upper)
        try:
            sol = self._backend(P, q, lb, ub)
        except QPError as exc:
            raise StrategyError(f"QP backend {self._backend.name} failed: {exc.reason}") from exc
        if not sol.found or not np.all(np.isfinite(sol.x)):  # a backend from elsewhere may not check
            raise StrategyError(f"QP backend {self._backend.name} failed: status {sol.status}")
        u = np.clip(sol.x, task.lower, task.upper)
        at_upper = u >= task.upper - ACTIVE_TOL
        at_lower = u <= task.lower + ACTIVE_TOL
        held = fixed | at_upper | at_lower
        values = np.where(fixed, fixed_values, np.where(at_upper, task.upper, task.lower))
        red = wls_reduction(task, held, values)
        red.info["qp_solves"] = 1
        return red
