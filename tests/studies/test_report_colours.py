"""The report's colours (distinct in CIE Lab, stable, the built-ins' kept) and its log axes' tick labels."""

import itertools
import re
from pathlib import Path

import pandas as pd
import pytest
from matplotlib.figure import Figure

from studies.report.colours import (
    MIN_DELTA_E,
    PLUGIN_PALETTE,
    STRATEGY_COLOURS,
    delta_e,
    min_delta_e,
    srgb_to_lab,
    strategy_colour,
    variant_colours,
)
from studies.report.drawing import g_formatter

ROOT = Path(__file__).resolve().parents[2]
PREDICTIVE = ["none", "seed", "row-drop", "wls", "qp[backend=daqp]", "lex", "sns", "mpc", "mpc[mode=priority]"]


def _runs(variants):
    return pd.DataFrame({"variant": variants, "strategy": [re.sub(r"\[.*", "", v) for v in variants]})


def test_lab_conversion_gives_the_reference_values_of_white_black_and_srgb_primaries():
    assert srgb_to_lab("#ffffff") == pytest.approx((100.0, 0.0, 0.0), abs=0.01)
    assert srgb_to_lab("#000000") == pytest.approx((0.0, 0.0, 0.0), abs=0.01)
    assert srgb_to_lab("#ff0000") == pytest.approx((53.24, 80.09, 67.20), abs=0.05)  # CIE Lab of sRGB red, D65
    assert srgb_to_lab("#0000ff") == pytest.approx((32.30, 79.19, -107.86), abs=0.05)
    assert delta_e("#ff0000", "#ff0000") == 0.0 and delta_e("#ffffff", "#000000") == pytest.approx(100.0, abs=0.01)


def test_the_built_in_colours_are_pairwise_distinct_and_a_plugins_colour_is_none_of_theirs():
    assert min_delta_e(STRATEGY_COLOURS.values()) >= MIN_DELTA_E
    assert len(PLUGIN_PALETTE) >= 8 and min_delta_e(PLUGIN_PALETTE) >= MIN_DELTA_E
    for c in PLUGIN_PALETTE:
        assert min(delta_e(c, b) for b in STRATEGY_COLOURS.values()) > MIN_DELTA_E
    for name in ("mine", "fragile", "my_plugin", "wls2"):
        c = strategy_colour(name)
        assert min(delta_e(c, b) for b in STRATEGY_COLOURS.values()) > MIN_DELTA_E, name
        assert strategy_colour(name) == c  # stable: from the name alone


def test_a_reports_variants_keep_the_built_in_colours_and_are_pairwise_apart():
    colours = variant_colours(_runs(PREDICTIVE), PREDICTIVE)
    assert {v: colours[v] for v in ("none", "seed", "wls", "mpc")} == {
        v: STRATEGY_COLOURS[v] for v in ("none", "seed", "wls", "mpc")
    }
    assert colours["qp[backend=daqp]"] == STRATEGY_COLOURS["qp"]  # the first variant of qp
    assert delta_e(colours["mpc"], colours["mpc[mode=priority]"]) >= MIN_DELTA_E  # not two purples alike
    assert min_delta_e(colours.values()) >= MIN_DELTA_E
    plugins = ["wls", "mine", "qp", "fragile", "alpha", "beta", "gamma", "alpha[k=2]"]
    runs = _runs(plugins)
    colours = variant_colours(runs, plugins)
    assert colours["wls"] == STRATEGY_COLOURS["wls"] and colours["qp"] == STRATEGY_COLOURS["qp"]
    assert min_delta_e(colours.values()) >= MIN_DELTA_E
    for v in ("mine", "fragile", "alpha", "beta", "gamma"):
        assert min(delta_e(colours[v], b) for b in STRATEGY_COLOURS.values()) > MIN_DELTA_E
    assert variant_colours(runs, plugins) == colours  # deterministic
    # a plugin listed before the built-ins never takes a built-in's colour, nor moves it
    first = variant_colours(_runs(["mine", "seed", "none"]), ["mine", "seed", "none"])
    assert first["seed"] == STRATEGY_COLOURS["seed"] and first["none"] == STRATEGY_COLOURS["none"]


def test_every_pair_of_colours_of_the_bundled_studies_is_apart():
    """Up to 12 variants (as many as a time-history figure draws); beyond, not every pair can be 25 apart."""
    from studies import report as rp

    checked = 0
    for folder in sorted((ROOT / "results").glob("*/runs.parquet")):
        res = rp.load_results(folder.parent)
        if len(res.colours) > 12:
            continue
        checked += 1
        pairs = itertools.combinations(res.colours.items(), 2)
        close = [(a, b, round(delta_e(x, y), 1)) for (a, x), (b, y) in pairs if delta_e(x, y) < MIN_DELTA_E]
        assert close == [], folder.parent.name
    assert checked >= 8


def _labels(lo, hi):
    fig = Figure()
    ax = fig.subplots()
    ax.plot([lo, hi], [lo, hi])
    ax.set_yscale("log")
    ax.set_ylim(lo, hi)
    g_formatter(ax.yaxis)
    fig.draw_without_rendering()
    return [t.get_text() for t in [*ax.get_yticklabels(), *ax.get_yticklabels(minor=True)] if t.get_text()]


@pytest.mark.parametrize(
    "lo, hi, some",
    [(1e-3, 1e-2, {"0.001", "0.002", "0.005", "0.01"}), (3.0, 30.0, {"5", "10", "20"}), (2e-4, 5e-2, {"0.001", "0.01"}),
     (1e-6, 1.0, {"1e-06", "0.001", "1"}), (0.0031, 0.0046, {"0.004"})],
)  # fmt: skip
def test_a_log_axis_has_more_than_one_tick_label_as_plain_numbers(lo, hi, some):
    labels = _labels(lo, hi)
    assert len(labels) > 1 and some <= set(labels), labels
    assert not any("$" in t or "10^" in t for t in labels)


def test_every_log_axis_of_the_report_goes_through_the_labelled_formatter():
    """Each ``set_yscale("log")`` / ``set_xscale("log")`` / ``LogNorm`` colour bar in studies/report is labelled."""
    found = 0
    for path in (ROOT / "studies" / "report").glob("*.py"):
        lines = path.read_text().splitlines()
        for k, line in enumerate(lines):
            if re.search(r"set_[xy]scale\(\"log\"\)|colorbar\(", line):
                found += 1
                near = "\n".join(lines[k : k + 4])
                assert "g_formatter(" in near, f"{path.name}:{k + 1}: {line.strip()}"
    assert found >= 3
