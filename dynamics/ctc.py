"""The CTC step: backward Euler on the DAE with servo constraints (seed eqs. 4-7).

Given the measured state ``(q0, y0)`` at ``t_{i-1}`` and ``t = t_i``, the step
solves for ``y = y_i``, ``lam = lam_i`` and ``u = u_i`` with ``q = q0 + h y``
(eq. 4 eliminated) the residuals

    R5 = M (y - y0)/h - F(q, y) + Phi_q(q)^T lam - H(q) u            (n)   eq. 5
    R6 = phi(q) / h^2                                                 (m)   eq. 6
    R7 = G_q (y - y0)/h + G_q' y + c' + D (G_q y + c) + P phi_s(q, t) (l)   eq. 7

(``F = Q - C``; the scalings make every row an acceleration or a force.)  A
step that models joint friction (:mod:`dynamics.friction`) has ``u - tau(w)``
for ``u`` in R5, ``w = H(q)^T y`` at the step's own velocity (implicit).  In a
reduced step, inputs flagged ``held`` are fixed and eq. 7 is replaced by
``S R7`` with ``S`` of shape (l_c, l), l_c the number of free inputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._linalg import solve
from .model import fused as model_fused
from .tolerances import MAX_ITER, PHI_ROUNDOFF, TOL


def no_convergence_message(max_iter, t, start):
    """What a step that did not converge says: where, and its residual at the start.

    The start residual, not the last one: after iterations that do not
    converge the last is chaotic (the same step solved in another order of
    operations ends elsewhere), the first is the step's own.
    """
    return f"Newton did not converge in {max_iter} iterations at t={t:.6g} s (start residual {start:.3g})"


@dataclass(frozen=True)
class StepResult:
    """Outcome of one CTC step.

    Attributes
    ----------
    converged : bool
    iterations : int
        Newton iterations taken.
    residual : float
        Final residual infinity norm.
    q, y : ndarray, shape (n,)
        Positions (m) and velocities (m/s) at ``t_i``.
    lam : ndarray, shape (m,)
    u : ndarray, shape (l,)
        Inputs (N m), held ones included.
    history : tuple of float
        Residual norm before each iteration and after the last.
    message : str
    """

    converged: bool
    iterations: int
    residual: float
    q: np.ndarray
    y: np.ndarray
    lam: np.ndarray
    u: np.ndarray
    history: tuple
    message: str = ""


class CTCStep:
    """Backward-Euler CTC step for a model and its servo constraints.

    Parameters
    ----------
    model : dynamics.model.ConstrainedModel
    servo : servo-constraint object (see :mod:`dynamics.servo`)
    P : float
        Position gain (1/s^2).
    D : float
        Velocity gain (1/s).
    h : float
        Time step (s).
    tol : float
        Newton tolerance on the residual infinity norm.
    max_iter : int
        Newton iteration limit.
    friction : dynamics.friction.Friction or None
        Joint friction the step models (compensates), at the step's
        velocity ``y_i``: ``R5`` gains ``+ H(q) tau(H(q)^T y)``.
    """

    def __init__(
        self,
        model,
        servo,
        P: float,
        D: float,
        h: float,
        tol: float = TOL,
        max_iter: int = MAX_ITER,
        friction=None,
    ):
        self.model, self.servo, self.friction = model, servo, friction
        none = np.empty(0)
        self._friction_data = (none, none, 1.0) if friction is None else friction.coefficients(model.l)
        self.P, self.D, self.h = float(P), float(D), float(h)
        self.tol, self.max_iter = tol, max_iter
        self.n, self.m, self.l = model.n, model.m, model.l
        self._M_h = model.mass / self.h
        fused = model_fused(model) and hasattr(servo, "linear_terms")
        self._residual = self._fused_residual if fused else self.residual_jacobian
        self._data = model.kernel_data() if fused else None
        if fused:  # numba loads with the kernels, here (not when the model is built, as ``validate`` does)
            from .compiled.kernels import ctc_residual

            self._ctc_residual = ctc_residual

    # -- residual and Jacobian ----------------------------------------------

    def residual_jacobian(
        self,
        q0: np.ndarray,
        y0: np.ndarray,
        t: float,
        y: np.ndarray,
        lam: np.ndarray,
        u: np.ndarray,
        jacobian: bool = True,
    ):
        """Residuals and Jacobian of the full step (all inputs free, S = I).

        The generic form through the model and servo interfaces; natural-
        coordinate models with linear servo constraints use the same
        mathematics compiled (:func:`dynamics.compiled.kernels.ctc_residual`).

        Returns
        -------
        R : ndarray, shape (n + m + l,)
            ``[R5, R6, R7]``.
        J : ndarray, shape (n + m + l, n + m + l), or None if not ``jacobian``
            Derivatives with respect to ``[y, lam, u]``.
        """
        model, servo, h, n, m = self.model, self.servo, self.h, self.n, self.m
        P, D = self.P, self.D
        q = q0 + h * y
        dy = y - y0
        Phi_q = model.constraint_jacobian(q)
        H = model.input_matrix(q)
        F = model.forces(q, y)
        phi_s, c, bias = servo.terms(q, t)
        G_q = servo.jacobian(q, t)
        u_f = u if self.friction is None else u - self.friction.torques(H.T @ y)

        R = np.concatenate(
            [
                self._M_h @ dy - F + Phi_q.T @ lam - H @ u_f,
                model.constraints(q) / (h * h),
                G_q @ dy / h + bias + D * (G_q @ y + c) + P * phi_s,
            ]
        )
        if not jacobian:
            return R, None
        F_q, F_y = model.forces_jacobian(q, y)
        bias_q, bias_y = servo.bias_jacobian(q, y, t)
        J = np.empty((R.size, R.size))
        J[:n, :n] = (
            self._M_h - F_y + h * (model.constraint_hessian_product(q, lam) - F_q - model.input_matrix_jacobian(q, u_f))
        )
        if self.friction is not None:
            J[:n, :n] += self._friction_jacobian(q, y, H)
        J[:n, n : n + m] = Phi_q.T
        J[:n, n + m :] = -H
        J[n : n + m, :n] = Phi_q / h
        J[n:, n:] = 0.0
        J[n + m :, :n] = (
            G_q * (1.0 / h + D + P * h) + servo.jacobian_product_jacobian(q, dy + D * h * y, t) + bias_y + h * bias_q
        )
        return R, J

    def _friction_jacobian(self, q, y, H):
        """``d(H(q) tau(w))/dy`` at fixed ``tau`` (n, n): ``H diag(tau'(w)) dw/dy``, ``w = H(q)^T y``, ``q = q0 + h y``.

        ``dw_j/dy = H[:, j] + h (d H[:, j]/dq)^T y``, the column's derivative
        from :meth:`~dynamics.model.ConstrainedModel.input_matrix_jacobian`
        of a unit input.
        """
        l, h = self.l, self.h
        slope = self.friction.slopes(H.T @ y)
        dw = np.empty((l, self.n))
        for j in range(l):
            dw[j] = H[:, j] + h * (self.model.input_matrix_jacobian(q, np.eye(l)[j]).T @ y)
        return H @ (slope[:, None] * dw)

    def _fused_residual(self, q0, y0, t, y, lam, u, jacobian=True):
        """:meth:`residual_jacobian` by the compiled kernel (natural coordinates, linear servo)."""
        G, r, c_s, bias = self.servo.linear_terms(t)
        R, J = self._ctc_residual(
            q0, y0, y, lam, u, self.h, self.P, self.D, *self._data, G, r, c_s, bias, jacobian, *self._friction_data
        )
        return R, (J if jacobian else None)

    # -- solve -----------------------------------------------------------------

    def solve(
        self,
        q0: np.ndarray,
        y0: np.ndarray,
        t: float,
        guess: tuple | None = None,
        held: np.ndarray | None = None,
        held_values: np.ndarray | None = None,
        S: np.ndarray | None = None,
    ) -> StepResult:
        """Solve the (reduced) CTC step by Newton-Raphson.

        Parameters
        ----------
        q0, y0 : ndarray, shape (n,)
            Measured state at ``t_{i-1}`` (m, m/s).
        t : float
            ``t_i`` (s), the time the servo targets refer to.
        guess : tuple (y, lam, u) or None
            Warm start; defaults to ``(y0, 0, 0)``.
        held : ndarray of bool, shape (l,) or None
            Inputs fixed at ``held_values`` (N m).
        held_values : ndarray, shape (l,) or None
        S : ndarray, shape (l_c, l) or None
            Reduction matrix; ``l_c`` must equal the number of free inputs.
            ``None`` means the identity (classical CTC).

        Raises
        ------
        ValueError
            If ``held`` is given without an ``S`` of shape (l_c, l).

        Returns
        -------
        StepResult
            Never raises for numerical trouble: a singular Jacobian or a
            non-finite or non-converging iteration gives ``converged=False``
            with a message.
        """
        n, m, l = self.n, self.m, self.l
        if guess is None:
            y, lam, u = y0.copy(), np.zeros(m), np.zeros(l)
        else:
            y, lam, u = (np.array(g, dtype=float) for g in guess)
        held = np.zeros(l, dtype=bool) if held is None else np.asarray(held, dtype=bool)
        free = ~held
        reduced = S is not None or held.any()
        if reduced:
            if S is None or np.shape(S) != (int(free.sum()), l):
                raise ValueError(
                    f"S: expected shape ({int(free.sum())}, {l}) for {int(free.sum())} free inputs, "
                    f"got {None if S is None else np.shape(S)}"
                )
            if held.any():
                u = np.where(held, held_values, u)
        history = []
        message = ""
        converged = False
        it = 0
        tol_phi = constraint_tolerance(self.tol, q0, self.h)
        for it in range(self.max_iter + 1):
            R, J = self._residual(q0, y0, t, y, lam, u)
            if reduced:
                R, J = self._reduce_rows(R, S), self._reduce_rows(J, S)[:, self._columns(free)]
            norm = float(np.max(np.abs(R)))
            history.append(norm)
            if not np.isfinite(norm):
                message = f"non-finite residual at t={t:.6g} s"
                break
            if norm <= self.tol or (norm <= tol_phi and _rows_within(R, n, m, self.tol)):
                converged = True
                break
            if it == self.max_iter:
                message = no_convergence_message(self.max_iter, t, history[0])
                break
            try:
                dx = solve(J, R)
            except np.linalg.LinAlgError:
                message = f"singular Newton Jacobian at t={t:.6g} s"
                break
            y = y - dx[:n]
            lam = lam - dx[n : n + m]
            if reduced:
                u = u.copy()
                u[free] -= dx[n + m :]
            else:
                u = u - dx[n + m :]
        return StepResult(
            converged=converged,
            iterations=it,
            residual=history[-1],
            q=q0 + self.h * y,
            y=y,
            lam=lam,
            u=u,
            history=tuple(history),
            message=message,
        )

    def _reduce_rows(self, X, S):
        """Replace the servo rows of ``X`` (residual or Jacobian) by ``S X_7``."""
        nm = self.n + self.m
        return np.concatenate([X[:nm], S @ X[nm:]])

    def _columns(self, free):
        """Column mask of ``[y, lam, u_free]`` in the full Jacobian."""
        return np.concatenate([np.ones(self.n + self.m, dtype=bool), free])

    def servo_residual(self, q0: np.ndarray, y0: np.ndarray, t: float, step: StepResult) -> np.ndarray:
        """The l servo rows ``R7`` (m/s^2) of eq. 7 at a step's solution."""
        R, _ = self._residual(q0, y0, t, step.y, step.lam, step.u, jacobian=False)
        return R[self.n + self.m :]

    # -- task linearization ------------------------------------------------------

    def task_linearization(self, q0: np.ndarray, y0: np.ndarray, t: float, step: StepResult):
        """``(B, X)``: :meth:`servo_sensitivity` ``B`` (l, l) and ``X = J_56w^{-1} J_56u`` (n + m, l).

        A change ``du`` of the inputs moves ``w = [y, lam]`` by ``-X du`` to
        first order (eqs. 5-6 kept) and the servo rows by ``B du``.
        """
        nm = self.n + self.m
        _, J = self._residual(q0, y0, t, step.y, step.lam, step.u)
        X = solve(J[:nm, :nm], J[:nm, nm:])
        return -J[nm:, :nm] @ X, X

    def predicted_start(self, full: StepResult, X: np.ndarray, B: np.ndarray, held, held_values, S):
        """Start ``(y, lam, u)`` of a reduced solve: the full step's solution moved by the linear prediction.

        With ``du_H`` the held inputs' change, ``S B_F du_F = -S B_H du_H``
        keeps the reduced servo rows to first order, and ``w = w* - X du``;
        the full solution itself where ``S B_F`` is singular.
        """
        held = np.asarray(held, dtype=bool)
        du = np.where(held, np.asarray(held_values, dtype=float) - full.u, 0.0)
        if (~held).any():
            try:
                du[~held] = solve(S @ B[:, ~held], -(S @ B[:, held]) @ du[held])
            except np.linalg.LinAlgError:
                return full.y, full.lam, full.u
        w = np.concatenate([full.y, full.lam]) - X @ du
        return w[: self.n], w[self.n :], full.u + du

    def servo_sensitivity(self, q0: np.ndarray, y0: np.ndarray, t: float, step: StepResult) -> np.ndarray:
        """``B = d r_s / d u`` (l, l) at the step's solution.

        ``r_s(u)`` is the residual ``R7`` (m/s^2) when eqs. 4-6 are solved for
        the given ``u``; by the implicit function theorem on the Newton
        Jacobian, ``B = -J_7w J_56w^{-1} J_56u`` with ``w = [y, lam]``.
        Units: (m/s^2) per (N m).
        """
        nm = self.n + self.m
        _, J = self._residual(q0, y0, t, step.y, step.lam, step.u)
        return -J[nm:, :nm] @ solve(J[:nm, :nm], J[:nm, nm:])


def constraint_tolerance(tol, q0, h):
    """Newton tolerance (m/s^2) of the constraint rows ``phi(q) / h^2`` at the state ``q0`` (n,) and step ``h`` (s).

    ``phi`` is computed to about ``eps (1 + |q|_inf^2)`` (m^2), so the rows
    cannot be driven below ``PHI_ROUNDOFF`` times that over ``h^2``; the
    tolerance is the larger of ``tol`` and that floor
    (:data:`dynamics.tolerances.PHI_ROUNDOFF`).
    """
    scale = 1.0 + float(np.max(np.abs(q0))) ** 2
    return max(tol, PHI_ROUNDOFF * np.finfo(float).eps * scale / (h * h))


def _rows_within(R, n, m, tol):
    """Whether every row of ``R`` but the constraint rows ``R[n:n + m]`` is within ``tol``."""
    return bool(np.max(np.abs(R[:n]), initial=0.0) <= tol and np.max(np.abs(R[n + m :]), initial=0.0) <= tol)
