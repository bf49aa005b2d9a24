"""Comparison reports: built from stored results alone, traceable tables, self-contained HTML, a real browser."""

import base64
import html.parser
import json
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from studies import report as rp
from studies.cli import main
from studies.report.time_histories import saturation_intervals, saturation_mask
from studies.runner import run_id
from studies.spec import load_spec, parse_spec
from studies.study import jsonable

ROOT = Path(__file__).resolve().parents[2]
Q0 = "[0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588]"

# A strategy like `seed` that raises after 4.8 s whenever the limit is under 0.035 N m:
# its runs at the tight limit fail midway (status strategy_failed, time series kept up to there).
FRAGILE = """
from reduction import Reduction, ReductionStrategy


class Fragile(ReductionStrategy):
    name = "fragile"

    def reduce(self, task):
        if task.t > 4.8 and task.upper.min() < 0.035:
            raise RuntimeError("gave up at a tight limit")
        held, values = task.clamped()
        return Reduction.keep_rows(held, values, task.priority[: int((~held).sum())], task.l)
"""

SMALL = f"""
name = "small"
description = "A small sweep for the report tests"
plugins = ["fragile.py"]
[scenario]
duration = 5.6
h = 0.005
limits = 0.04
priority = [0, 1]
trajectory = {{ kind = "arctan", speed = 3.0 }}
initial_state = {{ q = {Q0} }}
[axes.product]
limits = [0.03, 0.05]
"trajectory.speed" = [2.0, 3.0]
[[strategies]]
name = "none"
[[strategies]]
name = "seed"
[[strategies]]
name = "wls"
params = {{ form = ["redistributed"] }}
[[strategies]]
name = "fragile"
[storage]
signals = ["s", "u", "held"]
every = 10
"""


@pytest.fixture(scope="module")
def seed_study(tmp_path_factory):
    """The bundled seed study run into a temporary folder (the tests never read results/)."""
    out = tmp_path_factory.mktemp("seed") / "seed_cases"
    assert main(["run", str(ROOT / "studies" / "seed_cases.toml"), "--out", str(out), "--quiet"]) == 0
    return out


VARIANTS_SPEC = (ROOT / "studies" / "strategies.toml").read_text()


@pytest.fixture(scope="module")
def variants_study(tmp_path_factory):
    """Every variant of the bundled strategies study at one grid point, for 0.3 s."""
    tmp = tmp_path_factory.mktemp("variants")
    text = re.sub(r"\[axes\.product\].*?\n\n", "", VARIANTS_SPEC, flags=re.S).replace(
        "duration = 10.0", "duration = 0.3"
    )
    (tmp / "strategies.toml").write_text(text)
    out = tmp / "out"
    assert main(["run", str(tmp / "strategies.toml"), "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A stored 16-run study (4 variants x 2 limits x 2 speeds; 2 runs fail), its report written by `run`."""
    tmp = tmp_path_factory.mktemp("small")
    (tmp / "fragile.py").write_text(FRAGILE)
    (tmp / "small.toml").write_text(SMALL)
    out = tmp / "out"
    assert main(["run", str(tmp / "small.toml"), "--out", str(out), "-j", "2", "--quiet"]) == 1  # some runs failed
    return out


def md_table(text, first_header, having=""):
    """The Markdown table whose first header cell is ``first_header`` (and whose header has ``having``)."""
    lines = text.splitlines()
    start = next(
        i for i, x in enumerate(lines) if re.match(rf"^\|\s*{re.escape(first_header)}\s*\|", x) and having in x
    )
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]])
    return pd.DataFrame(rows[2:], columns=rows[0])


def num(cell):
    return float(cell.strip("*"))


# ------------------------------------------------------------------ building from stored files


