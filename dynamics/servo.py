"""Servo constraints ``phi_s(q, t) = 0`` (seed eq. 3) and reference paths.

A servo-constraint object provides, for ``q``, ``y`` (n,) and time ``t`` (s):

* ``value(q, t)`` -> ``phi_s`` (l,);
* ``jacobian(q, t)`` -> ``G_q`` (l, n);
* ``velocity_term(t)`` -> ``c = d phi_s / dt`` (l,);
* ``bias(q, y, t)`` -> ``G_q'(q, y) y + c'(t)`` (l,), the acceleration-level
  terms of seed eq. 7 that do not multiply the acceleration;
* ``bias_jacobian(q, y, t)`` -> ``(d bias/dq, d bias/dy)`` each (l, n);
* ``jacobian_product_jacobian(q, v, t)`` -> ``d(G_q v)/dq`` (l, n).

Reference trajectories give the required point ``r_d(t)`` with its first two
derivatives and are checked against the model's workspace before a run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ParameterError
from .pick_and_place import PickAndPlacePath


@dataclass(frozen=True)
class ArctanPath:
    """The seed's path: ``x_d = x_center + (width/pi) atan(speed (t - t_center))``.

    ``y_d = y`` is constant.  Lengths in m, ``speed`` in 1/s, times in s.
    """

    width: float = 0.4
    speed: float = 3.0
    t_center: float = 5.0
    x_center: float = 0.0
    y: float = -0.6

    def __post_init__(self):
        _require_positive("speed", self.speed)

    def evaluate(self, t):
        """Return ``r_d, r_d', r_d''`` each of shape (2,) or (T, 2) at ``t`` (s), scalar or (T,)."""
        t = np.asarray(t, dtype=float)
        a = self.width / np.pi
        z = self.speed * (t - self.t_center)
        w = 1.0 + z * z
        x = self.x_center + a * np.arctan(z)
        xd = a * self.speed / w
        xdd = -2.0 * a * self.speed**2 * z / (w * w)
        zero = 0.0 * t
        return np.array([x, zero + self.y]).T, np.array([xd, zero]).T, np.array([xdd, zero]).T


@dataclass(frozen=True)
class QuinticPath:
    """Minimum-jerk point-to-point move from ``start`` to ``end`` (m), in the plane (x, y) or in space (x, y, z).

    ``r_d = start + (end - start) s(tau)``, ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``,
    ``tau = (t - t_start) / (t_end - t_start)`` clipped to [0, 1].
    """

    start: tuple = (-0.2, -0.6)
    end: tuple = (0.2, -0.6)
    t_start: float = 1.0
    t_end: float = 4.0

    def __post_init__(self):
        _require_point("start", self.start)
        _require_point("end", self.end, len(self.start))
        if not self.t_end > self.t_start:
            raise ParameterError("t_end", f"expected a time after t_start={self.t_start} s, got {self.t_end}")

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        T = self.t_end - self.t_start
        tau = np.clip((t - self.t_start) / T, 0.0, 1.0)[..., None]  # s', s'' vanish at 0 and 1
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        sd = 30 * tau**2 * (1 - tau) ** 2 / T
        sdd = 60 * tau * (1 - tau) * (1 - 2 * tau) / T**2
        d = np.asarray(self.end) - np.asarray(self.start)
        return np.asarray(self.start) + d * s, d * sd, d * sdd


@dataclass(frozen=True)
class SinusoidPath:
    """``r_d = center + amplitude * sin(2 pi frequency t + phase)`` per axis.

    ``center``, ``amplitude`` (m) and ``phase`` (rad) are (x, y) pairs or
    (x, y, z) triples; ``frequency`` in Hz.
    """

    center: tuple = (0.0, -0.6)
    amplitude: tuple = (0.1, 0.0)
    frequency: float = 0.2
    phase: tuple = (0.0, 0.0)

    def __post_init__(self):
        for name in ("center", "amplitude", "phase"):
            _require_point(name, getattr(self, name), len(self.center))
        _require_positive("frequency", self.frequency)

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)[..., None]
        w = 2 * np.pi * self.frequency
        arg = w * t + np.asarray(self.phase)
        A = np.asarray(self.amplitude)
        return (
            np.asarray(self.center) + A * np.sin(arg),
            A * w * np.cos(arg),
            -A * w * w * np.sin(arg),
        )


