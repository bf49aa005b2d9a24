"""Variants whose values are equal as shown tie everywhere the report ranks: none of them is named best.

A synthetic ``runs.parquet``: ``none`` and three ``qp`` backends at two
grid points, the backends' runs scaled by a factor each (equal factors:
identical runs, as every backend gives under the compiled engine).
"""

import re

import pandas as pd
import pytest

from studies import report as rp

BASE = {"s1_rms": 4e-3, "s2_rms": 5e-3, "norm_rms_late": 6e-3, "norm_max_late": 2e-2, "u_tv": 0.3, "ise": 3e-6}
QPS = ("qp[backend=clarabel]", "qp[backend=daqp]", "qp[backend=osqp]")  # the report's order: by name


def _study(folder, factors):
    """Load a study whose qp backends' metrics are ``BASE`` times ``factors[backend]`` (``none``: 1.5)."""
    rows = []
    for limit in (0.02, 0.04):
        for strategy, backend, factor in [("none", None, 1.5), *(("qp", b, f) for b, f in factors.items())]:
            values = {k: v * factor * (1 + 10 * limit) for k, v in BASE.items()}
            rows.append({"run_id": f"{strategy}{backend}{limit}", "strategy": strategy, "status": "ok",
                         "strategy_params.backend": backend, "limits": limit, "grid_key": str(limit),
                         "bound_ise": 1e-6, "gap": values["ise"] / 1e-6, **values})  # fmt: skip
    pd.DataFrame(rows).to_parquet(folder / "runs.parquet")
    res = rp.load_results(folder)
    assert res.variants == ("none", *QPS)
    return res


def _tables(res):
    table = rp.comparison_table(res)
    headers = [rp.SCORE] + [c.header for c in rp.table_columns(res.runs)]
    return table, headers


FAMILIES = ("gap to", "the report's score", "servo row s1", "servo row s2", "tracking", "worst case", "torque")


@pytest.mark.parametrize("near", [0.0, 1e-6], ids=["identical runs", "equal as shown"])
def test_tied_variants_are_named_together_and_share_every_rank(tmp_path, near):
    res = _study(tmp_path, {"osqp": 1.0, "clarabel": 1.0 + near, "daqp": 1.0 - near})
    lines = rp.verdict(res)
    tie = ", ".join(f"`{v}`" for v in QPS) + " tie ("
    for family in FAMILIES:
        line = next(x for x in lines if x.startswith(f"- **{family}"))
        assert tie in line and "better than `none`" in line, line
    assert not any(re.search(r"\*\*: `qp\[backend=\w+\]` \(", x) for x in lines)  # no backend alone is best
    winners = next(x for x in lines if x.startswith("- **winner per grid point**"))
    assert "tie: " + ", ".join(f"`{v}`" for v in QPS) + " (3) at 2 of 2 points" in winners
    assert any(x.endswith("give identical runs (to 1e-12): no ranking separates them.") for x in lines) == (not near)
    table, headers = _tables(res)
    assert table["rank"].to_dict() == {**dict.fromkeys(QPS, 1), "none": 4}
    assert (rp.best_cells(table, headers)[rp.SCORE]) == set(QPS)
    assert (rp.tables.metric_ranks(table, headers).loc[list(QPS)] == 1).all().all()
    assert rp.whole_run_table(res).loc[list(QPS), "rank"].tolist() == ["1"] * 3
    gaps = rp.gap_grid_table(res)
    assert (gaps["best"] == "tie: " + ", ".join(QPS) + " (3)").all()  # more than three: "tie: a, b, c, ... (5)"
    frame, marked = rp.gap_display(gaps, bold=False)
    assert sorted(c for _, c in marked) == sorted(QPS * 2)


def test_a_tie_behind_a_clear_best_is_the_runner_up(tmp_path):
    res = _study(tmp_path, {"osqp": 1.0, "clarabel": 1.0, "daqp": 0.8})
    line = next(x for x in rp.verdict(res) if x.startswith("- **tracking"))
    assert line.startswith("- **tracking (RMS of ||s|| after the transient)**: `qp[backend=daqp]` (mean 6.24 mm)")
    assert "1.25x better than the tie of `qp[backend=clarabel]`, `qp[backend=osqp]` (7.8 mm)" in line
    table, headers = _tables(res)
    assert table["rank"].to_dict() == {"qp[backend=daqp]": 1, "qp[backend=clarabel]": 2, "qp[backend=osqp]": 2,
                                       "none": 4}  # fmt: skip
    assert (rp.gap_grid_table(res)["best"] == "qp[backend=daqp]").all()


def test_without_ties_the_best_and_the_runner_up_are_single_variants(tmp_path):
    res = _study(tmp_path, {"osqp": 1.0, "clarabel": 0.9, "daqp": 0.8})
    lines = rp.verdict(res)
    for family in FAMILIES:
        line = next(x for x in lines if x.startswith(f"- **{family}"))
        assert re.search(r"\*\*: `qp\[backend=daqp\]` \(", line) and "better than `qp[backend=clarabel]` (" in line
        assert "tie" not in line, line
    assert not any("identical runs" in x or "tie: " in x for x in lines)
    table, headers = _tables(res)
    assert table["rank"].to_dict() == {"qp[backend=daqp]": 1, "qp[backend=clarabel]": 2, "qp[backend=osqp]": 3,
                                       "none": 4}  # fmt: skip
    assert rp.best_cells(table, headers)[rp.SCORE] == {"qp[backend=daqp]"}
    assert rp.whole_run_table(res)["rank"].tolist()[:4] == ["1", "2", "3", "4"]