def test_run_writes_report_html_md_and_figures(small):
    for name in ("report.html", "report.md"):
        assert (small / name).stat().st_size > 1000
    figs = {p.name for p in (small / "figures").glob("*.png")}
    assert {"metrics_vs_limits.png", "metrics_vs_trajectory_speed.png", "heatmap_s1_rms.png", "heatmap_s2_rms.png",
            "pareto.png", "time_histories.png"} <= figs  # fmt: skip
    md = (small / "report.md").read_text()
    for f in figs:  # every figure is linked, and only existing ones
        assert f"(figures/{f})" in md
    assert set(re.findall(r"\(figures/([^)]+)\)", md)) <= figs
    for heading in ("## Study", "## Comparison of strategies", "## Metrics against the swept axes", "## Heat maps",
                    "## Tracking error against utilisation", "## Time histories", "## Failed runs"):  # fmt: skip
        assert heading in md
    assert "16 runs: 14 ok, 2 failed (2 strategy_failed)" in md
    assert "A small sweep for the report tests" in md and "git commit" in md and "[axes.product]" in md


def test_variants_axes_and_failed_runs_are_reported(small):
    md = (small / "report.md").read_text()
    variants = md_table(md, "variant")
    assert list(variants["variant"]) == ["none", "seed", "wls[form=redistributed]", "fragile"]
    axes = md_table(md, "axis")
    assert list(axes["axis"]) == ["limits", "trajectory.speed"] and list(axes["values"]) == ["0.03, 0.05", "2, 3"]
    failed = md_table(md, "run_id")
    runs = pd.read_parquet(small / "runs.parquet")
    bad = runs[runs["status"] != "ok"]
    assert sorted(failed["run_id"]) == sorted(bad["run_id"]) and len(bad) == 2
    assert set(failed["variant"]) == {"fragile"} and set(failed["status"]) == {"strategy_failed"}
    assert all("gave up at a tight limit" in m for m in failed["message"])
    assert set(failed["limits"]) == {"0.03"}
    # the note of what is missing names the variant and the grid points
    note = next(x for x in md.splitlines() if x.startswith("- fragile:"))
    assert "2 of 4 runs failed" in note and "limits=0.03, trajectory.speed=2; limits=0.03, trajectory.speed=3" in note


def test_every_table_value_traces_to_runs_parquet(small):
    """Recompute the comparison table from runs.parquet with pandas alone and compare with report.md."""
    runs = pd.read_parquet(small / "runs.parquet")
    table = md_table((small / "report.md").read_text(), "variant", "rank").set_index("variant")
    select = {
        "none": runs["strategy"] == "none",
        "seed": runs["strategy"] == "seed",
        "wls[form=redistributed]": runs["strategy"] == "wls",
        "fragile": runs["strategy"] == "fragile",
    }
    checks = {  # column of the report -> (runs.parquet column, scale, aggregate)
        "s1 RMS (mm)": ("s1_rms", 1e3, "mean"),
        "s2 RMS (mm)": ("s2_rms", 1e3, "mean"),
        "s2 max (mm) worst": ("s2_max_late", 1e3, "max"),
        "s1 max (mm) mean": ("s1_max_late", 1e3, "mean"),
        "u1 time at limit (%)": ("u1_saturated_fraction", 100, "mean"),
        "u2 mean |u|/U (%)": ("u2_mean_utilisation", 100, "mean"),
        "u1 clipped (N m s)": ("u1_clipped", 1, "mean"),
    }
    scores = {}
    for variant, mask in select.items():
        mine = runs[mask]
        ok = mine[mine["status"] == "ok"]
        assert table.loc[variant, "runs (ok/failed)"] == f"{len(ok)}/{len(mine) - len(ok)}"
        for col, (src, scale, agg) in checks.items():
            expected = getattr(ok[src] * scale, agg)()
            assert num(table.loc[variant, col]) == pytest.approx(expected, rel=5e-3, abs=1e-12), (variant, col)
        scores[variant] = 1e3 * (ok["s1_rms"].mean() + ok["s2_rms"].mean()) / 2
        assert num(table.loc[variant, rp.SCORE]) == pytest.approx(scores[variant], rel=5e-3)
    # the best (lowest) value of a column among the variants without failed runs is bold, and only it
    complete = table[table["runs (ok/failed)"].str.endswith("/0")]
    assert len(complete) == 3
    for col in ("s1 RMS (mm)", "s2 max (mm) worst", rp.SCORE):
        values = complete[col].map(num)
        bold = set(table.index[table[col].str.startswith("**")])
        assert bold == set(values.index[values == values.min()]), col
    # rank: by score among the complete variants, the one with failed runs last (though its score is lowest)
    ranks = table["rank"].astype(int)
    assert ranks["fragile"] == len(table) and scores["fragile"] < min(scores[v] for v in complete.index)
    by_score = sorted(complete.index, key=lambda v: scores[v])
    assert [ranks[v] for v in by_score] == [1, 2, 3]