PATHS = {"arctan": ArctanPath, "quintic": QuinticPath, "sinusoid": SinusoidPath, "pick_and_place": PickAndPlacePath}


def make_path(kind, **params):
    """Build a reference path by name (``arctan``, ``quintic``, ``sinusoid``, ``pick_and_place``)."""
    if kind not in PATHS:
        raise ParameterError("kind", f"expected one of {sorted(PATHS)}, got {kind!r}")
    try:
        return PATHS[kind](**params)
    except TypeError as exc:
        raise ParameterError(kind, str(exc)) from None


@dataclass(frozen=True, eq=False)
class LinearServo:
    """Servo constraints linear in ``q``: ``phi_s = G q - r(t)`` (l rows).

    The first rows follow the reference path, ``r[k] = r_d(t)[path_axes[k]]``
    (x and y by default); further rows have a zero reference (e.g. a bar
    orientation, see :func:`bar_orientation_row`).
    ``G`` is constant, so ``G_q' = 0``, ``c = -r'`` and ``c' = -r''``.

    Parameters
    ----------
    G : ndarray, shape (l, n)
    path : ArctanPath | QuinticPath | SinusoidPath
    names : tuple of str, length l
        Error signal names (``s1``, ``s2``, ...).
    path_axes : tuple of int
        Path components followed by the first rows (0 = x, 1 = y).
    reach_offset : ndarray, shape (2,) or (3,), or ()
        Added to the path's points for the workspace check (the point whose
        reach limits the path, e.g. a wrist behind the end point); () for none.
    rotation : float
        Angle (rad) of the axes the two path rows are expressed in:
        ``r[:2] = R(rotation)^T r_d`` (``G``'s rows rotated alike, see
        :func:`point_rows`); 0 for the x and y axes.
    """

    G: np.ndarray
    path: object
    names: tuple
    path_axes: tuple = (0, 1)
    reach_offset: tuple = ()
    rotation: float = 0.0

    def __post_init__(self):
        l, n = self.G.shape
        if l < len(self.path_axes) or len(self.names) != l:
            raise ParameterError(
                "names", f"expected {len(self.path_axes)} or more servo rows with one name each, got {self.names}"
            )
        if self.rotation and len(self.path_axes) != 2:
            raise ParameterError("rotation", f"rotates two path rows (x, y); got path_axes {self.path_axes}")
        object.__setattr__(self, "_zeros", np.zeros((l, n)))
        object.__setattr__(self, "_cache", [None, None, None, None])
        object.__setattr__(self, "_table", {})

    @property
    def l(self):
        return self.G.shape[0]

    def reference(self, t):
        """``r, r', r''`` each (l,) or (T, l) at ``t`` (s)."""
        out = []
        for a in self.path.evaluate(t):
            full = np.zeros(a.shape[:-1] + (self.l,))
            part = a[..., list(self.path_axes)]
            # rows of R^T r_d, as row vectors r_d^T R
            full[..., : len(self.path_axes)] = part @ _rotation(self.rotation) if self.rotation else part
            out.append(full)
        return out

    def _refresh(self, t):
        row = self._table.get(t)
        if row is None:
            r, rd, rdd = self.reference(t)
            row = (r, -rd, -rdd)
        self._cache[:] = [t, *row]

    def tabulate(self, times):
        """Evaluate the reference on a time grid (s) at once, for :meth:`linear_terms`."""
        r, rd, rdd = self.reference(np.asarray(times, dtype=float))
        self._table.clear()
        self._table.update((float(t), (r[k], -rd[k], -rdd[k])) for k, t in enumerate(times))

    def linear_terms(self, t):
        """``(G, r, c, bias)`` of ``phi_s = G q - r(t)``: G (l, n), the rest (l,)."""
        if t != self._cache[0]:  # Newton iterations of a step share t
            self._refresh(t)
        _, r, c, bias = self._cache
        return self.G, r, c, bias

    def terms(self, q, t):
        """``(phi_s, c, bias)`` at once: one evaluation of the path per ``t``."""
        G, r, c, bias = self.linear_terms(t)
        return G @ q - r, c, bias

    def value(self, q, t):
        return self.terms(q, t)[0]

    def jacobian(self, q, t):
        return self.G

    def velocity_term(self, t):
        return self.linear_terms(t)[2]

    def bias(self, q, y, t):
        return self.linear_terms(t)[3]

    def bias_jacobian(self, q, y, t):
        return self._zeros, self._zeros

    def jacobian_product_jacobian(self, q, v, t):
        return self._zeros

    def errors(self, q, t):
        """Servo errors for a time series: ``q`` (T, n), ``t`` (T,) -> (T, l)."""
        return q @ self.G.T - self.reference(t)[0]

    def check(self, model, t0, t1, samples=2001):
        """Refuse before a run a path the model cannot follow (WorkspaceError)."""
        times = np.linspace(t0, t1, samples)
        points = self.path.evaluate(times)[0]
        model.check_reachable(points + np.asarray(self.reach_offset) if len(self.reach_offset) else points, times)


