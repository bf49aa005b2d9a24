"""The CLI through main([...]): the seed study end to end, validation, errors."""

import json

import numpy as np
import pandas as pd
import pytest

from studies.cli import main

SEED = "studies/seed_cases.toml"


@pytest.fixture(scope="module")
def seed_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("seed")
    assert main(["run", SEED, "--out", str(out), "--quiet"]) == 0
    return out


def test_run_writes_runs_timeseries_manifest_and_figure(seed_out):
    runs = pd.read_parquet(seed_out / "runs.parquet")
    assert sorted(runs["label"]) == ["A", "B", "C"]
    assert set(runs["status"]) == {"ok"}
    ts = pd.read_parquet(seed_out / "timeseries.parquet")
    assert list(ts.columns) == ["run_id", "t", "signal", "value"]
    # no [storage] signals: what the report draws, and only that
    assert set(ts["signal"]) == {"s1", "s2", "u1", "u2", "held1", "held2"}
    manifest = json.loads((seed_out / "manifest.json").read_text())
    assert manifest["study"] == "seed_cases" and manifest["versions"]["numpy"]
    assert (seed_out / "figures" / "time_histories.png").stat().st_size > 10_000
    assert not (seed_out / "parts").exists()  # consolidated


def test_stored_metrics_trace_to_timeseries(seed_out):
    runs = pd.read_parquet(seed_out / "runs.parquet").set_index("label")
    ts = pd.read_parquet(seed_out / "timeseries.parquet")
    for label in "ABC":
        rid = runs.loc[label, "run_id"]
        s1 = ts[(ts.run_id == rid) & (ts.signal == "s1")]["value"].to_numpy()
        assert runs.loc[label, "s1_max"] == pytest.approx(np.abs(s1).max())
        assert runs.loc[label, "s1_rms"] == pytest.approx(np.sqrt(np.mean(s1**2)))
    # case B clipped T1 and counted it; case C left nothing to the actuator
    assert runs.loc["B", "u1_clip_steps"] > 100 and runs.loc["B", "u1_clipped"] > 0
    assert runs.loc["C", "u1_clip_steps"] == 0


def test_resume_skips_stored_runs(seed_out, capsys):
    before = pd.read_parquet(seed_out / "runs.parquet")
    assert main(["run", SEED, "--out", str(seed_out), "--resume", "--verbose"]) == 0
    out = capsys.readouterr().out
    assert out.count("skip") == 3
    after = pd.read_parquet(seed_out / "runs.parquet")
    assert sorted(after["run_id"]) == sorted(before["run_id"])


def test_validate_prints_run_matrix(capsys):
    assert main(["validate", SEED]) == 0
    out = capsys.readouterr().out
    assert "seed_cases: 3 runs" in out and "seed" in out


BAD = [
    ("gains = { P = -1.0, D = 10.0 }", "scenario.gains.P"),
    ('h = "fast"', "scenario.h"),
    ('measurement = { kind = "psychic" }', "scenario.measurement.kind"),
    ("limits = -0.04", "scenario.limits"),
    ("trajectory = { speed = 3.0 }", "scenario.trajectory"),
    ('colour = "red"', "scenario.colour"),
]


@pytest.mark.parametrize("line, field", BAD)
def test_malformed_spec_names_the_field_exits_2_and_runs_nothing(tmp_path, capsys, line, field):
    spec = tmp_path / "bad.toml"
    spec.write_text(
        'name = "bad"\n[scenario]\ninitial_state = { q = [0,0,-0.33623458,-0.21667097,-0.18752428,-0.588] }\n'
        + line
        + "\n"
    )
    out = tmp_path / "out"
    assert main(["run", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert field in err
    assert not out.exists()


def test_missing_and_invalid_files_exit_2(tmp_path, capsys):
    assert main(["validate", str(tmp_path / "nope.toml")]) == 2
    bad = tmp_path / "x.toml"
    bad.write_text("name = [")
    assert main(["validate", str(bad)]) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_systems_and_strategies_list(capsys):
    assert main(["systems"]) == 0
    assert "two_link" in capsys.readouterr().out
    assert main(["strategies"]) == 0
    out = capsys.readouterr().out
    assert "seed" in out and "none" in out


def test_engine_is_recorded_and_the_python_reference_gives_the_same_runs(seed_out, tmp_path):
    """``--engine python``: the same metrics; ``engine`` and ``kernels`` say which ran, and the ids differ by them."""
    out = tmp_path / "python"
    assert main(["run", SEED, "--out", str(out), "--quiet", "-j", "1", "--engine", "python"]) == 0
    auto = pd.read_parquet(seed_out / "runs.parquet").set_index("label").sort_index()
    ref = pd.read_parquet(out / "runs.parquet").set_index("label").sort_index()
    assert list(auto.index) == list(ref.index) == ["A", "B", "C"]
    assert set(auto["engine"]) == {"compiled"} and set(ref["engine"]) == {"python"}
    assert auto["kernels"].nunique() == ref["kernels"].nunique() == 1 and set(auto["kernels"]) != set(ref["kernels"])
    assert set(auto["run_id"]).isdisjoint(ref["run_id"])  # a run id covers the kernels that ran
    for col in ("s1_rms", "s2_rms", "s1_max", "s2_max", "u1_time_at_limit", "ise"):
        np.testing.assert_allclose(auto[col], ref[col], rtol=1e-7, atol=1e-12, err_msg=col)
    assert json.loads((out / "manifest.json").read_text())["overrides"] == ["engine=python"]


def test_engine_compiled_refuses_a_strategy_without_kernels(capsys):
    args = ["validate", SEED, "--set", "engine=compiled", "--set", 'strategies=[{name = "lex"}]']
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "engine: the compiled loop has no kernels for the strategy 'lex'" in err
