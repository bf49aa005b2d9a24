"""``explorer.html`` of ``servoreduce compare``: self-contained, and driven in headless Chromium.

The page is loaded from a comparison of two synthetic folders (10,000 + 16 runs, written directly, no
simulation): filter, sort, group and drill-down are driven through the page's own controls (input, click
and change events) and the DOM they produce is read back; the page's load time is what it measures itself
(``performance.now()`` when its script is done, written into ``#load-ms``).
"""

import html
import html.parser
import json
import re
import shutil
import subprocess
import time

import numpy as np
import pandas as pd
import pytest
from compare_data import synthetic_folder

from studies.compare import build_compare, run_series
from studies.report.values import fmt


class _Refs(html.parser.HTMLParser):
    """Tags, references to other files (src, href, ...) and style text of a page."""

    def __init__(self):
        super().__init__()
        self.refs, self.tags, self.styles = [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        a = dict(attrs)
        self.refs += [(tag, k, a[k]) for k in ("src", "href", "srcset", "poster", "data", "action") if k in a]
        self.styles += [a["style"]] if "style" in a else []


BIG = dict(limits=(0.02, 0.03, 0.04, 0.05, 0.06), speeds=(1.0, 2.0, 3.0, 4.0, 5.0), seeds=100, samples=100)


@pytest.fixture(scope="module")
def chromium():
    exe = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None)
    if exe is None:
        pytest.skip("no headless browser: install the Debian package 'chromium' (.ci/run does) to drive explorer.html")
    return exe


@pytest.fixture(scope="module")
def explored(tmp_path_factory):
    """A comparison of a 10,000-run folder and a 16-run one with a bound: (out folder, runs of each, seconds)."""
    tmp = tmp_path_factory.mktemp("explorer")
    big = synthetic_folder(tmp / "alpha", "alpha", fail_every=97, **BIG)
    small = synthetic_folder(tmp / "beta", "beta", (0.03, 0.05), (1.0, 3.0), seeds=1, samples=30, bound=True)
    assert len(big) == 10_000
    start = time.perf_counter()
    build_compare([tmp / "alpha", tmp / "beta"], tmp / "cmp")
    return tmp / "cmp", big, small, time.perf_counter() - start


def test_the_comparison_of_10k_runs_builds_in_seconds(explored):
    assert explored[3] < 30.0


def test_explorer_is_one_file_that_fetches_nothing(explored):
    page = (explored[0] / "explorer.html").read_text()
    p = _Refs()
    p.feed(page)
    assert p.refs == [] and not {"link", "iframe", "object", "embed", "img"} & set(p.tags)
    assert p.tags.count("script") == 3  # the table, the time histories (both JSON) and the code
    code = page.split("<script>")[1].split("</script>")[0]
    for network in ("fetch", "XMLHttpRequest", "WebSocket", "import", "http", "src", "eval"):
        assert network not in code, network
    css = page.split("<style>")[1].split("</style>")[0]
    assert "url(" not in css + " ".join(p.styles) and "@import" not in css


def _run(exe, page, tmp_path, name):
    target = tmp_path / f"{name}.html"
    target.write_text(page)
    cmd = [exe, "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-extensions",
           f"--user-data-dir={tmp_path / ('profile_' + name)}", "--dump-dom", target.as_uri()]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    return out


def test_explorer_opens_10k_runs_in_under_2_s(chromium, explored, tmp_path):
    page = (explored[0] / "explorer.html").read_text()
    out = _run(chromium, page, tmp_path, "load")
    m = re.search(r'<output id="load-ms">(\d+)</output>', out.stdout)
    assert m, f"no load time in Chromium's DOM (exit {out.returncode}): {out.stderr[-2000:]}"
    print(f"explorer.html, 10,016 runs: ready {m.group(1)} ms after navigation started")
    assert int(m.group(1)) < 2000
    body = out.stdout.split('<tbody id="rows">')[1].split("</tbody>")[0]
    assert '<span id="count">10016 of 10016 runs</span>' in out.stdout and body.count('<tr class="run"') == 100


