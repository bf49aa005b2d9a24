"""servoreduce bound: bound.parquet of a tiny study, every run's gap to it, the ise metric."""

import json

import numpy as np
import pandas as pd
import pytest

from reduction.offline import integrated_squared_error
from studies.bound import BOUND, gap_table, grid_key, read_bound, study_scenarios
from studies.cli import main
from studies.metrics import run_metrics

TINY = """
name = "tiny_bound"
[scenario]
system = "two_link"
trajectory = {{ kind = "arctan", width = 0.4, speed = 3.0, t_center = 1.0, x_center = 0.0, y = -0.6 }}
gains = {{ P = 25.0, D = 10.0 }}
h = 0.002
duration = 1.6
initial_state = {{ offset = [0.004, 0.012] }}
{weights}
[axes.product]
limits = [0.02, 0.04]
[[strategies]]
name = "none"
[[strategies]]
name = "qp"
{bound}
"""

#: The module fixture ``tiny`` (a study and its bound) takes 2.5 min on a loaded 2-core machine, paid by
#: whichever of its tests runs first.
pytestmark = pytest.mark.timeout(600)


def write_spec(tmp_path, weights="", bound=""):
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY.format(weights=weights, bound=bound))
    return spec


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A study of 2 strategies x 2 limits and its bound."""
    root = tmp_path_factory.mktemp("tiny")
    out = root / "out"
    assert main(["run", str(write_spec(root)), "--out", str(out), "--quiet", "-j", "1"]) == 0
    assert main(["bound", str(out), "--max-iter", "6", "--quiet"]) == 0
    return out


def test_bound_parquet_has_one_row_per_grid_point(tiny):
    bound = pd.read_parquet(tiny / BOUND)
    runs = pd.read_parquet(tiny / "runs.parquet")
    assert len(bound) == 2 and sorted(bound["limits"]) == [0.02, 0.04]
    for col in (
        "grid_key",
        "ise_bound",
        "start_strategy",
        "start_run_id",
        "ise_start",
        "iterations",
        "status",
        "message",
        "wall_time",
        "trajectory.speed",
        "h",
        "gains.P",
    ):
        assert col in bound.columns, col
    assert not any(c.startswith("strategy") for c in bound.columns)
    assert set(bound["status"]) <= {"converged", "iteration_limit"}
    assert (bound["ise_bound"] <= bound["ise_start"]).all()
    assert (bound["ise_bound"] < bound["ise_start"]).any()
    # the start is the best causal run of its grid point, reproduced by the open-loop replay
    for row in bound.itertuples():
        mine = runs[runs["limits"] == row.limits]
        best = mine.loc[mine["ise"].idxmin()]
        assert row.start_run_id == best["run_id"] and row.start_strategy == best["strategy"]
        assert row.ise_start == pytest.approx(best["ise"], rel=1e-12)
        assert set(json.loads(row.run_ise)) == set(mine["run_id"])


def test_every_run_is_at_least_the_bound(tiny):
    runs = pd.read_parquet(tiny / "runs.parquet")
    gaps = gap_table(runs, read_bound(tiny))
    assert list(gaps.columns[: len(runs.columns)]) == list(runs.columns)
    assert gaps["gap"].notna().all()
    assert (gaps["gap"] >= 1 - 1e-9).all()
    assert (gaps["bound_ise"] == gaps.groupby("limits")["bound_ise"].transform("first")).all()


def test_grid_key_ignores_only_the_strategy(tiny):
    _, scenarios = study_scenarios(tiny)
    keys = {}
    for sc in scenarios.values():
        keys.setdefault(sc.limits, set()).add(grid_key(sc))
    assert all(len(k) == 1 for k in keys.values()) and len(set.union(*keys.values())) == 2


def test_study_stored_without_ise_is_re_simulated(tiny, tmp_path):
    import shutil

    old = tmp_path / "old"
    shutil.copytree(tiny, old)
    runs = pd.read_parquet(old / "runs.parquet").drop(columns=["ise"])
    runs.to_parquet(old / "runs.parquet")
    assert main(["bound", str(old), "--max-iter", "1", "--quiet"]) == 0
    bound, first = read_bound(old), read_bound(tiny)
    np.testing.assert_allclose(
        bound.sort_values("limits")["ise_start"], first.sort_values("limits")["ise_start"], rtol=1e-12
    )
    gaps = gap_table(runs, bound)  # the ise recorded by the bound
    assert (gaps["gap"] >= 1 - 1e-9).all()


def test_bound_enabled_in_the_spec_runs_with_the_study(tmp_path):
    spec = write_spec(tmp_path, bound="[bound]\nenabled = true\nmax_iter = 1\n")
    out = tmp_path / "out"
    assert main(["run", str(spec), "--out", str(out), "--quiet", "-j", "1"]) == 0
    bound = read_bound(out)
    assert len(bound) == 2 and (bound["iterations"] == 1).all()
    assert json.loads((out / "manifest.json").read_text())["spec"]["bound"]["enabled"] is True


def test_weighted_ise_metric_and_bound(tmp_path):
    spec = write_spec(tmp_path, weights="weights = [1.0, 4.0]")
    out = tmp_path / "out"
    assert main(["run", str(spec), "--out", str(out), "--quiet", "-j", "1"]) == 0
    assert main(["bound", str(out), "--max-iter", "1", "--quiet"]) == 0
    runs = pd.read_parquet(out / "runs.parquet")
    bound = read_bound(out)
    for row in bound.itertuples():
        assert row.ise_start == pytest.approx(runs[runs.limits == row.limits]["ise"].min(), rel=1e-12)
    assert (gap_table(runs, bound)["gap"] >= 1 - 1e-9).all()


def test_ise_metric_definition(seed_results):
    res = seed_results["C"]
    h = res.t[1] - res.t[0]
    s = res.servo_error
    assert run_metrics(res)["ise"] == pytest.approx(h * np.sum(s[1:] ** 2), rel=1e-12)
    w = np.array([2.0, 0.5])
    assert run_metrics(res, weights=w)["ise"] == pytest.approx(integrated_squared_error(s, h, w), rel=1e-12)


def test_bound_refuses_a_folder_without_a_study(tmp_path, capsys):
    assert main(["bound", str(tmp_path)]) == 2
    assert "manifest.json" in capsys.readouterr().err


@pytest.mark.parametrize("args", [["--max-iter", "-1"], ["-j", "0"]])
def test_bound_refuses_bad_options(tiny, args, capsys):
    assert main(["bound", str(tiny), *args]) == 2
    assert "expected" in capsys.readouterr().err


def test_bound_spec_is_validated(tmp_path, capsys):
    spec = write_spec(tmp_path, bound="[bound]\nmax_iter = -3\n")
    assert main(["validate", str(spec)]) == 2
    assert "bound.max_iter" in capsys.readouterr().err


def test_bound_backend_is_a_spec_field(tmp_path, capsys):
    from reduction.offline.qp import BACKENDS
    from studies.spec_fields import BoundSpec

    assert BoundSpec().backend == BACKENDS[0] == "riccati"
    assert set(BoundSpec.model_fields["backend"].annotation.__args__) == set(BACKENDS)
    assert main(["validate", str(write_spec(tmp_path, bound='[bound]\nbackend = "clarabel"\n'))]) == 0
    capsys.readouterr()
    assert main(["validate", str(write_spec(tmp_path, bound='[bound]\nbackend = "gurobi"\n'))]) == 2
    err = capsys.readouterr().err
    assert "bound.backend" in err and "riccati" in err


def test_stored_runs_are_found_by_their_parameters_when_their_ids_changed(seed_study, tmp_path):
    """A folder written before a strategy's code (so its run ids) changed: bound still finds every run."""
    import shutil

    import pandas as pd

    from studies.bound import grid_points, study_scenarios

    for name in ("runs.parquet", "manifest.json"):
        shutil.copy(seed_study / name, tmp_path / name)
    runs = pd.read_parquet(tmp_path / "runs.parquet")
    runs["run_id"] = [f"old{k}" for k in range(len(runs))]
    runs.to_parquet(tmp_path / "runs.parquet")
    _, scenarios = study_scenarios(tmp_path)
    assert not set(scenarios) & set(runs["run_id"])
    found = {rid for _, point in grid_points(runs, scenarios) for rid, *_ in point}
    assert found == set(runs["run_id"])
    runs.loc[0, "limits"] = 0.07  # a run whose parameters are not the spec's: not matched
    assert len({rid for _, point in grid_points(runs, scenarios) for rid, *_ in point}) == len(runs) - 1
