"""Per-run metrics from a :class:`dynamics.SimulationResult`.

Notation: ``s_j(t)`` servo error of row j (m), ``u_j`` applied and ``u_j^cmd``
commanded torque (N m), ``U_j`` the limit of actuator j, steps of length h.
"""

from __future__ import annotations

import numpy as np

#: Default end (s) of the initial transient excluded by the ``*_late`` metrics.
TRANSIENT = 2.0


def run_metrics(res, transient=TRANSIENT):
    """Flat dict of metrics (see the README, "Metrics", for the formulas).

    Computed over the samples the run reached, so a failed run keeps its
    metrics up to the failure.
    """
    out = {}
    t = res.t
    h = t[1] - t[0] if t.size > 1 else 0.0
    late = t >= transient
    for j, name in enumerate(res.servo_names):
        s = np.abs(res.servo_error[:, j])
        out[f"{name}_rms"] = float(np.sqrt(np.mean(s**2)))
        out[f"{name}_max"] = float(s.max())
        out[f"{name}_iae"] = float(np.sum(s[:-1]) * h)
        out[f"{name}_max_late"] = float(s[late].max()) if late.any() else np.nan
    steps = slice(0, max(t.size - 1, 0))  # samples whose torque was applied
    u, u_cmd = res.u[steps], res.u_cmd[steps]
    for j in range(u.shape[1]):
        U = res.upper[j]
        key = f"u{j + 1}"
        a = np.abs(u[:, j])
        out[f"{key}_peak"] = float(a.max()) if a.size else np.nan
        out[f"{key}_energy"] = float(np.sum(u[:, j] ** 2) * h)
        if np.isfinite(U):
            out[f"{key}_saturated_fraction"] = float(np.mean(a >= U * (1 - 1e-9))) if a.size else np.nan
            out[f"{key}_mean_utilisation"] = float(np.mean(a) / U) if a.size else np.nan
            out[f"{key}_peak_utilisation"] = float(a.max() / U) if a.size else np.nan
            excess = np.maximum(np.abs(u_cmd[:, j]) - U, 0.0)
            out[f"{key}_clipped"] = float(np.sum(excess) * h)
            out[f"{key}_clip_steps"] = int(np.sum(excess > 1e-9))
        else:
            for m in ("saturated_fraction", "mean_utilisation", "peak_utilisation", "clipped"):
                out[f"{key}_{m}"] = np.nan  # no limit: nothing to saturate or clip
            out[f"{key}_clip_steps"] = 0
    it = res.newton_iterations[steps]
    out["newton_mean"] = float(it.mean()) if it.size else np.nan
    out["newton_max"] = int(it.max()) if it.size else 0
    out["strategy_calls"] = int(res.timings.get("strategy_calls", 0))
    out["qp_solves"] = int(res.timings.get("qp_solves", 0))
    out["steps"] = int(t.size - 1)
    for key, agg in getattr(res, "strategy_info", {}).items():
        if key != "qp_solves":
            out[f"info.{key}_sum"], out[f"info.{key}_max"] = agg["sum"], agg["max"]
    return out
