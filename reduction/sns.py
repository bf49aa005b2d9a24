"""``sns``: direction-preserving task scaling (Saturation in the Null Space).

Flacco, De Luca, Khatib, "Motion control of redundant robots under joint
constraints: Saturation in the Null Space", ICRA 2012; "Control of redundant
robots under hard joint constraints: Saturation in the Null Space", IEEE T-RO
31(3), 2015.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import BOUND_TOL, Reduction, ReductionStrategy, ServoTask
from .errors import ParameterError
from .lsq import RANK_TOL, null_space
from .qp import BoxQP


@dataclass(frozen=True)
class Scaling:
    """Result of :func:`task_scaling`.

    Attributes
    ----------
    u : ndarray, shape (p,)
        Inputs (N m) of the scaled task.
    s : float
        Task scale in [0, 1]; NaN if no scale is feasible.
    saturated : ndarray of bool, shape (p,)
        Inputs the solution holds at a bound (the held ones included),
        besides ``critical``.
    critical : int
        The input the scale brings to its bound (-1 if ``s = 1``).
    iterations : int
    """

    u: np.ndarray
    s: float
    saturated: np.ndarray
    critical: int
    iterations: int


def scale_interval(a, b, lower, upper):
    """``[s_lo, s_hi]`` where ``lower <= b + s a <= upper``, and the index bounding ``s_hi`` (-1 if none)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t_up, t_lo = (upper - b) / a, (lower - b) / a
    hi = np.where(a > 0, t_up, np.where(a < 0, t_lo, np.inf))
    lo = np.where(a > 0, t_lo, np.where(a < 0, t_up, -np.inf))
    if np.any((a == 0) & ((b > upper + BOUND_TOL) | (b < lower - BOUND_TOL))):
        return np.inf, -np.inf, -1  # an input out of bounds whatever s
    if hi.size == 0 or not np.isfinite(hi.min()):
        return float(lo.max(initial=-np.inf)), np.inf, -1
    k = int(np.argmin(hi))
    return float(lo.max()), float(hi[k]), k


def task_scaling(J, xd, c, lower, upper, held, values, optimal=True, max_iter=None):
    """The SNS loop: the largest ``s`` in [0, 1] with ``J u = s xd + c`` within the box.

    With the saturated set H (``held`` at first, at ``values``) and the free
    inputs F, the minimum-norm solution is ``u(s) = u_N + W (J W)^# (s xd + c
    - J u_N)`` (W selects F, ``u_N`` the saturated values), affine in s:
    ``u(s) = b + s a``.  If ``u(1)`` is in the box it is the answer;
    otherwise the largest feasible s of this H (per-input ratio bounds,
    :func:`scale_interval`) is recorded if it is the best so far, the most
    critical input is saturated at the bound it crosses, and the loop goes
    on until ``J_F`` loses rank; then the best scaled solution is returned.
    ``optimal`` adds the opt-SNS multiplier tests (T-RO 2015), which make
    the answer the largest feasible scale (the LP ``max s``):

    * at ``s = 1``, the minimum-norm multipliers of the saturated inputs,
      ``mu = ((I - (J W)^# J)(I - W))^T u`` (sign flipped at upper bounds):
      inputs with ``mu < 0`` are released;
    * at a scaled candidate with ``J_F`` square (saturating the critical
      input would end the loop), the task multiplier ``nu``
      (``J_{F - crit}^T nu = 0``, ``xd^T nu = 1``) gives the scale's rate
      ``ds = (J_i^T nu) delta`` for a saturated input moved by ``delta``; if
      one can move inward and raise s, it is swapped with the critical
      input (a simplex pivot of that LP), otherwise the candidate is
      optimal and returned.

    With a square J the first candidate is returned at once.

    Parameters
    ----------
    J : ndarray, shape (k, p)
        Task Jacobian, ``k <= p``.
    xd, c : ndarray, shape (k,)
        Scaled and fixed parts of the task.
    lower, upper : ndarray, shape (p,)
    held : ndarray of bool, shape (p,)
        Inputs fixed throughout (never released).
    values : ndarray, shape (p,)
        Their values.

    Returns
    -------
    Scaling
    """
    k, p = J.shape
    sat = np.asarray(held, bool).copy()
    uN = np.where(sat, values, 0.0)
    best = None
    max_iter = 4 * p + 4 if max_iter is None else max_iter
    for it in range(1, max_iter + 1):
        uN = np.where(sat, uN, 0.0)  # released inputs are free again
        F = np.nonzero(~sat)[0]
        JF = J[:, F]
        sv = np.linalg.svd(JF, compute_uv=False) if F.size else np.zeros(0)
        if sv.size < k or sv.min() <= RANK_TOL * max(sv.max(), 1e-300):
            break
        pinv = np.linalg.pinv(JF)
        a, b = np.zeros(p), uN.copy()
        a[F], b[F] = pinv @ xd, pinv @ (c - J @ uN)
        s_lo, s_hi, crit = scale_interval(a[F], b[F], lower[F], upper[F])
        if s_lo <= 1.0 <= s_hi:
            if optimal and _release(J, F, pinv, a + b, sat, held, upper):
                continue
            return Scaling(a + b, 1.0, sat, -1, it)
        s = min(s_hi, 1.0)
        valid = crit >= 0 and s >= max(s_lo, 0.0)
        if valid and (best is None or s > best.s):
            best = Scaling(b + s * a, s, sat.copy(), int(F[crit]), it)
        u1 = a + b
        if valid and optimal and F.size == k:
            # saturating the critical input alone would leave J_F rank deficient:
            # the scale is optimal, or a saturated input is swapped for it
            if not _release_for_scale(J, xd, F, int(F[crit]), b + s * a, sat, held, upper):
                return Scaling(b + s * a, s, sat.copy(), int(F[crit]), it)
            j = int(F[crit])
            uN[j], sat[j] = (upper[j] if a[j] > 0 else lower[j]), True
            continue
        j = int(F[crit]) if s_hi < 1.0 else int(F[np.argmax(np.maximum(u1[F] - upper[F], lower[F] - u1[F]))])
        uN[j] = np.clip(u1[j], lower[j], upper[j])
        sat[j] = True
    if best is None:
        return Scaling(np.clip(uN, lower, upper), np.nan, sat, -1, it)
    return Scaling(best.u, best.s, best.saturated, best.critical, it)


