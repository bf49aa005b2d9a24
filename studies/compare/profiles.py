"""Dolan–Moré performance profiles of the variants over the problems of several studies.

For problem ``p`` (a study's grid point) and variant ``v`` with value
``t_pv`` (lower is better: the score in mm, or the gap to the offline
optimum), the *performance ratio* is ``r_pv = t_pv / min_w t_pw`` and the
*profile* of ``v`` is::

    rho_v(tau) = |{p : r_pv <= tau}| / n_p,   tau >= 1,

the fraction of problems on which ``v`` is within a factor ``tau`` of the
best variant there (E. D. Dolan and J. J. Moré, *Benchmarking optimization
software with performance profiles*, Math. Program. 91, 2002).
``rho_v(1)`` is the fraction of problems ``v`` is best on (ties counted for
each), ``rho_v`` for large ``tau`` the fraction it solved at all: a problem
where ``v`` has no ok run counts as not solved (``r_pv = inf``).  Ratios
within :data:`TIE` of 1 are 1 (the same rule that makes equal scores share a
rank).  For the gap, the offline optimum takes part as one more "variant"
whose gap is 1: the ratio is a run's gap over ``min(1, best gap)``, so
``tau`` reads as "within a factor tau of the bound".
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from matplotlib import figure as mpl_figure
from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator

from .ranking import TIE

#: Candidate labelled ticks of the tau axis.
TAU_TICKS = (1, 1.1, 1.25, 1.5, 2, 3, 5, 10, 20, 50, 100, 200, 500, 1e3, 1e4, 1e5, 1e6)
#: The values of tau the profile tables show.
TABLE_TAUS = (1.0, 1.1, 1.5, 2.0, 5.0, 10.0)
_STYLES = ("-", "--", "-.", ":")


def performance_ratios(values, bound=None):
    """``r_pv``: each problem's values over the best there.

    Parameters
    ----------
    values : pandas.DataFrame
        Problems (rows) by variants (columns), values >= 0, lower better;
        NaN or inf: the variant did not solve the problem.
    bound : float or None
        A value every problem can reach that takes part in the minimum
        (1.0 for the gap: the offline optimum's); None: the variants' best.

    Returns
    -------
    pandas.DataFrame
        Same shape: ``r_pv >= 1``; 1 for the best and for values within a
        relative :data:`TIE` of it (a value of 0 ties only with 0); inf
        where the variant did not solve the problem or no variant did.
    """
    t = values.to_numpy(dtype=float, copy=True)  # (n_p, n_v)
    t[~np.isfinite(t)] = np.inf
    if np.any(t < 0):
        raise ValueError("performance_ratios: values must be >= 0 (lower is better)")
    best = t.min(axis=1, initial=np.inf) if t.size else np.full(len(values), np.inf)  # (n_p,)
    if bound is not None:
        best = np.minimum(best, bound)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = t / best[:, None]
    r[t == best[:, None]] = 1.0  # the best, 0/0 included
    r[(best[:, None] == 0) & (t > 0)] = np.inf
    r[~np.isfinite(best)] = np.inf
    r[r <= 1.0 + TIE] = 1.0
    return pd.DataFrame(r, index=values.index, columns=values.columns)


def performance_profile(ratios, taus):
    """``rho_v(tau)`` for each variant at each ``tau``.

    Parameters
    ----------
    ratios : pandas.DataFrame
        :func:`performance_ratios` (problems by variants).
    taus : sequence of float
        Values of ``tau >= 1``.

    Returns
    -------
    pandas.DataFrame
        Index ``tau``, one column per variant: the fraction of problems with
        ``r_pv <= tau`` (0 to 1).
    """
    r = ratios.to_numpy(dtype=float)  # (n_p, n_v)
    taus = np.asarray(taus, dtype=float)  # (n_tau,)
    if r.shape[0] == 0:
        return pd.DataFrame(np.nan, index=pd.Index(taus, name="tau"), columns=ratios.columns)
    rho = (r[None, :, :] <= taus[:, None, None]).mean(axis=1)  # (n_tau, n_v)
    return pd.DataFrame(rho, index=pd.Index(taus, name="tau"), columns=ratios.columns)


def tau_range(ratios):
    """The largest ``tau`` worth drawing: a little beyond the largest finite ratio, at least 2."""
    r = ratios.to_numpy(dtype=float)
    finite = r[np.isfinite(r)]
    top = float(finite.max()) if finite.size else 1.0
    return max(2.0, 1.15 * top)


def breakpoints(ratios):
    """The values of ``tau`` where some profile steps: 1, every finite ratio, and :func:`tau_range`."""
    r = ratios.to_numpy(dtype=float)
    finite = r[np.isfinite(r)]
    return np.unique(np.concatenate([[1.0], finite, [tau_range(ratios)]]))


def profile_figure(ratios, path, colours, title, save, xlabel="within a factor tau of the best on the problem"):
    """Draw the profiles of ``ratios`` as steps over ``tau`` (log axis, labelled ticks) into ``path``.

    Parameters
    ----------
    ratios : pandas.DataFrame
        :func:`performance_ratios`.
    path : pathlib.Path
        PNG file.
    colours : dict
        ``{variant: "#rrggbb"}``.
    title : str
        What is profiled (axes title).
    save : callable
        ``save(fig, path)`` (:func:`studies.report.drawing.save_png`).
    xlabel : str
        What ``tau`` measures (the axis label, before "(log scale)").
    """
    taus = breakpoints(ratios)
    rho = performance_profile(ratios, taus)
    fig = mpl_figure.Figure(figsize=(9.5, 4.6))
    ax = fig.subplots()
    for k, v in enumerate(rho.columns):
        ax.step(taus, rho[v].to_numpy(), where="post", color=colours.get(v, "#444444"),
                ls=_STYLES[(k // 8) % len(_STYLES)], lw=1.6, label=v)  # fmt: skip
    ax.set_xscale("log")
    top = tau_range(ratios)
    ax.set_xlim(1.0, top)
    ax.set_ylim(-0.02, 1.02)
    ticks = _ticks(top)
    ax.xaxis.set_major_locator(FixedLocator(ticks))
    ax.set_xticklabels([f"{t:g}" for t in ticks])
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel(f"tau: {xlabel} (log scale)")
    ax.set_ylabel("fraction of problems")
    ax.set_title(f"{title}: {len(ratios)} problems", fontsize=10)
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8, frameon=False)
    fig.subplots_adjust(left=0.08, right=0.68, bottom=0.13, top=0.92)
    save(fig, path)


def _ticks(top):
    """Labelled ticks of :data:`TAU_TICKS` up to ``top``, at least a 14th of the log axis apart (no overlap)."""
    gap = math.log(top) / 14
    ticks = [1.0]
    for t in TAU_TICKS[1:]:
        if t <= top and math.log(t) - math.log(ticks[-1]) >= gap:
            ticks.append(t)
    return ticks


def profile_table(ratios, taus=TABLE_TAUS):
    """``rho_v(tau)`` at a few ``tau`` as a frame of text cells (percent), one row per variant.

    Returns
    -------
    pandas.DataFrame
        Columns ``variant``, ``solved`` (problems with an ok run, of all),
        then ``tau = 1`` ... in percent.
    """
    rho = performance_profile(ratios, taus)
    solved = np.isfinite(ratios.to_numpy(dtype=float)).sum(axis=0)
    rows = []
    for k, v in enumerate(ratios.columns):
        row = {"variant": v, "solved": f"{solved[k]}/{len(ratios)}"}
        row.update({f"tau = {t:g}": _percent(rho.loc[t, v]) for t in taus})
        rows.append(row)
    return pd.DataFrame(rows)


def _percent(x):
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.0f} %"
