"""Figures in the README are the output of a command: here, the seed-case table."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_figures():
    spec = importlib.util.spec_from_file_location("readme_figures", ROOT / "scripts" / "readme_figures.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_seed_case_table_is_what_the_runs_give(seed_results):
    rf = readme_figures()
    expected = rf.seed_case_block(seed_results)
    written = rf.block((ROOT / "README.md").read_text(), "seed-cases")
    assert written == expected, "README seed-case table is stale: run `python scripts/readme_figures.py`"


def test_predictive_table_is_what_the_committed_results_give():
    rf = readme_figures()
    written = rf.block((ROOT / "README.md").read_text(), "predictive")
    assert written == rf.predictive_block(), "README predictive table is stale: run `python scripts/readme_figures.py`"


def test_robustness_table_is_what_the_committed_results_give():
    rf = readme_figures()
    written = rf.block((ROOT / "README.md").read_text(), "robustness")
    assert written == rf.robustness_block(), "README robustness table is stale: run `python scripts/readme_figures.py`"


def test_blocks_are_replaced_between_their_markers():
    rf = readme_figures()
    text = "a\n<!-- x:start -->\nold\n<!-- x:end -->\nb"
    assert rf.replace_block(text, "x", "new\nlines") == "a\n<!-- x:start -->\nnew\nlines\n<!-- x:end -->\nb"
