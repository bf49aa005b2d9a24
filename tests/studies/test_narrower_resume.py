"""``--resume`` with a narrower ``--filter`` or ``--set``: every stored run is kept, the report says what it covers."""

import pandas as pd

from studies.cli import main

SPEC = """
name = "narrower"
[scenario]
trajectory = { kind = "arctan", speed = 3.0 }
duration = 0.6
h = 0.005
initial_state = { q = [0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588] }
[axes.product]
limits = [0.03, 0.05]
[[strategies]]
name = "seed"
[storage]
signals = ["s", "u"]
"""


def _stored(out):
    runs = pd.read_parquet(out / "runs.parquet")
    series = pd.read_parquet(out / "timeseries.parquet", columns=["run_id"])
    return runs.set_index("run_id"), set(series["run_id"])


def test_resume_with_a_narrower_filter_or_set_keeps_every_stored_run(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    base = ["run", str(spec), "--out", str(out), "-j", "1", "--quiet"]
    assert main(base) == 0
    first, first_series = _stored(out)
    assert len(first) == 2 and first_series == set(first.index)
    capsys.readouterr()

    # a filter: nothing new to run, nothing deleted
    assert main([*base, "--resume", "--filter", "limits=0.03"]) == 0
    runs, series = _stored(out)
    assert set(runs.index) == set(first.index) and series == first_series
    pd.testing.assert_frame_equal(runs.sort_index(), first.sort_index())  # the stored runs are untouched
    said = capsys.readouterr().out
    assert "1 runs stored earlier outside this selection are kept" in said
    report = (out / "report.md").read_text()
    assert "(--filter limits=0.03) selected 1 runs; the other 1 were stored by earlier commands" in report

    # a --set that changes the grid: its new run is added, the two stored ones stay
    assert main([*base, "--resume", "--set", "axes.product.limits=[0.04]"]) == 0
    runs, series = _stored(out)
    assert set(first.index) < set(runs.index) and len(runs) == 3 and series == set(runs.index)
    assert sorted(runs["limits"]) == [0.03, 0.04, 0.05]
    report = (out / "report.md").read_text()
    assert "(--set axes.product.limits=[0.04]) selected 1 runs; the other 2 were stored" in report

    # the whole spec again, without --resume: it is the study again (the run outside it is dropped, as before)
    assert main(base) == 0
    runs, series = _stored(out)
    assert sorted(runs["limits"]) == [0.03, 0.05] and series == set(runs.index)
    assert "stored by earlier commands" not in (out / "report.md").read_text()
