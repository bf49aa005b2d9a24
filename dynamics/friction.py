"""Viscous and smooth Coulomb friction in the actuated joints.

Each of the l actuated joints has a joint rate ``w_j`` (rad/s), the power
conjugate of its input torque ``u_j``: the inputs do the generalized force
``H(q) u``, so their power is ``u^T H(q)^T y`` and

    w = H(q)^T y                                                  (l)

(for a bar actuated from the ground ``w_j`` is the bar's angular velocity;
for a torque between two bars, their relative angular velocity).  The
friction torque opposing joint j is

    tau_j(w_j) = b_j w_j + F_c,j tanh(w_j / w_s)                  (N m)

with ``b_j`` the viscous coefficient (N m s/rad), ``F_c,j`` the Coulomb
torque (N m) and ``w_s`` the smoothing velocity (rad/s): ``tanh`` replaces
``sign`` (the classical Coulomb model) by a smooth function, within 1 % of
``F_c sign(w)`` for ``|w| > 2.65 w_s``, whose slope ``F_c / w_s`` at rest
keeps the dynamics differentiable (the CTC step's Newton needs its
Jacobian).  Friction acts as the generalized force

    Q_f(q, y) = -H(q) tau(H(q)^T y)                               (n, N)

so it enters the equations of motion exactly as an input ``-tau``:
``M qdd + Phi_q^T lam = F + H (u - tau)``.  Its power is
``y^T Q_f = -w^T tau(w) <= 0``: friction only dissipates (the constraint
forces do no work on consistent velocities, ``Phi_q y = 0``).

Stiffness.  Near rest the smooth Coulomb term is a damper of slope
``F_c / w_s``: with ``b`` it damps the joint rates at the rate
``lambda = max eig(S^1/2 H^T P H S^1/2)`` (1/s), ``S = diag(b + F_c / w_s)``
and ``P = M^-1 - M^-1 Phi_q^T (Phi_q M^-1 Phi_q^T)^-1 Phi_q M^-1`` the
constrained inverse mass (:meth:`Friction.stiffness`).  The plant's explicit
RK4 is stable for ``dt lambda < 2.785``; :meth:`Friction.check` refuses
``dt lambda > 2`` (:data:`STABLE_RATE`, a margin for configurations other than
the start's), ``dt`` the plant's substep: raise the substeps or ``w_s``.

Friction is in the plant (:class:`dynamics.plant.Plant`); with
``compensated`` the controller's CTC step models it too, evaluated at the
step's own velocity ``y_i`` (implicit, :class:`dynamics.ctc.CTCStep`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ParameterError

#: Largest ``dt lambda`` :meth:`Friction.check` accepts (RK4's real stability interval is 2.785).
STABLE_RATE = 2.0


def _coefficients(name, value):
    """A read-only float array (scalar or 1-d) of finite numbers >= 0, or a ParameterError naming ``name``."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(name, f"expected a number >= 0 or a list of them, got {value!r}") from None
    if arr.ndim > 1 or arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ParameterError(name, f"expected finite numbers >= 0 (one, or one per actuated joint), got {value!r}")
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class Friction:
    """Viscous and smooth Coulomb friction per actuated joint (module docstring).

    Parameters
    ----------
    viscous : float or sequence of float
        ``b_j`` (N m s/rad), one for every joint or one per input.
    coulomb : float or sequence of float
        ``F_c,j`` (N m), likewise.
    smoothing : float
        ``w_s`` (rad/s) > 0 of ``tanh(w / w_s)``.
    compensated : bool
        The controller's CTC step models the same friction (else only the
        plant has it).
    """

    viscous: float | tuple = 0.0
    coulomb: float | tuple = 0.0
    smoothing: float = 0.05
    compensated: bool = False

    def __post_init__(self):
        put = object.__setattr__
        put(self, "viscous", _coefficients("viscous", self.viscous))
        put(self, "coulomb", _coefficients("coulomb", self.coulomb))
        s = self.smoothing
        if isinstance(s, bool) or not (isinstance(s, int | float | np.number) and np.isfinite(s) and s > 0):
            raise ParameterError("smoothing", f"expected a finite number > 0 (rad/s), got {s!r}")
        put(self, "smoothing", float(s))
        if not isinstance(self.compensated, bool | np.bool_):
            raise ParameterError("compensated", f"expected true or false, got {self.compensated!r}")
        put(self, "compensated", bool(self.compensated))

    def coefficients(self, l):
        """``(b, F_c, w_s)``: the coefficients (l,) each, for a system of l inputs, and ``w_s`` (rad/s).

        Raises
        ------
        ParameterError
            If a per-input list does not have l entries.
        """
        out = []
        for name, arr in (("viscous", self.viscous), ("friction.coulomb", self.coulomb)):
            if arr.ndim == 1 and arr.size != l:
                raise ParameterError(name, f"expected one number or {l} (one per input), got {arr.size}")
            # a writable copy: numba types a read-only array apart, and one would compile the whole
            # compiled loop again for runs with friction
            out.append(np.array(np.broadcast_to(arr, (l,)), dtype=float))
        return out[0], out[1], self.smoothing

    def stiffness(self, model, q):
        """Rate ``lambda`` (1/s) at which friction's steepest slope damps the joint rates at ``q`` (n,) (module text).

        Returns
        -------
        float
        """
        M_inv = model._mass_inverse()
        Phi = model.constraint_jacobian(q)
        W = M_inv @ Phi.T
        P = M_inv - W @ np.linalg.solve(Phi @ W, W.T)
        H = model.input_matrix(q)
        b, F_c, w_s = self.coefficients(model.l)
        root = np.sqrt(b + F_c / w_s)
        return float(np.linalg.eigvalsh(root[:, None] * (H.T @ P @ H) * root[None, :]).max())

    def check(self, model, q, dt):
        """Refuse friction the plant cannot integrate: per-input lists of the wrong length, or too stiff.

        Parameters
        ----------
        model : ConstrainedModel
            The plant.
        q : ndarray, shape (n,)
            A configuration (m), the run's start.
        dt : float
            The plant's RK4 substep (s).

        Raises
        ------
        ParameterError
            Naming ``viscous``, ``coulomb`` or ``smoothing``.
        """
        self.coefficients(model.l)
        rate = self.stiffness(model, q)
        if dt * rate > STABLE_RATE:
            need = int(np.ceil(dt * rate / STABLE_RATE))
            raise ParameterError(
                "smoothing",
                f"friction damps at {rate:.4g} 1/s near rest (slope b + F_c / w_s up to "
                f"{np.max(self.viscous + self.coulomb / self.smoothing):.4g} N m s/rad): the plant's RK4 substep "
                f"{dt:.4g} s is unstable for it (expected substep * rate <= {STABLE_RATE}); expected {need} times "
                f"the plant's substeps or a larger smoothing velocity than {self.smoothing!r} rad/s",
            )

    def torques(self, w):
        """Friction torques ``tau(w)`` (..., l) in N m opposing joint rates ``w`` (..., l) in rad/s."""
        return self.viscous * w + self.coulomb * np.tanh(w / self.smoothing)

    def slopes(self, w):
        """``d tau_j / d w_j`` (..., l) in N m s/rad at joint rates ``w`` (..., l)."""
        th = np.tanh(w / self.smoothing)
        return self.viscous + self.coulomb / self.smoothing * (1.0 - th * th)

    def power(self, model, q, y):
        """Power (W) of friction, ``-w^T tau(w)`` with ``w = H(q)^T y``, at one state ``q``, ``y`` (n,)."""
        w = joint_rates(model, q, y)
        return -float(w @ self.torques(w))


def joint_rates(model, q, y):
    """Joint rates ``w = H(q)^T y`` (l,) in rad/s of the actuated joints at ``q``, ``y`` (n,)."""
    return model.input_matrix(q).T @ y
