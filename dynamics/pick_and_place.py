"""The standard pick-and-place cycle as a reference path in space.

The cycle industrial parallel robots are rated on (the "Adept cycle"): from
the pick point up ``lift`` (25 mm), ``width`` (305 mm) across at that
height, down ``lift`` to the place point, and back the same way, in
``cycle_time`` seconds.  Each of the six straight segments is a
minimum-jerk move that starts and ends at rest, so the path is twice
continuously differentiable in time (velocity and acceleration vanish at
the corners, no blending), and the segments' durations are in proportion
to the square roots of their lengths, so every segment reaches the same
peak acceleration (``5.77 L / T^2`` for a minimum-jerk move of length L in
time T).  Before ``t_start`` and after the last cycle the point rests at the
pick point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ParameterError


@dataclass(frozen=True)
class PickAndPlacePath:
    """``cycles`` pick-and-place cycles from ``t_start`` (s), each ``cycle_time`` (s) long.

    Parameters
    ----------
    center : tuple of 3 float
        Midpoint (m) between the pick and the place point, on the work plane.
    heading : float
        Direction of the move across (degrees from +x, in the horizontal plane).
    lift : float
        Height (m) of the vertical moves (25 mm in the standard cycle).
    width : float
        Length (m) of the move across (305 mm in the standard cycle).
    cycle_time : float
        Duration (s) of one cycle: up, across, down, up, back, down.
    t_start : float
        Time (s) the first cycle starts; at rest before.
    cycles : int
        Number of cycles, one after the other.
    """

    center: tuple = (0.0, 0.0, -0.9)
    heading: float = 0.0
    lift: float = 0.025
    width: float = 0.305
    cycle_time: float = 0.5
    t_start: float = 0.5
    cycles: int = 1

    def __post_init__(self):
        arr = np.asarray(self.center, dtype=float)
        if arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise ParameterError("center", f"expected three finite numbers [x, y, z] in m, got {self.center!r}")
        for name in ("lift", "width", "cycle_time"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ParameterError(name, f"expected a positive number, got {value!r}")
        if not (np.isfinite(self.t_start) and self.t_start >= 0):
            raise ParameterError("t_start", f"expected a time >= 0 s, got {self.t_start!r}")
        if not np.isfinite(self.heading):
            raise ParameterError("heading", f"expected a finite angle in degrees, got {self.heading!r}")
        if isinstance(self.cycles, bool) or int(self.cycles) != self.cycles or self.cycles < 1:
            raise ParameterError("cycles", f"expected an integer >= 1, got {self.cycles!r}")

    def corners(self):
        """The seven corners (7, 3) in m: pick, up, across, place, up, back, pick."""
        a = np.deg2rad(self.heading)
        across = 0.5 * self.width * np.array([np.cos(a), np.sin(a), 0.0])
        up = np.array([0.0, 0.0, self.lift])
        pick, place = np.asarray(self.center, float) - across, np.asarray(self.center, float) + across
        return np.array([pick, pick + up, place + up, place, place + up, pick + up, pick])

    def segment_times(self):
        """Start times (7,) in s of the six segments within a cycle, and the cycle's end."""
        lengths = np.linalg.norm(np.diff(self.corners(), axis=0), axis=1)
        w = np.sqrt(lengths)
        return np.concatenate([[0.0], np.cumsum(w) / w.sum() * self.cycle_time])

    @property
    def t_end(self):
        """Time (s) the last cycle ends."""
        return self.t_start + self.cycles * self.cycle_time

    def evaluate(self, t):
        """Return ``r_d, r_d', r_d''`` each of shape (3,) or (T, 3) at ``t`` (s), scalar or (T,)."""
        t = np.asarray(t, dtype=float)
        P, bounds = self.corners(), self.segment_times()
        running = (t >= self.t_start) & (t < self.t_end)
        phase = np.where(running, np.mod(t - self.t_start, self.cycle_time), 0.0)
        k = np.clip(np.searchsorted(bounds, phase, side="right") - 1, 0, 5)
        T = bounds[k + 1] - bounds[k]
        tau = np.clip((phase - bounds[k]) / T, 0.0, 1.0)
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        sd = 30 * tau**2 * (1 - tau) ** 2 / T
        sdd = 60 * tau * (1 - tau) * (1 - 2 * tau) / T**2
        d = P[k + 1] - P[k]
        run = running[..., None]
        r = np.where(run, P[k] + d * s[..., None], P[0])
        return r, np.where(run, d * sd[..., None], 0.0), np.where(run, d * sdd[..., None], 0.0)
