"""Per-run metrics from a :class:`dynamics.SimulationResult`.

Notation: ``s_j(t)`` servo error of row j (m), ``u_j`` applied and ``u_j^cmd``
commanded torque (N m), ``U_j`` the limit of actuator j, steps of length h.
"""

from __future__ import annotations

import numpy as np

#: Default end (s) of the initial transient excluded by the ``*_late`` metrics.
TRANSIENT = 2.0


def run_metrics(res, transient=TRANSIENT, weights=None):
    """Flat dict of metrics (see docs/metrics.md for the formulas).

    Computed over the samples the run reached, so a failed run keeps its
    metrics up to the failure.  ``weights`` (l,) are the servo row weights
    of ``ise`` (ones if None).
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
    out["strategy_calls"] = int(res.strategy_calls)
    out["qp_solves"] = int(res.qp_solves)
    out["steps"] = int(t.size - 1)
    out.update(whole_run_metrics(res, transient, weights))
    for key, agg in getattr(res, "strategy_info", {}).items():
        if key != "qp_solves":
            out[f"info.{key}_sum"], out[f"info.{key}_max"] = agg["sum"], agg["max"]
    return out


def whole_run_metrics(res, transient=TRANSIENT, weights=None):
    """Metrics of the whole run, for comparing strategies over runs rather than steps.

    * ``norm_max_late``, ``norm_rms_late``: max and RMS of ``||s(t)||`` (m),
      the Euclidean norm over the servo rows, for ``t >= transient``;
    * ``ise``: integrated squared error ``h sum_{k>=1} sum_j w_j s_j(t_k)^2``
      (m^2 s), the cost the offline optimum minimises (:mod:`reduction.offline`);
      ``w`` = ``weights``, else the result's ``weights``, else ones;
    * ``u<j>_tv`` and ``u_tv``: total variation ``sum_k |u_{k+1} - u_k|`` of the
      applied torques (N m), a measure of chattering;
    * ``u<j>_time_at_limit``: time (s) with ``|u_j|`` at its limit.
    """
    t, s = res.t, res.servo_error
    h = t[1] - t[0] if t.size > 1 else 0.0
    norm = np.sqrt(np.sum(s * s, axis=1))
    late = t >= transient
    out = {
        "norm_max_late": float(norm[late].max()) if late.any() else np.nan,
        "norm_rms_late": float(np.sqrt(np.mean(norm[late] ** 2))) if late.any() else np.nan,
        "ise": float(np.sum(s[1:] ** 2 * _row_weights(res, weights)) * h),
    }
    u = res.u[: max(t.size - 1, 0)]
    tv = np.abs(np.diff(u, axis=0)).sum(axis=0) if u.shape[0] > 1 else np.zeros(u.shape[1])
    for j in range(u.shape[1]):
        out[f"u{j + 1}_tv"] = float(tv[j])
        U = res.upper[j]
        at = np.abs(u[:, j]) >= U * (1 - 1e-9) if np.isfinite(U) else np.zeros(u.shape[0], bool)
        out[f"u{j + 1}_time_at_limit"] = float(at.sum() * h)
    out["u_tv"] = float(tv.sum())
    return out


def _row_weights(res, weights):
    """Servo row weights (l,): ``weights``, else ``res.weights``, else ones."""
    w = weights if weights is not None else getattr(res, "weights", None)
    return np.ones(res.servo_error.shape[1]) if w is None else np.asarray(w, dtype=float)


#: Window (s) behind and ahead of ``t`` searched for the nearest path point.
LAG_WINDOW = (2.0, 1.0)
#: Path points within this distance (m) of the nearest count as equally near; the lag is taken to the
#: one closest in time (a reference at rest, e.g. the flat ends of an arctan, has no single nearest point).
LAG_TIE = 1e-6
#: A lag within this (s) of the search window's edge, ``window[0]`` behind or ``window[1]`` ahead, is at the edge:
#: the nearest path point lies beyond the window, so the lag is at least that large, not measured.
LAG_EDGE_TOL = 1e-6


def path_metrics(res, reference, transient=TRANSIENT, window=LAG_WINDOW):
    """Contour error and time lag along a planar path (``None`` for tasks without one).

    The tracked point is ``p(t) = r(t) + s(t)`` on the path rows; its contour
    error is the distance to the nearest point of the path ``r(tau)`` with
    ``tau`` within ``[t - window[0], t + window[1]]`` (projected onto the
    path's polyline on the step grid), and its lag ``t - tau`` (s): positive
    when the point is behind the reference.  Of path points within
    :data:`LAG_TIE` of the nearest, the one with ``tau`` closest to ``t``
    gives the lag, so a point resting on a resting reference has none.

    Parameters
    ----------
    res : SimulationResult
    reference : callable
        ``reference(t) -> (T, d)`` path points (m) at times ``t`` (T,), d = 2 or 3;
        the first d servo errors are the tracked point's offsets from them.

    Returns
    -------
    dict
        ``contour_max_late``, ``contour_rms_late`` (m), ``lag_max_late``,
        ``lag_mean_late`` (s), ``lag_edge_late`` (count), over ``t >= transient``.

    Notes
    -----
    A sample whose nearest point lies at the window's edge (its lag within
    :data:`LAG_EDGE_TOL` of ``window[0]`` or ``-window[1]``, in whole steps,
    or of the run's start or end where they cut the window short) has no
    measured lag: the path would come nearer beyond the searched stretch.
    ``lag_edge_late`` counts those samples; where there are any,
    ``lag_max_late`` is the edge value (a bound: the lag is at least that
    large; the report shows it as "beyond") and ``lag_mean_late`` is the
    mean over the other samples (NaN if none).  Runs stored before this
    rule have no ``lag_edge_late`` and keep their edge values, which the
    report recognises by value.  ``studies/metrics.py`` does not enter run
    ids, so ``--resume`` does not recompute stored runs.
    """
    t = res.t
    r = reference(t)
    p = r + res.servo_error[:, : r.shape[1]]
    h = t[1] - t[0]
    back, ahead = int(round(window[0] / h)), int(round(window[1] / h))
    late = np.nonzero(t >= transient)[0]
    if not late.size:
        return {k: np.nan for k in ("contour_max_late", "contour_rms_late", "lag_max_late", "lag_mean_late")} | {
            "lag_edge_late": 0
        }
    from ._path_kernels import nearest_on_path  # numba: imported by the first run, not by `validate`

    contour, lag = nearest_on_path(np.ascontiguousarray(r), np.ascontiguousarray(p), t, late, back, ahead, LAG_TIE)
    k = late  # the window's extent behind and ahead of each late sample, cut at the run's ends
    edge = lag_at_edge(lag, t[k] - t[np.maximum(k - back, 0)], t[np.minimum(k + ahead, t.size - 1)] - t[k])
    shown = lag[edge] if edge.any() else lag  # at an edge: the edge value, a bound, never a measured lag
    inside = lag[~edge]
    return {
        "contour_max_late": float(contour.max()),
        "contour_rms_late": float(np.sqrt(np.mean(contour**2))),
        "lag_max_late": float(shown[np.argmax(np.abs(shown))]),
        "lag_mean_late": float(inside.mean()) if inside.size else np.nan,
        "lag_edge_late": int(edge.sum()),
    }


def servo_path_metrics(res, servo):
    """:func:`path_metrics` of a run whose first servo rows follow a path in the plane or in space, else ``{}``.

    Parameters
    ----------
    res : SimulationResult
    servo : LinearServo
        Its ``path_axes`` (0, 1) or (0, 1, 2) name the rows that track the path.
    """
    axes = tuple(getattr(servo, "path_axes", ()))
    if axes not in ((0, 1), (0, 1, 2)) or res.t.size <= 2:
        return {}
    return path_metrics(res, lambda t: servo.reference(t)[0][:, : len(axes)])


def lag_at_edge(lag, behind, ahead, tol=LAG_EDGE_TOL):
    """Where a lag (s) sits at the search window's edge: ``behind`` (s) or ``-ahead`` (s), within ``tol``.

    Parameters
    ----------
    lag : array_like
        Lags ``t - tau`` (s), any shape.
    behind, ahead : float or array_like
        The window's extent behind and ahead of ``t`` (s), broadcast with
        ``lag``; an extent of 0 (the run's last sample: nothing ahead) has no edge.

    Returns
    -------
    numpy.ndarray of bool
        Same shape as ``lag``; False where ``lag`` is NaN.
    """
    lag = np.asarray(lag, dtype=float)
    behind, ahead = np.asarray(behind, dtype=float), np.asarray(ahead, dtype=float)
    return ((np.abs(lag - behind) <= tol) & (behind > tol)) | ((np.abs(lag + ahead) <= tol) & (ahead > tol))


def nearest_on_path_reference(r, p, t, late, back, ahead, tie=LAG_TIE):
    """The NumPy reference of :func:`studies._path_kernels.nearest_on_path`: ``(contour, lag)`` (K,) each.

    Every segment of the window of each late sample, in blocks of 200 samples.
    """
    contour, lag = np.full(late.size, np.nan), np.full(late.size, np.nan)
    for c0 in range(0, late.size, 200):
        ks = late[c0 : c0 + 200]
        idx = np.clip(ks[:, None] + np.arange(-back, ahead + 1)[None, :], 0, t.size - 1)
        a, b = r[idx[:, :-1]], r[idx[:, 1:]]  # polyline segments (K, W, 2)
        d = b - a
        lam = np.clip(np.sum((p[ks, None] - a) * d, axis=2) / np.maximum(np.sum(d * d, axis=2), 1e-300), 0, 1)
        dist = np.linalg.norm(a + lam[..., None] * d - p[ks, None], axis=2)
        tau = t[idx[:, :-1]] + lam * (t[idx[:, 1:]] - t[idx[:, :-1]])  # path time of each segment's point
        dmin = dist.min(axis=1)
        near = dist <= dmin[:, None] + tie
        j = np.argmin(np.where(near, np.abs(t[ks, None] - tau), np.inf), axis=1)
        rows = np.arange(ks.size)
        contour[c0 : c0 + ks.size] = dmin
        lag[c0 : c0 + ks.size] = t[ks] - tau[rows, j]
    return contour, lag
