"""The actuator compiled: :class:`dynamics.actuator.ActuatorState` and the step's box (numba).

Step ``k`` of :func:`reduction.loop.compiled.loop.run_loop` calls
:func:`step_box` before the controller's step (the box its strategies and
its saturation test see) and :func:`apply` after it (the torque the plant
gets).  The record is :data:`~reduction.loop.compiled.records.ActuatorK`;
the lag's ``decay = e^{-h/tau}`` and ``mean = (tau/h)(1 - e^{-h/tau})`` are
computed in Python by ``ActuatorState`` and handed in, so both engines
hold the same numbers.  The arithmetic is the reference's, operation for
operation: ``c`` the command clipped to ``[lower, upper]``, delayed ``d``
steps; ``v = clip(c, v_prev - r h, v_prev + r h)``; ``u = v + (x - v) mean``,
``x <- v + (x - v) decay``; the plant gets ``clip(u, lower, upper)``.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def step_box(k, act, u_prev):
    """Step ``k``'s box into ``act.box_lower``, ``act.box_upper`` (l,) (N m).

    The magnitude box, or from the second step on, where the controller
    knows the rate (``act.known``), the reachable one
    ``[max(lower, u_prev - r h), min(upper, u_prev + r h)]``
    (:func:`dynamics.actuator.reachable_box`) around ``u_prev`` (l,), the
    controller's previous command clipped to its box (N m).
    """
    for j in range(act.lower.size):
        lo, hi = act.lower[j], act.upper[j]
        if act.known and k > 0:
            lo = max(lo, u_prev[j] - act.step_rate[j])
            hi = min(hi, u_prev[j] + act.step_rate[j])
        act.box_lower[j], act.box_upper[j] = lo, hi


@njit(cache=True)
def apply(k, c_k, act):
    """:meth:`dynamics.actuator.ActuatorState.apply` at step ``k``: the torque held, into ``act.applied[k]``.

    Parameters
    ----------
    k : int
        The step (0: the actuator starts holding the first command; the
        delay line and the lag start at it).
    c_k : ndarray (l,)
        The controller's command (N m).
    act : ActuatorK
        Its ``line``, ``v``, ``x`` are updated.
    """
    u, d = act.applied[k], act.d
    for j in range(c_k.size):
        c = min(max(c_k[j], act.lower[j]), act.upper[j])
        if k == 0:
            for i in range(d):
                act.line[i, j] = c
            act.v[j], act.x[j], u[j] = c, c, c
            continue
        if d:  # slot k % d holds c_{k-d} (or the first command): read it, then write c_k there
            slot = k % d
            c, act.line[slot, j] = act.line[slot, j], c
        v = min(max(c, act.v[j] - act.step_rate[j]), act.v[j] + act.step_rate[j])
        gap = act.x[j] - v
        u_j = v + gap * act.mean[j]
        act.v[j], act.x[j] = v, v + gap * act.decay[j]
        u[j] = min(max(u_j, act.lower[j]), act.upper[j])