def test_report_command_rebuilds_from_stored_files_without_running(seed_study, tmp_path, monkeypatch, capsys):
    for name in ("runs.parquet", "timeseries.parquet", "manifest.json"):
        shutil.copy(seed_study / name, tmp_path / name)
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "metrics_vs_gone.png").write_bytes(b"stale")  # a figure of an older report
    (tmp_path / "figures" / "mine.png").write_bytes(b"not the report's")

    def forbidden(*a, **k):
        raise AssertionError("the report must not run anything")

    monkeypatch.setattr("studies.runner.execute", forbidden)
    monkeypatch.setattr("studies.runner.simulate", forbidden)
    monkeypatch.setattr("reduction.simulate", forbidden)
    assert main(["report", str(tmp_path)]) == 0
    assert "report.html" in capsys.readouterr().out
    md = (tmp_path / "report.md").read_text()
    table = md_table(md, "variant", "rank")
    assert list(table["variant"][:1]) == ["A: none"] and set(table["variant"]) == {"A: none", "B: none", "C: seed"}
    assert "The runs the spec's [report] show selects (A, B, C)." in md
    assert (tmp_path / "figures" / "time_histories.png").stat().st_size > 10_000
    assert not (tmp_path / "figures" / "metrics_vs_gone.png").exists()
    assert (tmp_path / "figures" / "mine.png").exists()


def test_report_of_a_folder_without_runs_exits_2(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no runs.parquet" in err and str(tmp_path) in err
    assert not (tmp_path / "report.html").exists()


# ------------------------------------------------------------------ the HTML page


class _Refs(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs, self.tags, self.imgs, self.styles = [], [], [], []
        self._in_style = False

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        a = dict(attrs)
        self._in_style = tag == "style"
        for key in ("src", "href", "srcset", "poster", "data", "action", "background"):
            if key in a:
                self.refs.append((tag, key, a[key]))
        if "style" in a:
            self.styles.append(a["style"])
        if tag == "img":
            self.imgs.append(a.get("src", ""))

    def handle_endtag(self, tag):
        self._in_style = False

    def handle_data(self, data):
        if self._in_style:
            self.styles.append(data)


def test_html_has_no_external_references_and_embeds_every_figure(small):
    page = (small / "report.html").read_text()
    p = _Refs()
    p.feed(page)
    external = [r for r in p.refs if not (r[2].startswith("data:") or r[2].startswith("#"))]
    assert external == []
    assert not {"script", "link", "iframe", "object", "embed"} & set(p.tags)
    css = " ".join(p.styles)
    assert "url(" not in css and "@import" not in css
    n_figs = len(list((small / "figures").glob("*.png")))
    assert len(p.imgs) == n_figs
    for src in p.imgs:
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    assert 'class="best"' in page


# ------------------------------------------------------------------ headless Chromium

CHECK = """<script>
window.addEventListener("load", function () {
  var imgs = Array.from(document.images);
  var ok = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
  var d = document.createElement("div");
  d.id = "imgcheck";
  d.textContent = ok + "/" + imgs.length;
  document.body.appendChild(d);
});
</script>"""


@pytest.fixture(scope="module")
def chromium():
    """Path of a Chromium executable; skips the test (before building anything) where none is installed."""
    exe = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None)
    if exe is None:
        pytest.skip(
            "no headless browser: install the Debian package 'chromium' (.ci/run does) "
            "to check that report.html renders"
        )
    return exe


def _images_loaded(exe, page, tmp_path):
    """Render ``page`` (HTML text) in headless Chromium; ``(loaded, total)`` images after the load event."""
    target = tmp_path / "page.html"
    target.write_text(page.replace("</body>", CHECK + "</body>"))
    cmd = [exe, "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-extensions",
           f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=5000", "--dump-dom",
           target.as_uri()]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=90)
    m = re.search(r'<div id="imgcheck">(\d+)/(\d+)</div>', out.stdout)
    assert m, f"no load marker in Chromium's DOM (exit {out.returncode}): {out.stderr[-2000:]}"
    return int(m.group(1)), int(m.group(2))


