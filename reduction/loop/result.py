"""The result of a closed-loop run."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class LoopOutput:
    """What a closed loop returns, the same type from both engines (time-major, up to the last sample).

    Attributes
    ----------
    t : ndarray (T,)
        Time (s).
    q, y : ndarray (T, n)
        Plant positions (m) and velocities (m/s).
    u_cmd : ndarray (T, l)
        Commanded torques (N m), NaN at the last sample.
    u_applied : ndarray (T, l)
        Torques the actuator applied (N m), NaN at the last sample.
    held : ndarray of bool (T, l)
    newton_iterations, reduction_rounds : ndarray of int (T,)
    servo_cost : ndarray (T,)
        ``sum_j w_j R7_j^2`` of the controller's solution ((m/s^2)^2).
    status, message : str
    strategy_info : dict
        ``{key: {"sum": ..., "max": ...}}`` of the strategy's ``Reduction.info``.
    controller_time, plant_time : float
        Wall time (s); NaN where a loop does not split it.
    strategy_calls, qp_solves : int
    """

    t: np.ndarray
    q: np.ndarray
    y: np.ndarray
    u_cmd: np.ndarray
    u_applied: np.ndarray
    held: np.ndarray
    newton_iterations: np.ndarray
    reduction_rounds: np.ndarray
    servo_cost: np.ndarray
    status: str
    message: str
    strategy_info: dict
    controller_time: float
    plant_time: float
    strategy_calls: int
    qp_solves: int


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Time histories of a closed-loop run, time-major.

    Sample k is the state at ``t[k]``; the torques of sample k are applied
    over ``[t[k], t[k+1]]`` (NaN at the last sample).

    Attributes
    ----------
    t : ndarray, shape (T,)
        Time (s).
    q, y : ndarray, shape (T, n)
        Plant positions (m) and velocities (m/s).
    servo_error : ndarray, shape (T, l)
        ``phi_s(q(t), t)`` of the plant (m).
    u_cmd : ndarray, shape (T, l)
        Torques the controller computed, before clipping (N m).
    u : ndarray, shape (T, l)
        Torques applied by the actuator (N m): ``u_cmd`` clipped to the box,
        after the actuator's delay, lag and rate limit if it has them.
    held : ndarray of bool, shape (T, l)
        Inputs the strategy held.
    newton_iterations : ndarray of int, shape (T,)
        Newton iterations of the step (all rounds).
    reduction_rounds : ndarray of int, shape (T,)
        Strategy calls of the step.
    servo_cost : ndarray, shape (T,)
        Weighted servo error ``sum_j w_j R7_j^2`` ((m/s^2)^2) of the
        controller's solution: 0 where all servo rows hold.
    lower, upper : ndarray, shape (l,)
        Actuator bounds (N m).
    status : str
        ``"ok"``, ``"newton_failed"``, ``"strategy_failed"`` or ``"plant_failed"``.
    message : str
    input_names, servo_names : tuple of str
    engine : str
        ``"compiled"`` or ``"python"``: the loop that ran (:mod:`reduction.loop.engine`).
    strategy_info : dict
        Per key of the strategy's ``Reduction.info`` numbers:
        ``{"sum": ..., "max": ...}`` over the run.
    strategy_calls, qp_solves : int
        Calls of the strategy and QP solves over the run.
    controller_time, plant_time : float
        Wall time (s) in the controller and in the plant (the compiled loop
        counts its whole time as ``controller_time``, ``plant_time`` NaN).
    """

    t: np.ndarray
    q: np.ndarray
    y: np.ndarray
    servo_error: np.ndarray
    u_cmd: np.ndarray
    u: np.ndarray
    held: np.ndarray
    newton_iterations: np.ndarray
    reduction_rounds: np.ndarray
    servo_cost: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    status: str
    message: str
    input_names: tuple
    servo_names: tuple
    engine: str = "python"
    strategy_info: dict = field(default_factory=dict)
    strategy_calls: int = 0
    qp_solves: int = 0
    controller_time: float = float("nan")
    plant_time: float = float("nan")

    @classmethod
    def of(cls, setup, out, engine):
        """The result of a run of ``setup`` (:class:`~reduction.loop.setup.RunSetup`) from a loop's output.

        Parameters
        ----------
        setup : RunSetup
        out : LoopOutput
            What either engine returned.
        engine : {"compiled", "python"}
        """
        fields = {f.name: getattr(out, f.name) for f in dataclasses.fields(LoopOutput) if f.name != "u_applied"}
        return cls(
            servo_error=setup.servo.errors(out.q, out.t),
            u=out.u_applied,
            lower=setup.lower,
            upper=setup.upper,
            input_names=tuple(setup.model.input_names),
            servo_names=tuple(setup.servo.names),
            engine=engine,
            **fields,
        )

    @property
    def success(self):
        return self.status == "ok"

    def to_frame(self):
        """A wide ``pandas.DataFrame`` indexed by ``t``: s1.., u1.., u1_cmd.., held1.., q1.., y1.."""
        import pandas as pd

        cols = {}
        for j, name in enumerate(self.servo_names):
            cols[name] = self.servo_error[:, j]
        for j in range(self.u.shape[1]):
            cols[f"u{j + 1}"] = self.u[:, j]
            cols[f"u{j + 1}_cmd"] = self.u_cmd[:, j]
            cols[f"held{j + 1}"] = self.held[:, j]
        for j in range(self.q.shape[1]):
            cols[f"q{j + 1}"] = self.q[:, j]
            cols[f"y{j + 1}"] = self.y[:, j]
        cols["newton_iterations"] = self.newton_iterations
        cols["servo_cost"] = self.servo_cost
        return pd.DataFrame(cols, index=pd.Index(self.t, name="t"))

    def plot(self, axes=None, transient=0.0):
        """Servo errors and applied torques against time, in the manner of the paper's figure 2.

        Left: ``s_j`` (mm); right: ``u_j`` (N m) with the limits drawn and the
        intervals where ``|u_j|`` is at its limit shaded.  Imports matplotlib
        here and leaves its backend alone.

        Parameters
        ----------
        axes : pair of matplotlib Axes or None
            Where to draw; a new figure (10 x 3.5 in) if None.
        transient : float
            Start of the plotted interval (s).

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        if axes is None:
            fig, axes = plt.subplots(1, 2, figsize=(10, 3.5), layout="constrained")
        ax_s, ax_u = axes
        shown = self.t >= transient
        t = self.t[shown]
        for j, name in enumerate(self.servo_names):
            ax_s.plot(t, 1e3 * self.servo_error[shown, j], label=name, linestyle="-" if j == 0 else "--")
        for j in range(self.u.shape[1]):
            (line,) = ax_u.plot(t, self.u[shown, j], label=f"u{j + 1}", linestyle="-" if j == 0 else "--")
            U = self.upper[j]
            if np.isfinite(U):
                ax_u.axhline(U, color="k", linewidth=0.8)
                ax_u.axhline(self.lower[j], color="k", linewidth=0.8)
                at = np.abs(self.u[shown, j]) >= U * (1 - 1e-9)
                band = dict(color=line.get_color(), alpha=0.15, transform=ax_u.get_xaxis_transform())
                ax_u.fill_between(t, 0, 1, where=at, **band)
        ax_s.set(xlabel="t (s)", ylabel="servo error (mm)")
        ax_u.set(xlabel="t (s)", ylabel="torque (N m)")
        for ax in axes:
            ax.grid(alpha=0.3)
            ax.legend(fontsize="small")
        return ax_s.figure