DRIVE = """<script>
window.addEventListener("load", function () {
  var text = function (x) { return x.textContent; };
  var heads = Array.prototype.map.call(document.querySelectorAll("#heads th"), text);
  var col = function (name) { return heads.indexOf(name); };
  var rows = function () { return Array.prototype.slice.call(document.querySelectorAll("#rows tr")); };
  var cells = function (name) { return rows().map(function (tr) { return tr.cells[col(name)].textContent; }); };
  var count = function () { return document.getElementById("count").textContent; };
  var filter = function (name, text) {
    var input = document.querySelectorAll("#filters input")[col(name)];
    input.value = text;
    input.dispatchEvent(new Event("input"));
  };
  var out = {heads: heads, all: count()};
  filter("study", "=alpha");
  filter("status", "ok");
  filter("limits", "0.03..0.04");
  out.filtered = count();
  out.studies = cells("study").filter(function (s, i, a) { return a.indexOf(s) === i; });
  document.querySelectorAll("#heads th")[col("score (mm)")].click();
  out.ascending = cells("score (mm)");
  document.querySelectorAll("#heads th")[col("score (mm)")].click();
  out.descending = cells("score (mm)");
  var group = document.getElementById("group");
  group.value = String(col("variant"));
  group.dispatchEvent(new Event("change"));
  out.groups = rows().map(function (tr) {
    return [tr.cells[col("variant")].firstChild.textContent, +tr.getAttribute("data-n")];
  });
  out.grouped = count();
  rows()[1].click();
  out.inGroup = count();
  out.groupFilter = document.querySelectorAll("#filters input")[col("variant")].value;
  out.firstScore = cells("score (mm)")[0];
  rows()[0].click();
  var detail = document.getElementById("detail");
  out.detail = {hidden: detail.hidden, run: detail.getAttribute("data-run"),
    charts: Array.prototype.map.call(detail.querySelectorAll("svg"), function (s) {
      return [s.getAttribute("data-signal"), +s.getAttribute("data-points"), +s.getAttribute("data-peak"),
              s.querySelector("polyline").getAttribute("points").split(" ").length];
    })};
  var d = document.createElement("div");
  d.id = "result";
  d.textContent = JSON.stringify(out);
  document.body.appendChild(d);
});
</script>"""


def test_filter_sort_group_and_drill_down_in_the_browser(chromium, explored, tmp_path):
    folder, big, _, _ = explored
    page = (folder / "explorer.html").read_text().replace("</body>", DRIVE + "</body>")
    out = _run(chromium, page, tmp_path, "drive")
    m = re.search(r'<div id="result">(.*?)</div>', out.stdout, re.S)
    assert m, f"no result in Chromium's DOM (exit {out.returncode}): {out.stderr[-2000:]}"
    got = json.loads(html.unescape(m.group(1)))
    assert got["all"] == "10016 of 10016 runs"
    kept = big[(big["status"] == "ok") & big["limits"].between(0.03, 0.04)].copy()
    kept["score"] = 1e3 * kept[["s1_rms", "s2_rms"]].max(axis=1)  # worst_rms (mm)
    assert got["filtered"] == f"{len(kept)} of 10016 runs" and got["studies"] == ["alpha"]
    shown = kept["score"].map(lambda x: fmt(float(f"{x:.6g}")))
    assert got["ascending"] == list(shown[kept["score"].sort_values(kind="stable").index][:100])
    assert got["descending"][0] == fmt(float(f"{kept['score'].max():.6g}"))
    counts = kept["strategy"].value_counts().to_dict()
    assert dict(got["groups"]) == counts and got["grouped"] == f"{len(kept)} of 10016 runs in 4 groups"
    variant = got["groups"][1][0]
    assert got["inGroup"] == f"{counts[variant]} of 10016 runs" and got["groupFilter"] == f"={variant}"
    assert got["firstScore"] == fmt(float(f"{kept.loc[kept['strategy'] == variant, 'score'].max():.6g}"))
    detail = got["detail"]
    assert not detail["hidden"] and detail["run"] in set(kept.loc[kept["strategy"] == variant, "run_id"])
    ts = pd.read_parquet(folder.parent / "alpha" / "timeseries.parquet", filters=[("run_id", "==", detail["run"])])
    wide = ts.pivot(index="t", columns="signal", values="value")
    peaks = {"‖s‖": 1e3 * np.hypot(wide["s1"], wide["s2"]).max(), "u1": wide["u1"].abs().max(),
             "u2": wide["u2"].abs().max()}  # fmt: skip
    assert [c[0] for c in detail["charts"]] == ["‖s‖", "u1", "u2"]
    for name, points, peak, drawn in detail["charts"]:
        assert points == drawn == 96  # 100 samples in 96 bins
        assert peak == pytest.approx(peaks[name], rel=1e-9)  # a bin keeps its largest sample: the peak survives


def test_run_series_keeps_each_bins_largest_sample():
    t = np.arange(10) * 0.1
    ts = pd.DataFrame({"run_id": ["a"] * 20, "t": np.tile(t, 2), "signal": ["s1"] * 10 + ["u1"] * 10,
                       "value": np.r_[np.arange(10.0) * 1e-3, [0, -5, 1, 2, 0, 3, 0, 0, 4, -1.0]]})  # fmt: skip
    (entry, missing) = run_series(ts, ["a", "b"], points=4)
    assert missing is None and entry["t"] == [0.0, 0.9]
    (s_name, s_unit, s_lo, s_hi, _), (u_name, _, u_lo, u_hi, u_b64) = entry["signals"]
    # bins of 3, 2, 3, 2 samples: 2, 4, 7, 9 mm
    assert (s_name, s_unit) == ("‖s‖", "mm") and (s_lo, s_hi) == pytest.approx((2.0, 9.0), rel=1e-12)
    import base64

    q = np.frombuffer(base64.b64decode(u_b64), np.uint8)
    assert (u_lo, u_hi) == (-5.0, 4.0)
    assert np.allclose(u_lo + (u_hi - u_lo) * q / 255, [-5, 2, 3, 4], atol=9 / 510)
