"""Synthetic results folders for the comparison tests: runs.parquet, timeseries.parquet, manifest.json written
directly (no simulation), fast enough for 10^4 runs."""

import json

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

STRATEGIES = ("none", "seed", "qp", "wls")
SIGNALS = ("s1", "s2", "u1", "u2")


def synthetic_folder(root, name, limits, speeds, seeds, samples=100, bound=False, fail_every=0):
    """A results folder of ``len(limits) * len(speeds) * 4 * seeds`` runs; returns its runs frame.

    Each run's servo errors (m) are ``s1 = A sin(w t + phi)``, ``s2 = A/2 cos(w t + phi)`` with ``A`` growing
    with the strategy's position in :data:`STRATEGIES` (so ``none`` scores best), the torques (N m)
    ``u1 = 0.04 sin(0.7 t + k)``, ``u2 = -0.03 cos(t + k)``; its stored ``s1_rms``, ``s2_rms`` are those of the
    samples.  ``fail_every``: every so many runs has status ``strategy_failed``.  ``bound``: a
    ``bound.parquet`` whose bound at each grid point is 0.8 times its smallest ISE.
    """
    root.mkdir(parents=True)
    axes = (np.arange(len(limits)), np.arange(len(speeds)), np.arange(len(STRATEGIES)), np.arange(seeds))
    li, si, ki, seed = (a.ravel() for a in np.meshgrid(*axes, indexing="ij"))
    n = li.size
    rng = np.random.default_rng(len(name))
    amp = 1e-3 * (1.0 + ki + 0.2 * si) * (1.0 + 0.05 * rng.random(n))  # (n,) m
    phi = rng.random(n) * 6.0
    t = np.arange(samples) * 0.05  # (samples,) s
    arg = 1.3 * t[None, :] + phi[:, None]  # (n, samples)
    k = np.arange(n)[:, None]
    values = np.stack([amp[:, None] * np.sin(arg), 0.5 * amp[:, None] * np.cos(arg),
                       0.04 * np.sin(0.7 * t[None, :] + k), -0.03 * np.cos(t[None, :] + k)], axis=1)  # fmt: skip
    ids = [f"{name}{j:06d}" for j in range(n)]
    status = np.array(["ok"] * n, dtype=object)
    if fail_every:
        status[::fail_every] = "strategy_failed"
    norm = np.sqrt(values[:, 0] ** 2 + values[:, 1] ** 2)  # (n, samples)
    runs = pd.DataFrame({
        "run_id": ids, "label": "", "system": "two_link", "strategy": np.array(STRATEGIES)[ki], "status": status,
        "message": "", "limits": np.array(limits, float)[li], "trajectory.speed": np.array(speeds, float)[si],
        "measurement.seed": seed, "s1_rms": np.sqrt((values[:, 0] ** 2).mean(1)),
        "s2_rms": np.sqrt((values[:, 1] ** 2).mean(1)), "norm_rms_late": np.sqrt((norm**2).mean(1)),
        "norm_max_late": norm.max(1), "ise": 0.05 * (norm**2).sum(1),
        "u_tv": np.abs(np.diff(values[:, 2], axis=1)).sum(1),
        "wall_time": 0.01 + 0.001 * ki,
    })  # fmt: skip
    runs.to_parquet(root / "runs.parquet", index=False)
    tidy = pa.table({
        "run_id": pa.DictionaryArray.from_arrays(np.repeat(np.arange(n, dtype=np.int32), 4 * samples), ids),
        "t": np.tile(t, 4 * n),
        "signal": pa.DictionaryArray.from_arrays(np.tile(np.repeat(np.arange(4, dtype=np.int32), samples), n), SIGNALS),
        "value": values.ravel(),
    })  # fmt: skip
    tidy = tidy.cast(pa.schema([("run_id", pa.string()), ("t", pa.float64()), ("signal", pa.string()),
                                ("value", pa.float64())]))  # fmt: skip
    pq.write_table(tidy, root / "timeseries.parquet", use_dictionary=["run_id", "signal"])
    axes = {"product": {"limits": list(limits), "trajectory.speed": list(speeds)}}
    spec = {"name": name, "repeat": seeds, "axes": axes,
            "strategies": [{"name": s} for s in STRATEGIES], "report": {}}  # fmt: skip
    manifest = {"study": name, "description": f"synthetic {name}", "spec": spec,
                "strategy_defaults": {s: {} for s in STRATEGIES}}  # fmt: skip
    (root / "manifest.json").write_text(json.dumps(manifest))
    if bound:
        _bound(root, runs)
    return runs


def _bound(root, runs):
    rows = []
    for j, (_, g) in enumerate(runs.groupby(["limits", "trajectory.speed"])):
        rows.append({"grid_key": f"{j:016x}", "ise_bound": 0.8 * g["ise"].min(), "status": "ok", "message": "",
                     "run_ise": json.dumps(dict(zip(g["run_id"], g["ise"].astype(float))))})  # fmt: skip
    pd.DataFrame(rows).to_parquet(root / "bound.parquet", index=False)
