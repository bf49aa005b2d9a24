"""The README's plugin example: listed by the CLI, usable from a spec and --plugin."""

import pandas as pd
from readme_examples import readme_plugin_source

from reduction.registry import get_strategy
from studies.cli import main


def test_plugin_is_listed_with_parameters_and_origin(readme_plugin, capsys):
    assert main(["strategies", "--plugin", str(readme_plugin)]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("keep-heaviest"))
    assert "clamp_margin=0.0" in line and "plugin" in line and str(readme_plugin) in line


def test_broken_plugin_is_listed_unavailable_not_a_crash(tmp_path, capsys):
    bad = tmp_path / "bad_plugin.py"
    bad.write_text("import not_a_module_anywhere\n")
    assert main(["strategies", "--plugin", str(bad)]) == 0
    out = capsys.readouterr().out
    assert "bad_plugin.py" in out and "UNAVAILABLE" in out and "not_a_module_anywhere" in out


def test_plugin_runs_in_a_study_through_the_spec_and_the_option(readme_plugin, tmp_path):
    spec = tmp_path / "mine.toml"
    spec.write_text(
        'name = "mine"\nplugins = ["my_strategy.py"]\n[scenario]\nlimits = 0.04\nduration = 5.5\n'
        'strategy = "keep-heaviest"\nstrategy_params = { clamp_margin = 0.001 }\n'
        "initial_state = { q = [0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588] }\n"
    )
    (tmp_path / "my_strategy.py").write_text(readme_plugin_source())
    assert main(["validate", str(spec)]) == 0
    assert main(["run", str(spec), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    runs = pd.read_parquet(tmp_path / "out" / "runs.parquet")
    assert runs.loc[0, "status"] == "ok" and runs.loc[0, "strategy_calls"] > 0
    assert runs.loc[0, "u1_peak"] <= 0.04 and runs.loc[0, "u1_clip_steps"] == 0
    assert get_strategy("keep-heaviest").parameters == {"clamp_margin": 0.0}
