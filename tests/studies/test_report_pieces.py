"""Pieces of the report: variant names from the stored defaults, axes, Pareto fronts, intervals."""

import json
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from studies import report as rp
from studies.report.time_histories import saturation_intervals, saturation_mask
from studies.runner import run_id
from studies.spec import load_spec, parse_spec
from studies.study import jsonable

ROOT = Path(__file__).resolve().parents[2]

# ------------------------------------------------------------------ pieces


def test_strategy_variant_names_only_non_default_parameters():
    assert (
        rp.strategy_variant(
            "qp", {"backend": "osqp", "regularization": None}, {"backend": "osqp", "regularization": 1e-6}
        )
        == "qp"
    )
    assert (
        rp.strategy_variant("qp", {"backend": "clarabel"}, {"backend": "osqp", "regularization": 1e-6})
        == "qp[backend=clarabel]"
    )
    assert (
        rp.strategy_variant("row-drop", {"mode": "best", "priority": "[1, 0]"}, {"mode": "best", "priority": []})
        == "row-drop[priority=[1,0]]"
    )
    assert rp.strategy_variant("mine", {"k": 2.0, "unset": float("nan")}, None) == "mine[k=2]"


def test_run_records_the_strategy_defaults_in_the_manifest(small):
    manifest = json.loads((small / "manifest.json").read_text())
    assert manifest["strategy_defaults"] == {"none": {}, "seed": {}, "wls": {"form": "active-set"}, "fragile": None}


def _strategies_copy(source, tmp_path, edit=None):
    """runs.parquet and manifest.json of ``source`` in ``tmp_path``, the manifest passed through ``edit``."""
    shutil.copy(source / "runs.parquet", tmp_path / "runs.parquet")
    manifest = json.loads((source / "manifest.json").read_text())
    (tmp_path / "manifest.json").write_text(json.dumps(edit(manifest) if edit else manifest))
    return tmp_path


def test_variants_are_named_from_the_stored_defaults_never_the_installed_strategies(
    variants_study, tmp_path, monkeypatch
):
    def forbidden(*a, **k):
        raise AssertionError("the report must not ask the installed strategies")

    for name in ("get_strategy", "registered", "make_strategy"):
        monkeypatch.setattr(f"reduction.registry.{name}", forbidden)
    res = rp.load_results(_strategies_copy(variants_study, tmp_path))
    # qp's default backend (active-set) is not among the study's: every qp variant names its backend
    assert res.variants == ("none", "seed", "row-drop", "row-drop[mode=priority]", "wls", "wls[form=redistributed]",
                            "qp[backend=clarabel]", "qp[backend=cvxpy]", "qp[backend=osqp]")  # fmt: skip

    def other_default(m):  # as if the study had run when clarabel was qp's default
        m["strategy_defaults"]["qp"]["backend"] = "clarabel"
        return m

    res = rp.load_results(_strategies_copy(variants_study, tmp_path, other_default))
    assert [v for v in res.variants if v.startswith("qp")] == ["qp", "qp[backend=cvxpy]", "qp[backend=osqp]"]
    rows = rp.render_markdown(rp.document(rp.assemble(tmp_path))).splitlines()
    assert any(r.startswith("| qp ") and "backend=clarabel, regularization=1e-06" in r for r in rows)


def test_variants_of_a_manifest_without_defaults_name_what_varies_within_the_study(variants_study, tmp_path):
    res = rp.load_results(
        _strategies_copy(variants_study, tmp_path, lambda m: {k: m[k] for k in m if k != "strategy_defaults"})
    )
    assert res.variants == (
        "none", "seed", "row-drop[mode=best]", "row-drop[mode=priority]", "wls[form=active-set]",
        "wls[form=redistributed]", "qp[backend=clarabel]", "qp[backend=cvxpy]", "qp[backend=osqp]",
    )  # fmt: skip
    (tmp_path / "manifest.json").unlink()
    assert set(rp.load_results(tmp_path).variants) == set(res.variants)  # no spec: no strategy order


def test_zip_axes_form_one_axis_and_case_parameters_are_not_axes():
    runs = pd.DataFrame({
        "variant": ["a"] * 4 + ["b"] * 4,
        "gains.P": [9.0, 9.0, 25.0, 25.0] * 2,
        "gains.D": [6.0, 6.0, 10.0, 10.0] * 2,
        "h": [0.001, 0.002] * 4,
        "limits": [0.04] * 4 + [np.inf] * 4,
        "duration": [10.0] * 8,
    })  # fmt: skip
    axes, case = rp.find_axes(runs, order=["h"])
    assert [a.columns for a in axes] == [("h",), ("gains.P", "gains.D")]
    assert axes[1].values == (9.0, 25.0) and axes[1].ticks == ("9 / 6", "25 / 10") and axes[1].numeric
    assert case == ["limits"]


