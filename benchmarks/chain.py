"""A serial chain of N links for the benchmark of cost against system size (``benchmarks/systems.py``).

N equal homogeneous bars from a fixed base, every joint actuated (T1 between
the ground and bar 1, Tk between bar k-1 and bar k): n = 2 (N + 1), m = N + 2,
l = N.  The task has l rows: the end point follows the seed's arctan path
(2 rows) and bars 3..N keep fixed orientations (N - 2 rows), so the tail of
the chain moves as a rigid body carried by bars 1 and 2, and the path is
reachable while point 2 (the end point minus the tail) stays within their
annulus -- the three-link arm's task, generalised (``dynamics.systems``).
"""

from __future__ import annotations

import numpy as np

from dynamics import ArctanPath
from dynamics.builder import PlanarSystem, annulus_reach
from dynamics.servo import LinearServo, bar_orientation_row, point_rows
from dynamics.systems import assemble


def chain_model(links=10, length=0.1, mass=0.05, gravity=0.0):
    """The :class:`~dynamics.model.NaturalCoordinateModel` of an N-link serial chain.

    Parameters
    ----------
    links : int
        Number of bars N (>= 3).
    length, mass : float
        Length (m) and mass (kg) of every bar.
    gravity : float
        Gravitational acceleration (m/s^2) along -y.
    """
    if links < 3:
        raise ValueError(f"links: expected 3 or more (two carry the tail), got {links}")
    ch = PlanarSystem(f"chain{links}", gravity)
    points = [ch.point("base", fixed=(0.0, 0.0))] + [ch.point(f"p{k}") for k in range(1, links)] + [ch.point("end")]
    bars = [ch.bar(points[k], points[k + 1], length=length, mass=mass) for k in range(links)]
    ch.torque("T1", bars[0])
    for k in range(1, links):
        ch.torque(f"T{k + 1}", bars[k], reaction=bars[k - 1])
    reach = annulus_reach((0.0, 0.0), 0.0, 2 * length, what="the base (point 2)")
    return ch.build(reach, dict(links=links, length=length, mass=mass, gravity=gravity))


def tail_angles(links):
    """Orientations (rad) kept by bars 3..N: a gentle downward arc from -120 to -60 degrees."""
    return np.linspace(-2 * np.pi / 3, -np.pi / 3, links - 2)


def chain_servo(model, speed=3.0):
    """End point on an arctan path and bars 3..N at :func:`tail_angles` (l = N rows).

    Point 2 then moves from (-0.07, -0.1) to (0.07, -0.1) m (times ``length / 0.1``),
    well inside the reach of bars 1 and 2.
    """
    n, links, length = model.n, model.parameters["links"], model.parameters["length"]
    angles = tail_angles(links)
    tail = length * np.array([np.cos(angles).sum(), np.sin(angles).sum()])
    path = ArctanPath(width=1.4 * length, speed=speed, t_center=5.0, x_center=tail[0], y=tail[1] - length)
    rows = [point_rows(n, links)] + [bar_orientation_row(n, k, k + 1, a) for k, a in zip(range(2, links), angles)]
    names = tuple(f"s{j + 1}" for j in range(links))
    return LinearServo(np.vstack(rows), path, names, reach_offset=tuple(-tail))


def chain_guess(model, servo):
    """A rough configuration: bars 1, 2 by two-link inverse kinematics (elbow at negative x), the tail on its angles."""
    links, L = model.parameters["links"], model.parameters["length"]
    angles = tail_angles(links)
    tail = L * np.array([np.cos(angles).sum(), np.sin(angles).sum()])
    p2 = servo.reference(0.0)[0][:2] - tail
    d = np.hypot(*p2)
    mid, normal = 0.5 * p2, np.array([-p2[1], p2[0]]) / d
    elbow = mid + np.sqrt(L * L - 0.25 * d * d) * normal
    if elbow[0] > mid[0]:
        elbow = mid - np.sqrt(L * L - 0.25 * d * d) * normal
    points = [np.zeros(2), elbow, p2]
    for a in angles:
        points.append(points[-1] + L * np.array([np.cos(a), np.sin(a)]))
    return np.concatenate(points)


def chain(links=10, h=0.002, duration=10.0, P=25.0, D=10.0, offset=(0.004, 0.012)):
    """The :class:`~reduction.RunSetup` of the N-link chain (no torque limits).

    The initial state is at rest and consistent (``phi(q0) = 0`` to 1e-13), the
    end point ``offset`` (m) off the task, the tail on its orientations.

    Returns
    -------
    RunSetup
    """
    from reduction import RunSetup

    model = chain_model(links)
    servo = chain_servo(model)
    q0 = assemble(model, servo, chain_guess(model, servo), np.concatenate([offset, np.zeros(links - 2)]))
    return RunSetup(model, servo, q0, None, h=h, duration=duration, P=P, D=D, limits=np.inf)