def test_report_renders_in_headless_chromium_with_every_image_loaded(chromium, small, tmp_path):
    page = (small / "report.html").read_text()
    loaded, total = _images_loaded(chromium, page, tmp_path)
    assert total == page.count("<img ") and total >= 6
    assert loaded == total


def test_the_browser_check_detects_a_broken_image(chromium, seed_study, tmp_path):
    good = base64.b64encode((seed_study / "figures" / "time_histories.png").read_bytes()).decode()
    page = (f'<!DOCTYPE html><html><body><img src="data:image/png;base64,{good}">'
            '<img src="data:image/png;base64,bm90IGEgcG5n"></body></html>')  # fmt: skip
    assert _images_loaded(chromium, page, tmp_path) == (1, 2)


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
    assert res.variants == ("none", "seed", "row-drop", "row-drop[mode=priority]", "wls", "wls[form=redistributed]",
                            "qp", "qp[backend=clarabel]", "qp[backend=cvxpy]")  # fmt: skip

    def other_default(m):  # as if the study had run when clarabel was qp's default
        m["strategy_defaults"]["qp"]["backend"] = "clarabel"
        return m

    res = rp.load_results(_strategies_copy(variants_study, tmp_path, other_default))
    assert [v for v in res.variants if v.startswith("qp")] == ["qp", "qp[backend=cvxpy]", "qp[backend=osqp]"]
    rows = rp.render_markdown(rp.assemble(tmp_path)).splitlines()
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


NOTEBOOK = """
import sys
import matplotlib

matplotlib.use("svg")  # a notebook's or a user's backend, not Agg
import studies, studies.cli, studies.study
from studies.report import build_report

build_report(sys.argv[1])
assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
assert "matplotlib.pyplot" not in sys.modules
"""


def test_the_report_leaves_matplotlib_backend_alone_and_writes_the_same_figures(seed_study, tmp_path):
    for name in ("runs.parquet", "timeseries.parquet", "manifest.json"):
        shutil.copy(seed_study / name, tmp_path / name)
    subprocess.run([sys.executable, "-c", NOTEBOOK, str(tmp_path)], check=True, cwd=ROOT)
    for f in ("time_histories.png", "pareto.png"):
        assert (tmp_path / "figures" / f).read_bytes() == (seed_study / "figures" / f).read_bytes()
    assert (tmp_path / "report.md").read_text() == (seed_study / "report.md").read_text()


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


def test_a_report_built_without_the_time_series_keeps_the_committed_figure(seed_study, tmp_path):
    """The results policy: timeseries.parquet is not committed; the report builds from what is."""
    for name in ("runs.parquet", "manifest.json"):
        shutil.copy(seed_study / name, tmp_path / name)
    shutil.copytree(seed_study / "figures", tmp_path / "figures")
    assert main(["report", str(tmp_path)]) == 0
    md = (tmp_path / "report.md").read_text()
    assert "figures/time_histories.png" in md and "not committed" in md
    assert (tmp_path / "figures" / "time_histories.png").read_bytes() == (
        seed_study / "figures" / "time_histories.png"
    ).read_bytes()
    assert rp.comparison_markdown(rp.load_results(tmp_path)) in md


@pytest.mark.parametrize("study", sorted(p.parent.name for p in (ROOT / "results").glob("*/runs.parquet")))
def test_committed_reports_match_their_stored_results(study):
    """Each bundled study's committed report.md holds the comparison table its runs.parquet gives now."""
    folder = ROOT / "results" / study
    res = rp.load_results(folder)
    table = rp.comparison_markdown(res)
    assert table in (folder / "report.md").read_text(), (
        f"results/{study}/report.md is stale: run `servoreduce report results/{study}`"
    )