def test_pareto_front_minimises_both():
    x = [1.0, 2.0, 3.0, 2.5, np.nan, 1.0]
    y = [5.0, 3.0, 1.0, 3.5, 0.1, 6.0]
    assert list(rp.pareto_front(x, y)) == [True, True, True, False, False, False]


def test_saturation_intervals_of_seed_case_c_cover_its_held_steps(seed_study):
    runs = pd.read_parquet(seed_study / "runs.parquet").set_index("label")
    ts = pd.read_parquet(seed_study / "timeseries.parquet", filters=[("run_id", "==", runs.loc["C", "run_id"])])
    wide = ts.pivot(index="t", columns="signal", values="value")
    t = wide.index.to_numpy()
    spans = saturation_intervals(t, saturation_mask(wide["u1"], 0.04, wide["held1"]))
    held_time = runs.loc["C", "u1_saturated_fraction"] * runs.loc["C", "steps"] * 0.002
    assert sum(b - a for a, b in spans) == pytest.approx(held_time, abs=1e-9)
    assert 2 <= len(spans) <= 4 and all(4.0 < a < b < 6.5 for a, b in spans)
    assert saturation_intervals([0.0, 1.0, 2.0, 3.0], [False, True, True, False]) == [(1.0, 3.0)]
    assert saturation_intervals([0.0, 1.0, 2.0], [True, False, True]) == [(0.0, 1.0), (2.0, 3.0)]


@pytest.mark.parametrize("spec", sorted((ROOT / "studies").glob("*.toml")), ids=lambda p: p.stem)
def test_spec_written_back_as_toml_expands_to_the_same_runs(spec):
    parsed, scenarios = load_spec(spec)
    text = rp.spec_toml(json.loads(json.dumps(jsonable(parsed.model_dump(mode="python")))))
    again, rescenarios = parse_spec(tomllib.loads(text))
    assert [run_id(s) for s in rescenarios] == [run_id(s) for s in scenarios]
    assert again.report == parsed.report and again.storage == parsed.storage


def test_a_strategy_has_one_colour_in_every_report_and_its_variants_share_the_hue():
    from studies.report.load import STRATEGY_COLOURS, strategy_colour, variant_colours

    one = pd.DataFrame({"variant": ["none", "seed", "qp"], "strategy": ["none", "seed", "qp"]})
    two = pd.DataFrame(
        {"variant": ["qp", "qp[backend=clarabel]", "mine", "seed"], "strategy": ["qp", "qp", "mine", "seed"]}
    )
    a = variant_colours(one, ["none", "seed", "qp"])
    b = variant_colours(two, ["qp", "qp[backend=clarabel]", "mine", "seed"])
    assert a["seed"] == b["seed"] == STRATEGY_COLOURS["seed"] and a["qp"] == b["qp"] == STRATEGY_COLOURS["qp"]
    shade = b["qp[backend=clarabel]"]
    assert shade != b["qp"] and len(set(b.values())) == 4
    rgb = [int(shade[i : i + 2], 16) for i in (1, 3, 5)]
    base = [int(STRATEGY_COLOURS["qp"][i : i + 2], 16) for i in (1, 3, 5)]
    assert all(c <= d for c, d in zip(rgb, base))  # the same hue, darker
    assert strategy_colour("mine") == strategy_colour("mine") == b["mine"]  # a plugin: by a stable hash


def test_time_history_lanes_mark_real_saturation_and_draw_held_inputs_apart():
    """A strategy holding an input inside the box (as mpc does) is not drawn as at its limit."""
    from matplotlib.figure import Figure

    from studies.report.time_lanes import draw_lanes, lanes_of, make_trace

    t = np.round(np.arange(0, 1.0, 0.01), 6)
    u1 = np.where((t >= 0.2) & (t < 0.4), 0.04, 0.01)  # at the limit 0.2-0.4 s
    held1 = ((t >= 0.6) & (t < 0.8)).astype(float)  # held inside the box 0.6-0.8 s
    wide = pd.DataFrame({"s1": 0.0 * t, "u1": u1, "held1": held1}, index=pd.Index(t, name="t"))
    trace = make_trace(pd.Series({"run_id": "r", "variant": "x", "limits": 0.04, "status": "ok"}), wide)
    assert trace.at_limit == {1: [(0.2, 0.4)]} and trace.held == {1: [(0.6, 0.8)]}
    ax = Figure().subplots()
    draw_lanes(ax, lanes_of([trace]), {"x": "C0"})

    def spans(gid):
        return [(round(p.get_x(), 6), round(p.get_x() + p.get_width(), 6)) for p in ax.patches if p.get_gid() == gid]

    assert spans("at_limit") == [(0.2, 0.4)]
    assert spans("held") == [(0.6, 0.8)]  # a bar of its own, not an at-limit one
    assert [t.get_text() for t in ax.get_yticklabels()] == ["x u1"]