def _release_for_scale(J, xd, F, crit, u, sat, held, upper, tol=1e-12):
    """Opt-SNS for the scale: release the saturated input whose inward move raises s most; whether one was.

    With ``F' = F - {crit}`` and the multiplier ``nu`` of the task
    (``J_F'^T nu = 0``, ``xd^T nu = 1``), moving a saturated input by
    ``delta`` changes the scale by ``ds = (J_i^T nu) delta``: an input at an
    upper bound with ``J_i^T nu < 0`` (at a lower bound, ``> 0``) can move
    inward and raise s.
    """
    S = np.nonzero(sat & ~held)[0]
    if S.size == 0:
        return False
    Fp = F[F != crit]
    nu = np.linalg.lstsq(np.vstack([J[:, Fp].T, xd[None, :]]), np.r_[np.zeros(Fp.size), 1.0], rcond=None)[0]
    g = J[:, S].T @ nu
    at_upper = u[S] >= upper[S] - BOUND_TOL
    eps = tol * (1.0 + np.abs(J.T @ nu).max())
    gain = np.where(at_upper, -g, g)  # ds per unit inward move
    if gain.max() <= eps:
        return False
    sat[S[int(np.argmax(gain))]] = False
    return True


def _release(J, F, pinv, u, sat, held, upper, tol=1e-12):
    """Opt-SNS: release the saturated inputs (not ``held``) with negative multipliers; whether any was."""
    p = u.size
    S = np.nonzero(sat & ~held)[0]
    if S.size == 0:
        return False
    PW = np.zeros((p, J.shape[0]))
    PW[F] = pinv
    mu = ((np.eye(p) - PW @ J)[:, S]).T @ u
    mu = np.where(u[S] >= upper[S] - BOUND_TOL, -mu, mu)
    out = S[mu < -tol * (1.0 + np.abs(u).max())]
    sat[out] = False
    return out.size > 0


