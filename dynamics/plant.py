"""The plant, the measurement and the actuator of the closed loop.

The plant integrates the true dynamics ``M qdd + Phi_q^T lam = F + H u``,
``Phi_q qdd = -Phi_q' qd`` (index-1 form) with the classical fourth-order
Runge-Kutta method, the input held constant over each step, and projects
positions and velocities back onto ``phi = 0`` and ``Phi_q qd = 0`` after
every substep, so constraint drift stays at round-off.  Joint friction
(:mod:`dynamics.friction`) enters as the input ``u - tau(H(q)^T qd)`` at each
RK4 stage.  It shares nothing
with the controller's backward-Euler discretization.
"""

from __future__ import annotations

import numpy as np

from ._linalg import solve
from .errors import ParameterError
from .model import fused
from .tolerances import PROJECTION_ITER


class Plant:
    """RK4 integrator of a model's true dynamics with constraint projection.

    Parameters
    ----------
    model : dynamics.model.ConstrainedModel
    substeps : int
        RK4 substeps per controller step.
    compiled : bool
        Use the compiled kernel where the model has one (the Python steps
        below are the reference it is tested against).
    friction : dynamics.friction.Friction or None
        Friction in the actuated joints (None: none).
    """

    def __init__(self, model, substeps=1, compiled=True, friction=None):
        if int(substeps) < 1:
            raise ParameterError("substeps", f"expected an integer >= 1, got {substeps!r}")
        self.model, self.substeps, self.friction = model, int(substeps), friction
        self._compiled = compiled and fused(model)
        if self._compiled:
            _, A, b, c, E, Q, W_at, W_v = model.kernel_data()
            self._data = (model._mass_inverse(), A, b, c, E, Q, W_at, W_v, PROJECTION_ITER)
            # numba loads with the kernels, here
            from .compiled.kernels import plant_step, plant_step_friction

            self._plant_step = plant_step
            if friction is not None:
                self._data = (*self._data, *friction.coefficients(model.l))
                self._plant_step = plant_step_friction

    def step(self, q, y, u, dt):
        """Advance ``(q, y)`` (n,) by ``dt`` (s) with input ``u`` (l,) held.

        Natural-coordinate models run the same steps compiled
        (:func:`dynamics.compiled.kernels.plant_step`) unless ``compiled=False``.
        """
        if self._compiled:
            return self._plant_step(q, y, u, dt, self.substeps, *self._data)
        acc = self.model.accelerations if self.friction is None else self._friction_accelerations
        dt = dt / self.substeps
        for _ in range(self.substeps):
            a1 = acc(q, y, u)[0]
            q2, y2 = q + 0.5 * dt * y, y + 0.5 * dt * a1
            a2 = acc(q2, y2, u)[0]
            q3, y3 = q + 0.5 * dt * y2, y + 0.5 * dt * a2
            a3 = acc(q3, y3, u)[0]
            q4, y4 = q + dt * y3, y + dt * a3
            a4 = acc(q4, y4, u)[0]
            q = q + dt / 6 * (y + 2 * y2 + 2 * y3 + y4)
            y = y + dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
            q, y = project(self.model, q, y)
        return q, y

    def _friction_accelerations(self, q, y, u):
        """:meth:`~dynamics.model.ConstrainedModel.accelerations` with the input ``u - tau(H(q)^T y)``."""
        H = self.model.input_matrix(q)
        return self.model.accelerations(q, y, u - self.friction.torques(H.T @ y))


def project(model, q, y):
    """Mass-weighted projection onto ``phi(q) = 0`` and ``Phi_q y = 0``.

    Parameters
    ----------
    q, y : ndarray, shape (n,)

    Returns
    -------
    q, y : ndarray, shape (n,)
        The closest consistent state in the metric of ``M``.
    """
    M_inv = model._mass_inverse()
    for _ in range(PROJECTION_ITER):
        phi = model.constraints(q)
        if np.max(np.abs(phi)) < 1e-15:
            break
        Phi_q = model.constraint_jacobian(q)
        W = M_inv @ Phi_q.T
        q = q - W @ solve(Phi_q @ W, phi)
    Phi_q = model.constraint_jacobian(q)
    W = M_inv @ Phi_q.T
    y = y - W @ solve(Phi_q @ W, Phi_q @ y)
    return q, y


class Measurement:
    """What the controller reads of the plant.

    Parameters
    ----------
    kind : {"backward_difference", "exact"}
        ``backward_difference``: positions and ``(q_{i-1} - q_{i-2}) / h``
        (the known initial velocity at the first step); ``exact``: the
        plant's velocity.
    noise : float
        Standard deviation (m) of Gaussian noise added to positions.
    quantization : float
        Position quantization step (m); 0 for none.
    seed : int
        Seed of the noise generator.
    """

    KINDS = ("backward_difference", "exact")

    def __init__(self, kind="backward_difference", noise=0.0, quantization=0.0, seed=0):
        if kind not in self.KINDS:
            raise ParameterError("kind", f"expected one of {list(self.KINDS)}, got {kind!r}")
        if not (noise >= 0 and quantization >= 0):
            raise ParameterError(
                "noise", f"noise and quantization: expected numbers >= 0 (m), got {noise!r}, {quantization!r}"
            )
        self.kind, self.noise, self.quantization, self.seed = kind, float(noise), float(quantization), seed
        self.reset()

    def reset(self):
        """Start again: the noise generator at its seed, no past reading (the loop calls it before each run)."""
        self.rng = np.random.default_rng(self.seed)
        self._q_last = None

    def read(self, q, y, h, first):
        """Return the measured ``(q, y)`` of the true state ``(q, y)``."""
        qm = q
        if self.noise:
            qm = qm + self.rng.normal(0.0, self.noise, q.shape)
        if self.quantization:
            qm = np.round(qm / self.quantization) * self.quantization
        if self.kind == "exact" or first:
            ym = y
        else:
            ym = (qm - self._q_last) / h
        self._q_last = qm
        return qm, ym


def actuator_bounds(limits, l):
    """Box ``(lower, upper)`` each (l,) from a scalar or per-actuator limit.

    Parameters
    ----------
    limits : float or sequence of float, or (lower, upper) pair of arrays
        Symmetric limit ``|u_j| <= limits_j`` (N m); ``inf`` for none.
    """
    if isinstance(limits, tuple) and len(limits) == 2 and np.ndim(limits[0]) == 1:
        lower, upper = (np.asarray(b, dtype=float) for b in limits)
    else:
        upper = np.broadcast_to(np.asarray(limits, dtype=float), (l,)).copy()
        lower = -upper
    if lower.shape != (l,) or upper.shape != (l,) or np.any(np.isnan(upper)) or np.any(upper <= lower):
        raise ParameterError("limits", f"expected {l} positive limits (N m) or inf, got {limits!r}")
    return lower, upper
