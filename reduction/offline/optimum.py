"""The offline optimum: the best torque sequence of a whole run, the future known.

Over a run of N steps, with the plant's own discrete map as the constraint
(``x_{k+1} = f(x_k, u_k)``: one :meth:`dynamics.Plant.step`, ``u_k`` held over
``[t_k, t_{k+1}]``, ``x = (q, y)``), minimise the integrated squared servo
error

    ISE = h sum_{k=1..N} sum_j w_j s_j(t_k)^2          (m^2 s)

of ``s = phi_s(q, t)`` of the plant over ``u_0..u_{N-1}`` within the box
``lower <= u_k <= upper``.

Method: sequential convex programming with a trust region.

1. Simulate the plant open loop with the current torques (the true cost).
2. Linearize the plant map along that trajectory in the minimal tangent
   coordinates of the state manifold (:mod:`reduction.offline.kernels`: the
   natural coordinates are redundant, ``phi(q) = 0``, ``Phi_q y = 0``; every
   state change the map produces lies in the tangent space, so ``z_k``
   (2n - 2m) with ``dx_k = T_k z_k`` describes it without redundancy).
3. Solve the QP in (z, du) of :mod:`reduction.offline.qp` within the
   torque box intersected with the trust region ``|du_j| <= radius u_scale_j``
   (by default with the Riccati interior-point method of
   :mod:`reduction.offline.riccati`; Clarabel solves again a QP it fails,
   the step's ``qp_status`` names both).
4. Re-simulate with the new (clipped) torques; accept if the true ISE fell,
   else shrink the region and solve again: a rejected step leaves the
   trajectory, so the linearization and the QP's stage data are reused and
   only the box changes.  With ``ratio`` = true over predicted decrease,
   the radius doubles after a step that reached the region's edge with
   ``ratio > 0.75``, halves after ``ratio < 0.25`` or a rejection with
   ``ratio > -1`` and quarters after a worse rejection.
5. Stop when an accepted step improves the ISE by less than ``tol``
   (relative) while the model predicts no more (relative reduction < ``tol``),
   after ``max_iter`` QPs, or when the region collapses.

Only accepted steps change the torques, so the result is never worse than
the start.  It is a local optimum of a nonconvex problem, not a certificate.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from dynamics import project
from dynamics.errors import ParameterError

from . import qp as offline_qp
from .kernels import plant_map

#: Trust-region radius (fraction of ``u_scale``): initial, smallest, largest.
RADIUS_START, RADIUS_MIN, RADIUS_MAX = 0.5, 1e-6, 4.0
#: Torques closer than this fraction of ``u_scale`` to a bound are put on it.
SNAP = 1e-7
#: A QP the Riccati backend returns no solution for is solved again by the sparse reference.
FAST_BACKEND, FALLBACK_BACKEND = "riccati", "clarabel"


@dataclass(frozen=True, eq=False)
class OfflineResult:
    """The offline optimum of one run.

    Attributes
    ----------
    u : ndarray, shape (N, l)
        Torques (N m); ``u[k]`` held over ``[t[k], t[k+1]]``.
    t : ndarray, shape (N+1,)
        Time (s).
    q, y : ndarray, shape (N+1, n)
        Plant states driven by ``u`` open loop.
    servo_error : ndarray, shape (N+1, l)
        ``phi_s(q(t), t)`` (m).
    ise, ise_start : float
        ISE (m^2 s) of ``u`` and of the start torques.
    iterations : int
        QPs solved (accepted and rejected steps).
    history : tuple of dict
        Per iteration: ``ise`` (after it), ``trial`` (the trial's true ISE),
        ``predicted`` (the linear model's ISE), ``radius``, ``accepted``,
        ``qp_status``, ``qp_time``, ``linearize_time`` (linearization and QP
        assembly; 0 after a rejected step, whose QP is reused).
    status : str
        ``"converged"``, ``"iteration_limit"``, ``"stalled"`` (the trust
        region collapsed), ``"qp_failed"``, ``"start_failed"`` or ``"failed"``.
    message : str
    wall_time : float
        Seconds.
    lower, upper : ndarray, shape (l,)
    """

    u: np.ndarray
    t: np.ndarray
    q: np.ndarray
    y: np.ndarray
    servo_error: np.ndarray
    ise: float
    ise_start: float
    iterations: int
    history: tuple
    status: str
    message: str
    wall_time: float
    lower: np.ndarray
    upper: np.ndarray

    @property
    def improvement(self):
        """``1 - ise / ise_start``."""
        return 1.0 - self.ise / self.ise_start if self.ise_start > 0 else 0.0


def integrated_squared_error(servo_error, h, weights=None):
    """``h sum_{k>=1} sum_j w_j s_j(t_k)^2`` (m^2 s) of a servo-error history (T, l)."""
    s = np.asarray(servo_error, dtype=float)[1:]
    w = np.ones(s.shape[1]) if weights is None else np.asarray(weights, dtype=float)
    return float(h * np.sum(s * s * w))


def offline_optimum(
    setup,
    u_start,
    *,
    max_iter=60,
    tol=1e-4,
    backend="riccati",
    radius=RADIUS_START,
) -> OfflineResult:
    """The offline optimum of a run, started from ``u_start`` (see the module text).

    Parameters
    ----------
    setup : RunSetup
        The run: its plant (``setup.plant``: the true system) and its
        substeps, servo constraints, initial state (projected onto the
        constraints as :func:`simulate` does), step ``h``, torque box
        (``inf`` for none: the trust region alone bounds each step then)
        and servo row weights ``w_j``.
    u_start : ndarray, shape (N, l)
        Start torques (N m), e.g. a closed-loop run's applied ``u[:-1]``;
        clipped to the box; the run lasts ``N h``.
    max_iter : int
        Most QPs.
    tol : float
        Relative ISE improvement below which the iteration stops.
    backend : {"riccati", "clarabel", "osqp"}
        The QP solver (:data:`reduction.offline.qp.BACKENDS`): the compiled
        Riccati interior-point method, or the sparse references.
    radius : float
        Initial trust-region radius, fraction of the torque scale (the limit,
        or the start's largest torque where there is none).

    Returns
    -------
    OfflineResult
        A numerical failure gives a status and message with the best torques
        found so far, never an exception.
    """
    wall0 = time.perf_counter()
    U0 = np.array(u_start, dtype=float, copy=True)
    _check(setup.model.l, U0, backend, max_iter, tol)
    if setup.friction is not None:
        raise ParameterError("friction", "the offline optimum's plant map has no joint friction; expected none")
    run = _Run.of(setup, U0.shape[0], wall0)
    if not np.all(np.isfinite(U0)):
        return run.failed_start(U0, None, np.nan, "start torques are not finite")
    U = np.clip(U0, run.lower, run.upper)
    qs, ys, s, ise = run.evaluate(U)
    if s is None:
        return run.failed_start(U, (qs, ys), ise, "the plant driven by the start torques left the finite numbers")
    if run.N == 0 or ise == 0.0:
        return run.result((U, qs, ys, s, ise), "converged", "nothing to improve", [], ise)
    state, status, message, history = _iterate(run, (U, qs, ys, s, ise), max_iter, tol, backend, radius)
    return run.result(state, status, message, history, ise)


@dataclass(eq=False)
class _Run:
    """What the iteration needs of one run: the plant map, start, grid, weights, box."""

    fmap: object
    servo: object
    x0: tuple
    t: np.ndarray
    h: float
    w: np.ndarray
    n: int
    lower: np.ndarray
    upper: np.ndarray
    wall0: float

    @classmethod
    def of(cls, setup, N, wall0):
        """Set up from :func:`offline_optimum`'s arguments: the run's setup and its ``N`` steps."""
        plant, h = setup.plant, setup.h
        y0 = np.zeros(plant.n) if setup.y0 is None else np.array(setup.y0)
        x0 = project(plant, np.array(setup.q0), y0)
        t = np.arange(N + 1) * h
        fmap = plant_map(plant, setup.plant_substeps, h)
        return cls(fmap, setup.servo, x0, t, h, np.array(setup.weights), plant.n, setup.lower, setup.upper, wall0)

    @property
    def N(self):
        """Steps of the run."""
        return self.t.size - 1

    def evaluate(self, U):
        """Open-loop rollout: ``(q, y, s, ise)``; ``s`` None and ``ise`` inf if it left the finite numbers."""
        try:
            qs, ys = self.fmap.rollout(self.x0[0], self.x0[1], U)
        except Exception:  # e.g. a singular constraint matrix on the way to infinity
            qs = ys = np.full((self.N + 1, self.n), np.nan)
        if not (np.all(np.isfinite(qs)) and np.all(np.isfinite(ys))):
            return qs, ys, None, np.inf
        s = self.servo.errors(qs, self.t)
        return qs, ys, s, integrated_squared_error(s, self.h, self.w)

    def result(self, state, status, message, history, ise_start):
        """The :class:`OfflineResult` of ``state = (U, q, y, s, ise)``."""
        U, qs, ys, s, ise = state
        return OfflineResult(
            u=U,
            t=self.t,
            q=qs,
            y=ys,
            servo_error=s,
            ise=ise,
            ise_start=ise_start,
            iterations=len(history),
            history=tuple(history),
            status=status,
            message=message,
            wall_time=time.perf_counter() - self.wall0,
            lower=self.lower,
            upper=self.upper,
        )

    def failed_start(self, U, states, ise, message):
        """A ``start_failed`` result (``states`` = ``(q, y)`` or None for NaN)."""
        nan = np.full((self.N + 1, self.n), np.nan)
        qs, ys = states if states is not None else (nan, nan)
        s = np.full((self.N + 1, self.w.size), np.nan)
        return self.result((U, qs, ys, s, ise), "start_failed", message, [], ise)


def _check(l, U0, backend, max_iter, tol):
    """Raise :class:`ParameterError` naming the first bad argument of :func:`offline_optimum`."""
    if U0.ndim != 2 or U0.shape[1] != l:
        raise ParameterError("u_start", f"expected torques of shape (N, {l}), got {U0.shape}")
    if backend not in offline_qp.BACKENDS:
        raise ParameterError("backend", f"expected one of {list(offline_qp.BACKENDS)}, got {backend!r}")
    if not (int(max_iter) >= 0 and tol >= 0):
        raise ParameterError("max_iter", f"expected max_iter >= 0 and tol >= 0, got {max_iter!r}, {tol!r}")


def _iterate(run, state, max_iter, tol, backend, radius):
    """The trust-region loop of steps 2-5 of the module text.

    Returns
    -------
    state : tuple
        ``(U, q, y, s, ise)`` of the best torques found.
    status, message : str
    history : list of dict
    """
    u_scale = _torque_scale(state[0], run.lower, run.upper)
    history, status, message = [], "iteration_limit", f"stopped after {max_iter} QPs"
    qp_failures = 0
    qp = None  # the QP of the current trajectory: kept over rejected steps, only the box changes
    try:
        while len(history) < max_iter:
            entry, x, qp = _solve_step(run, state, u_scale, radius, backend, qp)
            ise = state[4]
            if x is None:
                qp_failures += 1
                history.append(dict(entry, ise=ise, trial=np.nan, predicted=np.nan, accepted=False))
                if qp_failures >= 3:
                    status, message = "qp_failed", f"{backend}: {entry['qp_status']} in 3 QPs in a row"
                    break
                radius *= 0.25
                continue
            qp_failures = 0
            predicted = ise * (1.0 + qp.model_change(x))
            V = qp.v(x)
            U_new = _snap(np.clip(state[0] + V * u_scale, run.lower, run.upper), run.lower, run.upper, u_scale)
            trial = (U_new, *run.evaluate(U_new))
            ise_new = trial[4]
            pred_drop = ise - predicted
            pred_rel = pred_drop / ise
            ratio = (ise - ise_new) / pred_drop if pred_drop > 0 else -np.inf
            accepted = ise_new < ise
            history.append(dict(entry, ise=min(ise, ise_new), trial=ise_new, predicted=predicted, accepted=accepted))
            at_edge = np.max(np.abs(V)) >= radius * (1 - 1e-3)
            if accepted:
                gain = (ise - ise_new) / ise
                state, qp = trial, None
                if gain < tol and pred_rel < 10 * tol:
                    status, message = "converged", f"relative ISE improvement {gain:.2g} < tol {tol:g}"
                    break
            if pred_rel < 1e-3 * tol and not at_edge:
                status, message = "converged", f"the linear model predicts a relative improvement of {pred_rel:.2g}"
                break
            radius = _new_radius(radius, accepted, ratio, at_edge)
            if radius < RADIUS_MIN:
                status, message = "stalled", f"trust region below {RADIUS_MIN:g} without an improving step"
                break
    except Exception as exc:  # numerical failure: keep the best torques found
        status, message = "failed", f"{type(exc).__name__}: {exc}"
    return state, status, message, history


def _solve_step(run, state, u_scale, radius, backend, qp=None):
    """Linearize along ``state`` (unless ``qp``, its QP, is given) and solve the trust-region QP.

    Returns
    -------
    entry : dict
        ``radius``, ``qp_status``, ``linearize_time``, ``qp_time`` (s).
    x : ndarray or None
        The QP's solution; None if it failed.
    qp : offline_qp problem
    """
    U, qs, ys, s, ise = state
    c0 = time.perf_counter()
    if qp is None:
        C, Az, Bz = run.fmap.linearize(qs, ys, U, run.servo, run.t)
        qp = offline_qp.assemble(Az, Bz, C, s[1:], run.w, run.h, u_scale, ise)
    c1 = time.perf_counter()
    lo = (np.maximum(run.lower - U, -radius * u_scale) / u_scale).ravel()
    hi = (np.minimum(run.upper - U, radius * u_scale) / u_scale).ravel()
    x, qp_status = offline_qp.solve(qp, lo, hi, backend)
    if x is None and backend == FAST_BACKEND:  # the sparse reference takes over the rare QP the fast one fails
        x, fallback = offline_qp.solve(qp, lo, hi, FALLBACK_BACKEND)
        qp_status = f"{backend} {qp_status}; {FALLBACK_BACKEND} {fallback}"
    entry = dict(radius=radius, qp_status=qp_status, linearize_time=c1 - c0, qp_time=time.perf_counter() - c1)
    return entry, x, qp


def _new_radius(radius, accepted, ratio, at_edge):
    """Step 4 of the module text: the trust region after a trial step."""
    if not accepted:
        return radius * (0.5 if ratio > -1.0 else 0.25)
    if ratio < 0.25:
        return radius * 0.5
    if ratio > 0.75 and at_edge:
        return min(2.0 * radius, RADIUS_MAX)
    return radius


def _snap(U, lower, upper, u_scale, rel=SNAP):
    """``U`` with torques within ``rel u_scale`` of a bound put on it (an interior-point QP stops just inside)."""
    near = rel * u_scale
    U = np.where(upper - U < near, upper, U)
    return np.where(U - lower < near, lower, U)


def _torque_scale(U, lower, upper):
    """Per-input torque scale (N m): the box's half width, else the largest start torque."""
    half = 0.5 * (upper - lower)
    peak = np.max(np.abs(U), axis=0) if U.size else np.zeros(U.shape[1])
    fallback = np.where(peak > 0, peak, 1.0)
    return np.where(np.isfinite(half), half, fallback)
