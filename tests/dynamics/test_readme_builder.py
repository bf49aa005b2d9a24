"""The docs' examples of a system: "Define a new system" (docs/systems.md) runs and is the seed arm plus a load;
the model example (docs/model.md) runs case C."""

import re
from pathlib import Path

import numpy as np

from dynamics import two_link_arm

DOCS = Path(__file__).resolve().parents[2] / "docs"


def test_docs_builder_example_runs(capsys):
    code = re.search(r"<!-- builder-example -->\s*```python\n(.*?)```", (DOCS / "systems.md").read_text(), re.S).group(
        1
    )
    env = {}
    exec(compile(code, "docs/systems.md", "exec"), env)
    res, model = env["res"], env["model"]
    assert res.status == "ok" and capsys.readouterr().out.startswith("ok")
    # the builder gives the seed arm's tensors, plus the load on the end point's diagonal
    seed = two_link_arm()
    load = np.diag([0, 0, 0, 0, 0.05, 0.05])
    np.testing.assert_array_equal(model.mass - load, seed.mass)
    for name in ("A", "b", "c", "E", "gravity_force"):
        np.testing.assert_array_equal(getattr(model, name), getattr(seed, name))
    np.testing.assert_allclose(res.servo_error[0], [0.004, 0.012], atol=1e-12)


def test_docs_model_example_runs_case_C(capsys):
    code = re.search(r"<!-- model-example -->\s*```python\n(.*?)```", (DOCS / "model.md").read_text(), re.S).group(1)
    env = {}
    exec(compile(code, "docs/model.md", "exec"), env)
    res = env["res"]
    assert res.status == "ok" and capsys.readouterr().out.startswith("ok")
    assert np.abs(res.u_cmd[:-1]).max() <= 0.04 + 1e-9 and res.held[:, 0].sum() > 100
