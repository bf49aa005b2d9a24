"""The HTML report: self-contained, every figure embedded, and rendered by a real browser."""

import base64
import html.parser
import re
import shutil
import subprocess

import pytest
from report_tables import md_table, num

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
    assert not {"link", "iframe", "object", "embed"} & set(p.tags)
    assert p.tags.count("script") == 1 and not any(r[0] == "script" for r in p.refs)  # the inline sorting script
    script = page.split("<script>")[1].split("</script>")[0]
    for network in ("fetch", "XMLHttpRequest", "WebSocket", "import", "http", "src", "eval"):
        assert network not in script, network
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


SORTED = """<script>
window.addEventListener("load", function () {
  var t = document.querySelectorAll("table.sortable")[0];
  var d = document.createElement("div");
  d.id = "sorted";
  var first = function (r) { return r.cells[0].textContent; };
  d.textContent = Array.prototype.map.call(t.tBodies[0].rows, first).join(";");
  document.body.appendChild(d);
});
</script>"""


def _sorted_rows(exe, page, hash_, tmp_path):
    """The first cells of the first sortable table after Chromium loaded ``page`` at ``#hash_``."""
    target = tmp_path / "sorted.html"
    target.write_text(page.replace("</body>", SORTED + "</body>"))
    cmd = [exe, "--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-extensions",
           f"--user-data-dir={tmp_path / 'profile2'}", "--virtual-time-budget=5000", "--dump-dom",
           target.as_uri() + hash_]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=90)
    m = re.search(r'<div id="sorted">([^<]*)</div>', out.stdout)
    assert m, f"no marker in Chromium's DOM (exit {out.returncode}): {out.stderr[-2000:]}"
    return html.unescape(m.group(1)).split(";")


def test_comparison_table_sorts_by_a_column_in_the_browser(chromium, small, tmp_path):
    """#sort=0.<column>[.desc] orders the comparison table's rows by that column's numbers."""
    page = (small / "report.html").read_text()
    md = md_table((small / "report.md").read_text(), "variant", "runs (ok/failed)").set_index("variant")
    header = [c.strip() for c in re.search(r'<table class="comparison sortable"><thead><tr>(.*?)</tr>', page)
              .group(1).replace("<th>", "").split("</th>") if c.strip()]  # fmt: skip
    col = header.index("s2 RMS (mm)")
    values = md["s2 RMS (mm)"].map(num)
    assert _sorted_rows(chromium, page, f"#sort=0.{col}", tmp_path) == list(values.sort_values(kind="stable").index)
    assert _sorted_rows(chromium, page, f"#sort=0.{col}.desc", tmp_path)[0] == values.idxmax()
    assert _sorted_rows(chromium, page, "", tmp_path) == list(md.index)  # no hash: the rank order


def test_the_browser_check_detects_a_broken_image(chromium, seed_study, tmp_path):
    good = base64.b64encode((seed_study / "figures" / "time_histories.png").read_bytes()).decode()
    page = (f'<!DOCTYPE html><html><body><img src="data:image/png;base64,{good}">'
            '<img src="data:image/png;base64,bm90IGEgcG5n"></body></html>')  # fmt: skip
    assert _images_loaded(chromium, page, tmp_path) == (1, 2)
