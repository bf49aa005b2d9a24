"""A study whose every run failed still gets its report (found at 400 runs whose workers all died)."""

from studies.cli import main

Q0 = "[0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588]"

ALWAYS_FAILS = """
from reduction import ReductionStrategy


class Broken(ReductionStrategy):
    name = "broken"

    def reduce(self, task):
        raise RuntimeError("always")
"""

SPEC = f"""
name = "all_failed"
plugins = ["broken.py"]
repeat = 2
[scenario]
duration = 1.0
h = 0.005
limits = 0.02
priority = [0, 1]
measurement = {{ noise = 1e-9 }}
trajectory = {{ kind = "arctan", speed = 3.0, t_center = 0.2 }}
initial_state = {{ q = {Q0} }}
[axes.product]
limits = [0.02, 0.03]
[[strategies]]
name = "broken"
"""


def test_a_repeated_study_whose_every_run_failed_has_a_report_saying_so(tmp_path, capsys):
    (tmp_path / "broken.py").write_text(ALWAYS_FAILS)
    (tmp_path / "spec.toml").write_text(SPEC)
    out = tmp_path / "out"
    assert main(["run", str(tmp_path / "spec.toml"), "--out", str(out), "--quiet"]) == 1  # runs failed
    assert "its report failed" not in capsys.readouterr().out
    text = (out / "report.md").read_text()
    assert "No run ended ok" in text and "strategy_failed" in text
