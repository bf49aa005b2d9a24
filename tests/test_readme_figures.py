"""Figures in the README and the docs are the output of a command: the seed-case table (README) and the
findings tables (docs/findings.md)."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def readme_figures():
    spec = importlib.util.spec_from_file_location("readme_figures", ROOT / "scripts" / "readme_figures.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_seed_case_table_is_what_the_runs_give(seed_results):
    rf = readme_figures()
    expected = rf.seed_case_block(seed_results)
    written = rf.written_block("seed-cases")
    assert written == expected, "README seed-case table is stale: run `python scripts/readme_figures.py`"


def test_predictive_table_is_what_the_committed_results_give():
    rf = readme_figures()
    written = rf.written_block("predictive")
    assert written == rf.predictive_block(), (
        "docs/findings.md predictive table is stale: run `python scripts/readme_figures.py`"
    )


def test_robustness_table_is_what_the_committed_results_give():
    rf = readme_figures()
    written = rf.written_block("robustness")
    assert written == rf.robustness_block(), (
        "docs/findings.md robustness table is stale: run `python scripts/readme_figures.py`"
    )


@pytest.mark.parametrize("name, study", [("sensors", "sensors"), ("sensors-five-bar", "sensors_five_bar")])
def test_sensors_tables_are_what_the_committed_results_give(name, study):
    rf = readme_figures()
    assert rf.written_block(name) == rf.sensors_block(study), (
        f"the {name} table is stale: run `python scripts/readme_figures.py`"
    )


def test_spatial_table_is_what_the_committed_results_give():
    rf = readme_figures()
    assert rf.written_block("spatial") == rf.spatial_block(), (
        "docs/systems.md spatial table is stale: run `python scripts/readme_figures.py`"
    )


def test_blocks_are_replaced_between_their_markers():
    rf = readme_figures()
    text = "a\n<!-- x:start -->\nold\n<!-- x:end -->\nb"
    assert rf.replace_block(text, "x", "new\nlines") == "a\n<!-- x:start -->\nnew\nlines\n<!-- x:end -->\nb"


def test_every_block_stands_once_in_its_file_and_nowhere_else():
    """The writers (this script, benchmarks/run.py --readme, benchmarks/sweep.py --readme [--against]) find them."""
    rf = readme_figures()
    assert set(rf.BLOCK_FILES) == {
        "seed-cases",
        "predictive",
        "robustness",
        "benchmarks",
        "sweep-benchmark",
        "sweep-scale",
        "sensors",
        "sensors-five-bar",
        "spatial",
    }
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    for name, path in rf.BLOCK_FILES.items():
        for page in pages:
            text = page.read_text()
            count = (text.count(f"<!-- {name}:start -->"), text.count(f"<!-- {name}:end -->"))
            assert count == ((1, 1) if page == path else (0, 0)), (name, page.name, count)
        assert rf.written_block(name), f"block {name!r} in {path.name} is empty"


def test_write_block_writes_the_file_that_holds_the_block(tmp_path, monkeypatch):
    rf = readme_figures()
    page = tmp_path / "benchmarks.md"
    page.write_text("# Benchmarks\n<!-- benchmarks:start -->\nold\n<!-- benchmarks:end -->\n")
    monkeypatch.setitem(rf.BLOCK_FILES, "benchmarks", page)
    assert rf.write_block("benchmarks", "| figure | value |") == page
    assert rf.written_block("benchmarks") == "| figure | value |"
