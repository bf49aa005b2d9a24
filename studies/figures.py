"""Figures in the manner of the seed's figure 2."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def time_histories(runs, timeseries, path, title=None):
    """One row per run: servo errors (mm) left, torques (N m) right, limits drawn.

    Parameters
    ----------
    runs : pandas.DataFrame
        Rows of ``runs.parquet`` to plot, in order (``label`` names the row).
    timeseries : pandas.DataFrame
        Tidy rows of those runs.
    path : path-like
        Output image (PNG).
    """
    k = len(runs)
    fig, axes = plt.subplots(k, 2, figsize=(11, 2.6 * k + 0.6), squeeze=False, sharex=True)
    for row, (_, run) in zip(axes, runs.iterrows()):
        ts = timeseries[timeseries["run_id"] == run["run_id"]]
        wide = ts.pivot(index="t", columns="signal", values="value")
        name = run["label"] or run["run_id"]
        ax_s, ax_u = row
        for sig in sorted(c for c in wide.columns if c[0] == "s" and c[1:].isdigit()):
            ax_s.plot(wide.index, 1e3 * wide[sig], label=sig, lw=1)
        ax_s.set_ylabel("servo error (mm)")
        ax_s.set_title(f"{name}: servo errors ({run['strategy']})", fontsize=10)
        ax_s.legend(loc="upper right", fontsize=8)
        ax_s.grid(alpha=0.3)
        colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        limits = np.atleast_1d(json_or_value(run["limits"]))
        for j, sig in enumerate(sorted(c for c in wide.columns if c[0] == "u" and c[1:].isdigit())):
            color = colors[j % len(colors)]
            ax_u.plot(wide.index, wide[sig], label=sig, lw=1, color=color)
            U = limits[j] if limits.size > 1 else limits[0]
            if np.isfinite(U):
                ax_u.axhline(U, color=color, ls="--", lw=0.8)
                ax_u.axhline(-U, color=color, ls="--", lw=0.8)
        ax_u.set_ylabel("torque (N m)")
        ax_u.set_title(f"{name}: applied torques, limits dashed", fontsize=10)
        ax_u.legend(loc="upper right", fontsize=8)
        ax_u.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def json_or_value(v):
    import json

    return json.loads(v) if isinstance(v, str) else v
