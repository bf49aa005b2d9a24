"""Bad input gets a clear error before running; numerical failure becomes a status."""

import numpy as np
import pytest

from dynamics import ArctanPath, PointTracking, QuinticPath, SinusoidPath, two_link_arm
from dynamics.errors import ParameterError
from reduction import ReductionStrategy, RunSetup, WorkspaceError, simulate

Q0 = np.array([0, 0, -0.33623458, -0.21667097, -0.18752428, -0.588])
RUN = dict(h=0.002, P=25.0, D=10.0)


@pytest.mark.parametrize(
    "path, when",
    [
        (ArctanPath(width=1.2), "t=0 s"),  # starts beyond the reach
        (QuinticPath(start=(-0.2, -0.6), end=(0.7, -0.6), t_start=1.0, t_end=2.0), "t=1."),
        (SinusoidPath(center=(0.0, -0.6), amplitude=(0.6, 0.0), frequency=0.5), "t=0."),
    ],
)
def test_path_outside_workspace_is_refused_with_time_and_point(path, when):
    servo = PointTracking(6, 2, path)
    with pytest.raises(WorkspaceError) as err:
        simulate(RunSetup(two_link_arm(), servo, Q0, duration=3.0, **RUN))
    msg = str(err.value)
    assert when in msg and "point (" in msg and "m from the base" in msg


def test_path_through_the_base_singularity_is_refused():
    servo = PointTracking(6, 2, QuinticPath(start=(0.0, -0.6), end=(0.0, 0.6), t_start=0.0, t_end=2.0))
    with pytest.raises(WorkspaceError, match=r"t=1 s: point \(0, 0\) m"):
        simulate(RunSetup(two_link_arm(), servo, Q0, duration=2.0, **RUN))


def test_unreachable_path_without_check_ends_with_status_not_exception():
    servo = PointTracking(6, 2, ArctanPath(width=1.2))
    res = simulate(RunSetup(two_link_arm(), servo, Q0, duration=10.0, check_path=False, **RUN))
    assert res.status == "newton_failed"
    assert "t=" in res.message
    # the samples up to the failure are kept, finite
    assert 0.1 < res.t[-1] < 10.0
    assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.servo_error))


def test_nan_state_ends_with_status():
    servo = PointTracking(6, 2, ArctanPath())
    q0 = Q0.copy()
    q0[3] = np.nan
    res = simulate(RunSetup(two_link_arm(), servo, q0, duration=1.0, **RUN))
    assert res.status == "newton_failed" and res.message


class Raising(ReductionStrategy):
    name = "raising"

    def reduce(self, task):
        raise RuntimeError("boom")


def test_raising_strategy_ends_run_with_status_naming_it():
    servo = PointTracking(6, 2, ArctanPath())
    res = simulate(RunSetup(two_link_arm(), servo, Q0, duration=10.0, limits=0.04, **RUN), strategy=Raising())
    assert res.status == "strategy_failed"
    assert "'raising'" in res.message and "boom" in res.message
    assert 4.0 < res.t[-1] < 5.0  # it ran until the first saturation


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(m1=-1.0), "m1"),
        (dict(L2=0.0), "L2"),
        (dict(gravity=np.inf), "gravity"),
    ],
)
def test_bad_model_parameters_name_the_quantity(kwargs, field):
    with pytest.raises(ParameterError, match=f"^{field}: .*two_link") as info:
        two_link_arm(**kwargs)
    assert info.value.quantity == field


def test_bad_limits_are_refused():
    servo = PointTracking(6, 2, ArctanPath())
    with pytest.raises(ParameterError, match="^limits: "):
        simulate(RunSetup(two_link_arm(), servo, Q0, duration=0.1, limits=[0.04, -1.0], **RUN))
