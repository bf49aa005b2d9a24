"""The committed reports are what `report` writes from the committed files (a fresh clone), from a clean tree.

Each committed results folder is rebuilt with ``servoreduce report DIR --out TMP`` (the source folder is
never written), and its ``report.md`` and figures must equal the committed ones byte for byte.
"""

import hashlib
import json
from pathlib import Path

import pytest

from studies.cli import main

ROOT = Path(__file__).resolve().parents[2]
COMMITTED = sorted(p.parent for p in (ROOT / "results").glob("*/report.md"))


def _digests(folder):
    """``{relative path: sha256}`` of every file under ``folder`` (what a command must leave as it was)."""
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def test_there_are_committed_reports():
    assert len(COMMITTED) >= 10, COMMITTED


@pytest.mark.parametrize("folder", COMMITTED, ids=lambda p: p.name)
@pytest.mark.timeout(300)
def test_a_committed_report_rebuilds_byte_for_byte_into_another_folder(folder, tmp_path):
    before = _digests(folder)
    out = tmp_path / folder.name
    assert main(["report", str(folder), "--out", str(out)]) == 0
    assert _digests(folder) == before, "report --out wrote into the source folder"
    assert (out / "report.md").read_text() == (folder / "report.md").read_text()
    committed = {p.name: p.read_bytes() for p in (folder / "figures").iterdir()}
    rebuilt = {p.name: p.read_bytes() for p in (out / "figures").iterdir()}
    assert sorted(rebuilt) == sorted(committed)
    assert [name for name in committed if rebuilt[name] != committed[name]] == []


@pytest.mark.parametrize("folder", COMMITTED, ids=lambda p: p.name)
def test_committed_results_come_from_a_clean_tree(folder):
    git = json.loads((folder / "manifest.json").read_text())["git"]
    assert git["commit"] and git["dirty"] is False, f"{folder.name}: produced from {git}"
