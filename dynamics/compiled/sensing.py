"""Encoders and the built-in velocity estimators, compiled (numba): a measurement of the compiled loop.

The mathematics of :class:`dynamics.plant.Measurement` and
:class:`dynamics.sensors.Sensors` (the references) on work arrays:

* encoders (:mod:`dynamics.joints`): the measured joints' angles
  ``theta = atan2(u_y, u_x)`` (absolute) or ``atan2(v x u, v . u)``
  (relative), noise added (drawn beforehand, row k at step k), quantized to
  ``round(theta / res) res``, and the natural coordinates reconstructed by
  Newton on ``[phi(q); rho(q, theta)] = 0`` from the last reconstruction
  (the true ``q`` at step 0), with the angle check against ``theta + pi``;
* coordinates with noise and quantization;
* the estimators of :mod:`dynamics.estimators`: the backward difference,
  its Butterworth low-pass (second-order sections in direct form II
  transposed, as ``scipy.signal.sosfilt``) and the steady-state Kalman
  filter on double integrators driven by the commanded acceleration,
  projected onto the constraints (:func:`dynamics.compiled.inplace.project`).
  The gains are the Python estimator's own, computed at its
  :meth:`~dynamics.estimators.Estimator.reset` (:func:`sensing_data`).

:func:`read` returns 0, or why a reconstruction failed
(:data:`dynamics.joints.SINGULAR`, ``NOT_CONVERGED``, ``HALF_TURN``), or
:data:`SINGULAR_PROJECTION`.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from ..joints import HALF_TURN, NOT_CONVERGED, SINGULAR
from ..tolerances import ANGLE_TOL, PROJECTION_ITER, RECONSTRUCTION_ITER, RECONSTRUCTION_TOL
from .inplace import phi_q, project
from .lu import lu_apply, lu_factor

#: The estimator kernels by the name :meth:`~dynamics.estimators.Estimator.kernel` gives.
BACKWARD_DIFFERENCE, LOWPASS, KALMAN = 0, 1, 2
KERNELS = {"backward_difference": BACKWARD_DIFFERENCE, "lowpass": LOWPASS, "kalman": KALMAN}
#: :func:`read`'s code for a singular projection of the Kalman estimate.
SINGULAR_PROJECTION = 4

#: ``noise`` (K, d) or (0, d) (d = J angles, rad, or n coordinates, m); coordinates' ``quantization`` (m);
#: ``exact`` velocities; ``encoders``; ``bar``, ``reaction`` (J, 2) point indices (``reaction`` -1: the
#: ground); ``resolution`` (J,) rad; ``estimator`` code; ``sos`` (S, 6), ``zi0`` (S, 2, n) the low-pass's
#: sections and initial state; ``gain`` (2,) the Kalman gain; ``filtered`` positions, ``instant`` velocity.
SensingK = namedtuple(
    "SensingK", "noise quantization exact encoders bar reaction resolution estimator sos zi0 gain filtered instant"
)
#: Work: ``q_last`` (n,) the last reading; ``theta`` (J,); ``Jac`` (n, n), ``F`` (n,), ``piv`` (n,) Newton's;
#: ``zi`` (S, 2, n); ``p``, ``v``, ``a``, ``p_last``, ``qt``, ``vt`` (n,) the Kalman state, the commanded
#: acceleration and scratch; ``proj`` the work of :func:`~dynamics.compiled.inplace.project` (model's m).
SensingWorkK = namedtuple("SensingWorkK", "q_last theta Jac F piv zi p v a p_last qt vt proj")


@njit(cache=True)
def _vectors(bar, reaction, j, q):
    """``u = r_b - r_a`` and ``v = r_rb - r_ra`` (zero for the ground) of joint ``j``."""
    a, b = bar[j, 0], bar[j, 1]
    ux, uy = q[2 * b] - q[2 * a], q[2 * b + 1] - q[2 * a + 1]
    if reaction[j, 0] < 0:
        return ux, uy, 0.0, 0.0
    ra, rb = reaction[j, 0], reaction[j, 1]
    return ux, uy, q[2 * rb] - q[2 * ra], q[2 * rb + 1] - q[2 * ra + 1]


@njit(cache=True)
def joint_angles(bar, reaction, q, theta):
    """:func:`dynamics.joints.joint_angles` into ``theta`` (J,) rad."""
    for j in range(theta.size):
        ux, uy, vx, vy = _vectors(bar, reaction, j, q)
        if reaction[j, 0] < 0:
            theta[j] = np.arctan2(uy, ux)
        else:
            theta[j] = np.arctan2(vx * uy - vy * ux, vx * ux + vy * uy)


@njit(cache=True)
def _add(Jac, row, point, dx, dy):
    Jac[row, 2 * point] += dx
    Jac[row, 2 * point + 1] += dy


@njit(cache=True)
def reconstruction_residual(model, bar, reaction, q, sin_t, cos_t, F, Phi):
    """``F = [phi(q); rho(q, theta)]`` (n,) (:mod:`dynamics.joints`); ``Phi = Phi_q(q)`` (m, n) is left.

    ``sin_t``, ``cos_t`` (J,): sines and cosines of the measured angles ``theta``.
    """
    _, _, A_at, A_v, b, c = model[:6]
    m, n = b.shape
    phi_q(A_at, A_v, b, q, Phi)
    for k in range(m):
        s = 0.0
        for i in range(n):
            s += (Phi[k, i] + b[k, i]) * q[i]
        F[k] = 0.5 * s + c[k]
    for j in range(sin_t.size):
        ux, uy, vx, vy = _vectors(bar, reaction, j, q)
        sn, cs = sin_t[j], cos_t[j]
        if reaction[j, 0] < 0:
            F[m + j] = ux * sn - uy * cs
        else:  # rho = v^T K u, K = [[-s, c], [-c, -s]]
            F[m + j] = vx * (-sn * ux + cs * uy) + vy * (-cs * ux - sn * uy)


@njit(cache=True)
def reconstruction_jacobian(bar, reaction, q, sin_t, cos_t, Phi, Jac):
    """The Jacobian (n, n) of :func:`reconstruction_residual` into ``Jac``, from its ``Phi``."""
    m, n = Phi.shape
    for k in range(m):
        for i in range(n):
            Jac[k, i] = Phi[k, i]
    for j in range(sin_t.size):
        row = m + j
        for i in range(n):
            Jac[row, i] = 0.0
        sn, cs = sin_t[j], cos_t[j]
        ux, uy, vx, vy = _vectors(bar, reaction, j, q)
        a, bb = bar[j, 0], bar[j, 1]
        if reaction[j, 0] < 0:
            _add(Jac, row, bb, sn, -cs)
            _add(Jac, row, a, -sn, cs)
        else:  # d rho / du = K^T v, d rho / dv = K u
            kux, kuy = -sn * ux + cs * uy, -cs * ux - sn * uy
            dux, duy = -sn * vx - cs * vy, cs * vx - sn * vy
            _add(Jac, row, bb, dux, duy)
            _add(Jac, row, a, -dux, -duy)
            _add(Jac, row, reaction[j, 1], kux, kuy)
            _add(Jac, row, reaction[j, 0], -kux, -kuy)


@njit(cache=True)
def reconstruct(model, bar, reaction, theta, q, w):
    """:func:`dynamics.joints.coordinates_from_angles` in place: ``q`` (n,) from the guess it holds.

    Returns 0, or ``SINGULAR``, ``NOT_CONVERGED``, ``HALF_TURN`` (:mod:`dynamics.joints`).
    """
    n, J = q.size, theta.size
    Jac, F, piv, Phi = w.Jac, w.F, w.piv, w.proj[0]
    sin_t, cos_t = w.qt[:J], w.vt[:J]  # free until the estimator
    for j in range(J):
        sin_t[j], cos_t[j] = np.sin(theta[j]), np.cos(theta[j])
    converged = False
    for _ in range(RECONSTRUCTION_ITER):
        reconstruction_residual(model, bar, reaction, q, sin_t, cos_t, F, Phi)
        big = 0.0
        for i in range(n):
            big = max(big, abs(F[i]))
        if big < RECONSTRUCTION_TOL:
            converged = True
            break
        reconstruction_jacobian(bar, reaction, q, sin_t, cos_t, Phi, Jac)
        if not lu_factor(Jac, n, piv):
            return SINGULAR
        lu_apply(Jac, n, piv, F)
        for i in range(n):
            q[i] -= F[i]
    if not converged:
        return NOT_CONVERGED
    angles = w.qt[:J]
    joint_angles(bar, reaction, q, angles)
    for j in range(J):
        d = angles[j] - theta[j]
        if not abs(np.arctan2(np.sin(d), np.cos(d))) < ANGLE_TOL:
            return HALF_TURN
    return 0


@njit(cache=True)
def _positions(q, k, s, model, w, qm):
    """:meth:`dynamics.sensors.Sensors.positions` (or :class:`~dynamics.plant.Measurement`'s) into ``qm``."""
    if not s.encoders:
        for i in range(q.size):
            v = q[i]
            if s.noise.shape[0]:
                v = v + s.noise[k, i]
            if s.quantization:
                v = np.round(v / s.quantization) * s.quantization
            qm[i] = v
        return 0
    theta, res = w.theta, s.resolution
    joint_angles(s.bar, s.reaction, q, theta)
    for j in range(theta.size):
        if s.noise.shape[0]:
            theta[j] = theta[j] + s.noise[k, j]
        if res[j] > 0:
            theta[j] = np.round(theta[j] / res[j]) * res[j]
    qm[:] = q if k == 0 else w.q_last  # Newton from the last reconstruction; the known q0 at the first reading
    return reconstruct(model, s.bar, s.reaction, theta, qm, w)


@njit(cache=True)
def _lowpass(sos, zi, ym):
    """``ym`` (n,) through the second-order sections ``sos`` (S, 6) with state ``zi`` (S, 2, n), in place."""
    for i in range(ym.size):
        x = ym[i]
        for r in range(sos.shape[0]):
            out = sos[r, 0] * x + zi[r, 0, i]
            zi[r, 0, i] = sos[r, 1] * x - sos[r, 4] * out + zi[r, 1, i]
            zi[r, 1, i] = sos[r, 2] * x - sos[r, 5] * out
            x = out
        ym[i] = x


@njit(cache=True)
def _kalman(y, k, h, s, model, w, qm, ym):
    """:class:`dynamics.estimators.Kalman`'s update: ``(qm, ym)`` become the estimate; False if singular."""
    p, v, a, p_last = w.p, w.v, w.a, w.p_last
    n, first = qm.size, k == 0
    for i in range(n):
        if first:  # reset: the first reading and the known velocity, corrected by the first reading (no change)
            p_prior, v_prior = qm[i], y[i]
        else:
            p_prior, v_prior = p[i] + h * v[i] + 0.5 * h * h * a[i], v[i] + h * a[i]
        innovation = qm[i] - p_prior
        p[i], v[i] = p_prior + s.gain[0] * innovation, v_prior + s.gain[1] * innovation
    if not project(p, v, model, PROJECTION_ITER, w.proj):
        return False
    if s.filtered:
        qm[:] = p
    if s.instant:
        w.qt[:] = qm
        w.vt[:] = v
        if not project(w.qt, w.vt, model, PROJECTION_ITER, w.proj):
            return False
        ym[:] = w.vt
    else:  # eq. 4's chord of the filtered positions
        for i in range(n):
            ym[i] = v[i] if first else (p[i] - p_last[i]) / h
    p_last[:] = p
    return True


@njit(cache=True)
def read(q, y, k, h, s, model, w, qm, ym):
    """The estimate ``(qm, ym)`` (n,) each of the true state ``(q, y)`` at step ``k``.

    Parameters
    ----------
    q, y : ndarray (n,)
        The plant's state (m, m/s); ``y`` is read at step 0 only (and by an exact measurement).
    k : int
    h : float
        Controller step (s).
    s : SensingK
    model : tuple
        The sensors' model data (:func:`dynamics.compiled.inplace.model_data`).
    w : SensingWorkK
    qm, ym : ndarray (n,)
        Written.

    Returns
    -------
    int
        0, a reconstruction's failure (module text) or :data:`SINGULAR_PROJECTION`.
    """
    code = _positions(q, k, s, model, w, qm)
    if code:
        return code
    if s.estimator == KALMAN:
        w.q_last[:] = qm  # the reading (the next reconstruction's guess), before qm becomes the estimate
        return 0 if _kalman(y, k, h, s, model, w, qm, ym) else SINGULAR_PROJECTION
    for i in range(qm.size):
        ym[i] = y[i] if (s.exact or k == 0) else (qm[i] - w.q_last[i]) / h
        w.q_last[i] = qm[i]
    if s.estimator == LOWPASS:
        if k == 0:
            w.zi[:] = s.zi0
        _lowpass(s.sos, w.zi, ym)
    return 0


@njit(cache=True)
def command(ym, y_step, h, w):
    """:meth:`~dynamics.sensors.Sensors.command`: the commanded acceleration ``(y_step - ym) / h`` into ``w.a``."""
    for i in range(ym.size):
        w.a[i] = (y_step[i] - ym[i]) / h


def _joint_points(joints):
    bar = np.array([j.bar for j in joints], dtype=np.int64).reshape(-1, 2)
    reaction = np.array([(-1, -1) if j.reaction is None else j.reaction for j in joints], dtype=np.int64)
    return bar, reaction.reshape(-1, 2)


def sensing_data(meas, model, h, start, n_steps):
    """A measurement packed for :func:`read`: its record, work arrays and model data.

    The noise of every step is drawn here from the measurement's generator
    (reset by the caller), in the order the Python loop draws it; a
    :class:`~dynamics.sensors.Sensors`' estimator is reset to take its gains.

    Parameters
    ----------
    meas : Measurement or Sensors
        A Sensors' estimator must name a kernel (:meth:`~dynamics.estimators.Estimator.kernel`).
    model : NaturalCoordinateModel
        The controller's model (a Sensors reads its own).
    h : float
        Controller step (s).
    start : tuple ``(q0, y0)``
        The initial state (n,) each (m, m/s).
    n_steps : int

    Returns
    -------
    SensingK, SensingWorkK, tuple
    """
    from ..estimators import EstimatorRun
    from .inplace import model_data

    sensors = getattr(meas, "kind", None) == "sensors"
    model = meas.model if sensors else model
    n, m = model.n, model.m
    joints = meas.joints if sensors and meas.resolution is not None else ()
    bar, reaction = _joint_points(joints)
    encoders = bool(joints)
    sd, d = (meas.encoder_noise, len(joints)) if encoders else (meas.noise, n)
    noise = meas.rng.normal(0.0, sd, (n_steps, d)) if sd else np.empty((0, d))
    sos, zi0, gain, filtered, instant, code = np.empty((0, 6)), np.empty((0, 2, n)), np.zeros(2), False, False, 0
    if sensors:
        est = meas.estimator
        est.reset(EstimatorRun(h=float(h), q0=np.array(start[0]), y0=np.array(start[1]), model=model))
        code = KERNELS[est.kernel()]
        if code == LOWPASS:
            sos, zi0 = np.ascontiguousarray(est.sos, dtype=float), np.ascontiguousarray(est.zi, dtype=float)
        elif code == KALMAN:
            gain = np.array(est.K, dtype=float)
            filtered, instant = est.params["positions"] == "filtered", est.params["velocity"] == "instant"
    resolution = np.array(meas.resolution if encoders else np.empty(0), dtype=float)
    exact = not sensors and meas.kind == "exact"
    quantization = 0.0 if encoders else float(meas.quantization)
    record = SensingK(noise, quantization, exact, encoders, bar, reaction, resolution, code, sos, zi0, gain,
                      filtered, instant)  # fmt: skip
    proj = (np.empty((m, n)), np.empty((n, 0)), np.empty((n, m)), np.empty((m, m)), np.empty(n), np.empty(m),
            np.empty(m, dtype=np.int64))  # fmt: skip
    e = np.empty
    work = SensingWorkK(e(n), e(len(joints)), e((n, n)), e(n), e(n, dtype=np.int64), np.zeros(zi0.shape), e(n),
                        e(n), np.zeros(n), e(n), e(n), e(n), proj)  # fmt: skip
    return record, work, model_data(model)