class TaskScaling(ReductionStrategy):
    """Keep the direction of the commanded task acceleration, scale its size.

    To first order the residual of eq. 7 at torque u is
    ``r(u) = B (u - u*) = kappa (a(u) - alpha_des)`` with ``a`` the achieved
    task acceleration (m/s^2) and ``kappa = 1 + h D + h^2 P`` (exact for
    servo constraints linear in q: ``R7 = kappa a + const``).  Zero task
    acceleration needs ``u_z = u* - kappa B^{-1} alpha_des``, and
    (``R7`` is eq. 7 divided by h, in m/s^2, so the factor is kappa, not the
    h of eq. 7 itself; on the seed arm the step re-solved at this ``u_z``
    leaves ``|a| / |alpha_des| = 5e-6``, at ``u* - h B^{-1} alpha_des`` 0.998)

        u(s) = u_z + s (u* - u_z),   a(u(s)) = s alpha_des,   s in [0, 1].

    If ``u_z`` is in the box, the largest feasible s follows from the
    per-input ratio bounds (:func:`task_scaling` with ``J = B``,
    ``xd = kappa alpha_des``, ``c = B u* - kappa alpha_des``; with a square
    B the SNS loop ends after this first scaling, since holding one input
    leaves ``B_F`` rank deficient).  The most critical input is held at its
    bound and ``S`` (l - 1, l) is an orthonormal basis of the directions
    orthogonal to ``alpha_des`` (for l = 2, ``S = [-a_2, a_1] / ||a||``):
    ``S R7 = 0`` makes the re-solved nonlinear step's task acceleration
    exactly parallel to ``alpha_des``.  With a square B this is frame
    independent: rotating the servo rows leaves the step unchanged.

    Fallback to ``qp`` (BoxQP, the same backend): no usable ``alpha_des``
    (missing or zero), ``u_z`` outside the box, no feasible scale,
    ``cond(S B_F) > max_condition``, or a later round of the step (the
    nonlinear step pushed another free input out; with two inputs held the
    direction cannot be kept).  ``info``: ``fallback`` (0/1), ``scale`` s
    and ``scale_drop`` 1 - s of the steps it scaled.

    No per-step optimality promise: the direction is kept at the price of
    the servo error's size (``qp`` is the per-step optimum).

    Parameters
    ----------
    max_condition : float
        Largest accepted condition number of ``S B_F``.
    backend : str
        QP backend of the fallback.
    """

    name = "sns"
    parameters = {"max_condition": 1e8, "backend": "osqp"}

    def __init__(self, **params):
        super().__init__(**params)
        if not self.params["max_condition"] >= 1:
            got = self.params["max_condition"]
            raise ParameterError("max_condition", f"expected a number >= 1 (a condition number), got {got!r}")
        self._fallback = BoxQP(backend=self.params["backend"])

    def reduce(self, task: ServoTask) -> Reduction:
        B, l = task.B, task.l
        alpha = task.alpha_des
        if task.round:
            return self._qp(task, "later round")
        if alpha is None or not np.all(np.isfinite(alpha)) or np.linalg.norm(alpha) == 0.0:
            return self._qp(task, "no alpha_des")
        xd = task.kappa * alpha
        try:
            u_z = task.u_star - np.linalg.solve(B, xd)
        except np.linalg.LinAlgError:
            return self._qp(task, "singular B")
        if np.any(u_z > task.upper + BOUND_TOL) or np.any(u_z < task.lower - BOUND_TOL):
            return self._qp(task, "u_z outside the box")
        sc = task_scaling(B, xd, B @ task.u_star - xd, task.lower, task.upper, task.held, task.held_values)
        if not np.isfinite(sc.s) or sc.critical < 0 or sc.saturated.any():
            return self._qp(task, "no feasible scale")
        j = sc.critical
        held, values = np.zeros(l, bool), np.zeros(l)
        held[j] = True
        values[j] = task.upper[j] if abs(sc.u[j] - task.upper[j]) <= abs(sc.u[j] - task.lower[j]) else task.lower[j]
        S = orthogonal_rows(alpha)
        if l > 1 and np.linalg.cond(S @ B[:, ~held]) > float(self.params["max_condition"]):
            return self._qp(task, "ill-conditioned S B_F")
        return Reduction(held, values, S, {"fallback": 0, "scale": sc.s, "scale_drop": 1.0 - sc.s})

    def _qp(self, task, reason):
        red = self._fallback.reduce(task)
        red.info.update(fallback=1, fallback_reason=reason)
        return red


def orthogonal_rows(alpha):
    """Orthonormal rows (l - 1, l) spanning the directions orthogonal to ``alpha`` (l,).

    For l = 2 exactly ``[-alpha_2, alpha_1] / ||alpha||``.
    """
    alpha = np.asarray(alpha, float)
    if alpha.size == 2:
        return np.array([[-alpha[1], alpha[0]]]) / np.linalg.norm(alpha)
    return null_space(alpha[None, :]).T