def point_rows(n, point, rotation=0.0):
    """Rows (2, n) of ``G`` selecting the coordinates of point ``point``.

    With ``rotation`` (rad) the coordinates along the axes rotated by it:
    ``R(rotation)^T (x, y)``, rows ``(cos, sin)`` and ``(-sin, cos)``.
    """
    G = np.zeros((2, n))
    G[:, 2 * point : 2 * point + 2] = _rotation(rotation).T
    return G


def _rotation(angle):
    """Rotation matrix (2, 2) of ``angle`` (rad)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def bar_orientation_row(n, a, b, angle):
    """Row (1, n): ``sin(angle) (xb - xa) - cos(angle) (yb - ya)``.

    Zero when the bar a -> b points along ``angle`` (rad); equal to
    ``L sin(angle - theta)`` (m) for a bar of length L at angle theta.
    """
    row = np.zeros((1, n))
    row[0, 2 * b], row[0, 2 * a] = np.sin(angle), -np.sin(angle)
    row[0, 2 * b + 1], row[0, 2 * a + 1] = -np.cos(angle), np.cos(angle)
    return row


def PointTracking(n, point, path, rotation=0.0):
    """Servo constraints ``phi_s = r_p(q) - r_d(t)`` for one point p (l = 2).

    Parameters
    ----------
    n : int
        Number of descriptor coordinates of the model.
    point : int
        Index of the tracked point (its coordinates are ``q[2p], q[2p+1]``).
    path : ArctanPath | QuinticPath | SinusoidPath
    rotation : float
        Express the error along axes rotated by this angle (rad):
        ``phi_s = R(rotation)^T (r_p(q) - r_d(t))``.  The same task, other
        servo rows.
    """
    return LinearServo(point_rows(n, point, rotation), path, ("s1", "s2"), rotation=float(rotation))


def _require_positive(field, value):
    if not (np.isfinite(value) and value > 0):
        raise ParameterError(field, f"expected a positive number, got {value!r}")


def _require_point(field, value, dims=None):
    """A point (m): two numbers [x, y] or three [x, y, z], or exactly ``dims`` of them."""
    arr = np.asarray(value, dtype=float)
    allowed = (2, 3) if dims is None else (dims,)
    if arr.ndim != 1 or arr.size not in allowed or not np.all(np.isfinite(arr)):
        expected = "two finite numbers [x, y] or three [x, y, z]" if dims is None else f"{dims} finite numbers"
        raise ParameterError(field, f"expected {expected} in m, got {value!r}")
