"""Estimator plugins: a loose file's Estimator runs by name; its faults are the run's status, not the sweep's end."""

import re
import textwrap

import pytest

from dynamics.errors import ParameterError, SpecError
from dynamics.estimators import get_estimator
from studies.checks import _check_override
from studies.runner import execute, run_id
from studies.spec import check_strategies, resolve_scenario

Q0 = [0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588]

PLUGIN = """
import numpy as np
from dynamics.estimators import Estimator


class TwoStep(Estimator):
    '''The velocity over the last two steps: (q_i - q_(i-2)) / 2h.'''

    name = "{name}"
    parameters = {{"fault": "none"}}

    def reset(self, run):
        super().reset(run)
        self.history, self.calls = [np.array(run.q0)], 0

    def update(self, q_meas):
        fault, self.calls = self.params["fault"], self.calls + 1
        if fault == "raise" and self.calls > 5:
            raise RuntimeError("lost the encoder")
        if fault == "write":
            q_meas[0] = 0.0
        if fault == "shape":
            return q_meas[:2], q_meas[:2]
        self.history = (self.history + [np.array(q_meas)])[-3:]
        if len(self.history) < 3:
            return np.array(q_meas), np.array(self.run.y0)
        return np.array(q_meas), (self.history[-1] - self.history[-3]) / (2 * self.run.h)
"""


def _plugin(tmp_path, name="two_step"):
    path = tmp_path / f"est_{name}.py"
    path.write_text(textwrap.dedent(PLUGIN.format(name=name)))
    return str(path)


def _scenario(estimator="two_step", **params):
    return resolve_scenario(
        {
            "initial_state": {"q": Q0},
            "duration": 0.5,
            "strategy": "qp",
            "limits": 0.04,
            "measurement": {"encoder_bits": 18, "estimator": estimator, "estimator_params": params},
        }
    )


def test_a_plugin_estimator_runs_by_name_and_its_source_is_in_the_run_id(tmp_path):
    path = _plugin(tmp_path)
    record, ts = execute(_scenario(), plugins=(path,))
    assert record["status"] == "ok", record["message"]
    assert record["engine"] == "python" and len(ts) > 200
    rid = run_id(_scenario())
    other = tmp_path / "other"
    other.mkdir()
    edited = _plugin(other)
    with open(edited, "a") as f:
        f.write("\n# edited\n")
    execute(_scenario(), plugins=(edited,))  # the same estimator from an edited file
    assert run_id(_scenario()) != rid
    assert get_estimator("two_step").__name__ == "TwoStep"


@pytest.mark.parametrize(
    "fault, match",
    [
        ("raise", r"estimator 'two_step'.update raised RuntimeError: lost the encoder \(est_two_step\.py:\d+\)"),
        ("write", r"estimator 'two_step'.update raised ValueError: assignment destination is read-only"),
        ("shape", r"estimator 'two_step': update returned shapes \(2,\), \(2,\); expected two finite arrays"),
    ],
)
def test_a_faulty_plugin_estimator_ends_its_run_as_measurement_failed(tmp_path, fault, match):
    record, _ = execute(_scenario(fault=fault), plugins=(_plugin(tmp_path),))
    assert record["status"] == "measurement_failed"
    assert re.search(match, record["message"]), record["message"]


def test_an_unknown_estimator_parameter_names_its_field(tmp_path):
    record, _ = execute(_scenario(gain=1.0), plugins=(_plugin(tmp_path),))
    assert record["status"] == "invalid" and "estimator_params" in record["message"]


def test_a_plugin_named_like_a_built_in_is_refused_unless_overridden(tmp_path):
    path = _plugin(tmp_path, name="kalman")
    with pytest.raises(SpecError, match="the name of a built-in"):
        check_strategies([_scenario("kalman")], [path])
    _check_override(["kalman", "qp"])  # an estimator's name is a built-in a plugin may replace
    with pytest.raises(SpecError, match="names no built-in strategy or estimator"):
        _check_override(["kalmann"])


def test_an_unknown_estimator_lists_the_available_ones():
    with pytest.raises(ParameterError, match=r"expected one of \[.*'backward_difference'.*'kalman'"):
        get_estimator("observer")
