"""Varying a study from the command line: --set, --filter, --repeat, --version, python -m servoreduce."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from dynamics.errors import SpecError
from studies.cli import main
from studies.filters import select
from studies.overrides import apply_overrides, parse_value
from studies.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
LIMITS = ROOT / "studies" / "limits.toml"


def test_values_are_toml_and_bare_words_strings():
    assert parse_value("0.03") == 0.03 and parse_value("[0.02, 0.04]") == [0.02, 0.04]
    assert parse_value("true") is True and parse_value("five_bar") == "five_bar" and parse_value('"x y"') == "x y"
    assert parse_value("{ kind = 'exact' }") == {"kind": "exact"}


def test_overrides_reach_nested_fields_and_swept_field_paths():
    data = {"scenario": {"measurement": {"kind": "exact"}}, "axes": {"product": {"limits": [0.1]}}}
    out = apply_overrides(
        data, ["scenario.measurement.noise=1e-5", "axes.product.trajectory.speed=[1.0, 3.0]", "repeat=3"]
    )
    assert out["scenario"]["measurement"] == {"kind": "exact", "noise": 1e-5}
    assert out["axes"]["product"] == {"limits": [0.1], "trajectory.speed": [1.0, 3.0]}
    assert out["repeat"] == 3
    with pytest.raises(SpecError, match="expected PATH=VALUE"):
        apply_overrides({}, ["scenario.limits"])
    with pytest.raises(SpecError, match="scenario.h is a float, not a table"):
        apply_overrides({"scenario": {"h": 0.002}}, ["scenario.h.x=1"])


def test_an_override_is_validated_like_the_spec():
    spec, runs = load_spec(LIMITS, ["scenario.h=0.005", "axes.product.limits=[0.02, 0.04]"])
    assert {r.h for r in runs} == {0.005} and sorted({float(r.limits) for r in runs}) == [0.02, 0.04]
    with pytest.raises(SpecError, match=r"h"):
        load_spec(LIMITS, ['scenario.h="fast"'])
    with pytest.raises(SpecError, match="repeat"):
        load_spec(LIMITS, ["repeat=0"])


def test_filters_keep_matching_runs_and_name_what_is_wrong():
    _, runs = load_spec(LIMITS)
    kept = select(runs, ["strategy=qp,seed", "limits=0.04"])
    assert kept and {r.strategy for r in kept} == {"qp", "seed"} and {float(r.limits) for r in kept} == {0.04}
    assert len(kept) == len([r for r in runs if r.strategy in ("qp", "seed") and float(r.limits) == 0.04])
    with pytest.raises(SpecError, match="no such run parameter; expected one of"):
        select(runs, ["strategyy=qp"])
    with pytest.raises(SpecError, match="matches none"):
        select(runs, ["strategy=nope"])
    with pytest.raises(SpecError, match="expected KEY=VALUE"):
        select(runs, ["strategy"])


def test_run_with_set_filter_and_repeat_records_them(tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["run", str(LIMITS), "--out", str(out), "--quiet", "-j", "1"]
    argv += ["--set", "scenario.measurement.noise=1e-5", "--set", "scenario.duration=2.4"]
    argv += ["--set", "axes.product.limits=[0.03]", "--set", "axes.product.trajectory.speed=[3.0]"]
    argv += ["--filter", "strategy=qp,seed", "--repeat", "2"]
    assert main(argv) == 0
    runs = pd.read_parquet(out / "runs.parquet")
    assert sorted(runs["strategy"]) == ["qp", "qp", "seed", "seed"]
    assert set(runs["measurement.noise"]) == {1e-5} and sorted(set(runs["measurement.seed"])) == [0, 1]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["overrides"][-1] == "repeat=2" and manifest["filters"] == ["strategy=qp,seed"]
    assert manifest["spec"]["repeat"] == 2 and manifest["spec"]["scenario"]["measurement"]["noise"] == 1e-5
    assert main(["validate", str(LIMITS), "--set", 'scenario.h="x"']) == 2
    assert "scenario.h" in capsys.readouterr().err


def test_version_and_python_dash_m():
    done = subprocess.run(
        [sys.executable, "-m", "servoreduce", "--version"], capture_output=True, text=True, cwd=ROOT, check=True
    )
    assert done.stdout.startswith("servoreduce ") and len(done.stdout.split()) >= 2


def test_python_access_to_a_results_folder_and_a_run_plot(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import studies
    from reduction import simulate
    from reduction.registry import make_strategy
    from studies.runner import build

    out = tmp_path / "out"
    argv = ["run", str(LIMITS), "--out", str(out), "--quiet", "-j", "1", "--set", "scenario.duration=2.2"]
    argv += ["--filter", "strategy=seed,qp", "--filter", "limits=0.02", "--filter", "trajectory.speed=5"]
    assert main(argv) == 0
    res = studies.load(out)
    assert sorted(res.runs["variant"]) == ["qp[backend=osqp]", "seed"]  # limits.toml names qp's backend
    wide = res.signals()
    assert set(wide.index.get_level_values("run_id")) == set(res.runs["run_id"])
    assert {"variant", "s1", "u1", "held1"} <= set(wide.columns)
    one = wide.xs(res.runs["run_id"].iloc[0], level="run_id")
    assert np.all(np.diff(one.index) > 0) and one.index[-1] == pytest.approx(2.2, abs=0.011)
    _, scenarios = load_spec(LIMITS, ["scenario.duration=2.2"])
    setup, _ = build(scenarios[0])
    run = simulate(setup.replace(limits=0.02), make_strategy("seed"))
    fig = run.plot()
    ax_s, ax_u = fig.axes
    assert len(ax_s.lines) == 2 and ax_u.get_ylabel() == "torque (N m)"
    assert len(ax_u.collections) >= 1  # the at-limit shading


def test_messages_name_runs_by_variant_and_parameters():
    from studies.runner import run_name

    _, runs = load_spec(LIMITS, ['strategies=[{ name = "wls", params = { form = "redistributed" } }]'])
    name = run_name(runs[0], "0123456789abcdef")
    assert name == f"wls[form=redistributed] limits={runs[0].limits} (01234567)"


def test_a_plugin_imports_a_module_beside_it_and_the_manifest_records_its_hash(tmp_path):
    import hashlib

    (tmp_path / "helpers_for_test_plugin.py").write_text("def rows(task):\n    return task.priority[:1]\n")
    (tmp_path / "beside.py").write_text(
        "from helpers_for_test_plugin import rows\n"
        "from reduction import Reduction, ReductionStrategy\n\n\n"
        "class Beside(ReductionStrategy):\n"
        '    name = "beside"\n\n'
        "    def reduce(self, task):\n"
        "        held, values = task.clamped()\n"
        "        return Reduction.keep_rows(held, values, rows(task)[: int((~held).sum())], task.l)\n"
    )
    out = tmp_path / "out"
    argv = ["run", str(ROOT / "studies" / "seed_cases.toml"), "--out", str(out), "--quiet", "-j", "2"]
    argv += ["--plugin", str(tmp_path / "beside.py"), "--set", 'cases=[{ label = "C", strategy = "beside" }]']
    argv += ["--set", 'report.show=["C"]', "--set", "report.reference=[]"]  # the spec's A and B are gone
    assert main(argv) == 0
    runs = pd.read_parquet(out / "runs.parquet")
    assert list(runs["strategy"]) == ["beside"] and list(runs["status"]) == ["ok"]
    plugins = json.loads((out / "manifest.json").read_text())["plugins"]
    digest = hashlib.sha256((tmp_path / "beside.py").read_bytes()).hexdigest()
    assert {"path": str(tmp_path / "beside.py"), "sha256": digest} in plugins


def test_a_report_of_a_filtered_subset_goes_to_its_own_folder(small, tmp_path, capsys):
    from studies.storage import RUNS

    sub = tmp_path / "sub"
    argv = ["report", str(small), "--filter", "strategy=seed,wls", "--filter", "limits=0.05", "--out", str(sub)]
    assert main(argv) == 0
    runs = pd.read_parquet(sub / RUNS)
    assert set(runs["strategy"]) == {"seed", "wls"} and set(runs["limits"]) == {0.05} and len(runs) == 4
    ts = pd.read_parquet(sub / "timeseries.parquet")
    assert set(ts["run_id"]) == set(runs["run_id"])
    md = (sub / "report.md").read_text()
    variants = md[md.index("### Variants compared") : md.index("### Swept axes")]
    assert "## Verdict" in md and "fragile" not in variants and "| seed " in variants
    assert json.loads((sub / "manifest.json").read_text())["report_filters"] == ["strategy=seed,wls", "limits=0.05"]
    assert main(["report", str(small), "--filter", "strategy=seed"]) == 2  # no --out: the study's report stays
    assert "--out" in capsys.readouterr().err
