"""The preview: the nominal linearization of the CTC step along the reference.

Predictive strategies know the reference ahead.  What they need of it is how
the servo task would respond to the torque if the arm were on the reference:
the nominal torque ``u_ref(t_i)`` and the task linearization
``B_ref(t_i) = d r_s / d u`` on the step grid (PREDICTIVE.md, "Preview").
They depend only on (system, trajectory, h, gains), not on the strategy or
the limits, so a study computes them once per such key.
"""

from __future__ import annotations

import numpy as np

from dynamics import CTCStep, LinearServo, NaturalCoordinateModel
from dynamics.errors import ParameterError

from ..base import Preview

#: Gauss-Newton iterations and tolerance (m) for the start on the reference.
ASSEMBLY_ITER, ASSEMBLY_TOL = 50, 1e-13


def start_on_reference(model, servo, q_guess, t=0.0):
    """A state ``(q, y)`` on the reference at ``t``: ``phi = 0``, ``phi_s = 0`` and their rates zero.

    Gauss-Newton from ``q_guess`` (n,) on ``[phi; phi_s]``, then the
    minimum-norm velocity with ``Phi_q y = 0`` and ``G_q y = -c(t)``.
    """
    q = np.array(q_guess, dtype=float)
    for _ in range(ASSEMBLY_ITER):
        F = np.concatenate([model.constraints(q), servo.value(q, t)])
        if np.max(np.abs(F)) < ASSEMBLY_TOL:
            break
        J = np.vstack([model.constraint_jacobian(q), servo.jacobian(q, t)])
        q = q - np.linalg.lstsq(J, F, rcond=None)[0]
    else:
        raise ParameterError("q0", "no state on the reference near the initial state")
    J = np.vstack([model.constraint_jacobian(q), servo.jacobian(q, t)])
    rhs = np.concatenate([np.zeros(model.m), -servo.velocity_term(t)])
    return q, np.linalg.lstsq(J, rhs, rcond=None)[0]


def nominal_preview(setup, n_steps=None, engine="auto"):
    """Run the unconstrained CTC along the reference and record ``u_ref``, ``B_ref``.

    The nominal starts on the reference with zero error and advances by the
    controller's own backward-Euler prediction (``q_i``, ``y_i`` of each
    step), so the recorded torques are those that keep the error at zero.

    Parameters
    ----------
    setup : RunSetup
        The run: the controller's model (with the friction it compensates)
        and servo constraints, its step and gains; its ``q0`` starts the search for the state on the reference.
    n_steps : int or None
        Steps to record (the run's, if None).
    engine : {"auto", "compiled", "python"}
        ``auto``: the compiled kernel (:mod:`reduction.loop.compiled.preview`)
        for a natural-coordinate model with linear servo constraints, else
        the Python loop below (the reference); the two agree to ~1e-12.

    Returns
    -------
    Preview
        Rows past a step whose Newton solve failed repeat the last good row.
    """
    model, servo, h = setup.model, setup.servo, setup.h
    n_steps = setup.n_steps if n_steps is None else int(n_steps)
    if engine not in ("auto", "compiled", "python"):
        raise ParameterError("engine", f"expected one of ['auto', 'compiled', 'python'], got {engine!r}")
    q, y = start_on_reference(model, servo, np.array(setup.q0))
    t = (np.arange(n_steps) + 1) * h
    compiled = type(model) is NaturalCoordinateModel and type(servo) is LinearServo
    if engine == "compiled" and not compiled:
        raise ParameterError("engine", "the compiled preview needs a NaturalCoordinateModel and a LinearServo")
    if compiled and engine != "python":
        return _compiled_preview(setup, q, y, t)
    ctc = CTCStep(model, servo, setup.P, setup.D, h, friction=setup.controller_friction)
    l = model.l
    if hasattr(servo, "tabulate"):
        servo.tabulate(t)
    u_ref, B_ref = np.zeros((n_steps, l)), np.zeros((n_steps, l, l))
    guess = None
    for k in range(n_steps):
        step = ctc.solve(q, y, t[k], guess)
        if not step.converged:
            u_ref[k:], B_ref[k:] = u_ref[k - 1], B_ref[k - 1]
            break
        u_ref[k], B_ref[k] = step.u, ctc.servo_sensitivity(q, y, t[k], step)
        guess = (step.y, step.lam, step.u)
        q, y = step.q, step.y
    return Preview(t=t, u_ref=u_ref, B_ref=B_ref, h=float(h))


def _compiled_preview(setup, q, y, t):
    """:func:`nominal_preview` by :func:`~reduction.loop.compiled.preview.preview_loop` from ``(q, y)`` (n,) each."""
    from dynamics.compiled import model_data, newton_work  # numba: imported by the first compiled preview
    from dynamics.tolerances import MAX_ITER, PROJECTION_ITER, TOL

    from . import engine  # noqa: F401  (first: it forgets kernel caches built from older sources)
    from .compiled.preview import preview_loop
    from .compiled.records import GainsK, ServoK

    model, l, h = setup.model, setup.model.l, setup.h
    r, rd, rdd = setup.servo.reference(t)
    tab = ServoK(np.ascontiguousarray(setup.servo.G, dtype=float), r, -rd, -rdd)
    gains = GainsK(h, setup.P, setup.D, TOL, MAX_ITER, int(setup.plant_substeps), PROJECTION_ITER)
    u_ref, B_ref = np.zeros((t.size, l)), np.zeros((t.size, l, l))
    done = preview_loop(
        q.copy(), y.copy(), model_data(model, setup.controller_friction), tab, gains, l,
        newton_work(model.n, model.m, l), u_ref, B_ref,
    )  # fmt: skip
    if done < 0:
        raise np.linalg.LinAlgError(f"singular matrix (the preview's task linearization at t={t[-1 - done]:.6g} s)")
    return Preview(t=t, u_ref=u_ref, B_ref=B_ref, h=float(h))
