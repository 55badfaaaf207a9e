"""Whatever arrives, the control step returns a StepResult and never raises."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from landerd.config import Config
from landerd.pilot import Pilot
from landerd.types import (
    Command,
    LandedState,
    Observations,
    ObstacleObs,
    Pose,
    Solution,
    SolveStatus,
    StepResult,
    Telemetry,
)

CFG = Config()
N = CFG.controller.horizon_steps
floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
sane = st.floats(min_value=-5.0, max_value=5.0)
vec3 = st.lists(st.one_of(floats, sane), min_size=3, max_size=3).map(np.array)
odd = st.lists(sane, min_size=0, max_size=5).map(np.array)  # wrong shapes


def poses(t: float) -> st.SearchStrategy:
    return st.one_of(
        st.none(),
        st.builds(Pose, st.one_of(floats, st.just(t)), st.one_of(vec3, odd), st.one_of(vec3, odd)),
    )


telemetry = st.one_of(
    st.none(),
    st.builds(
        Telemetry,
        t=sane,
        armed=st.booleans(),
        mode=st.sampled_from(["GUIDED", "LAND", "LOITER", "UNKNOWN", ""]),
        landed=st.sampled_from(list(LandedState)),
        euler=st.one_of(st.none(), vec3, odd),
        body_rates=st.one_of(st.none(), vec3, odd),
        attitude_t=st.one_of(st.none(), floats),
    ),
)
obstacles = st.lists(st.builds(ObstacleObs, st.one_of(odd, vec3), floats), max_size=6).map(tuple)


def solutions() -> st.SearchStrategy:
    good = st.builds(
        Solution,
        u0=st.one_of(vec3, st.lists(floats, min_size=4, max_size=4).map(np.array)),
        x_pred=st.just(np.zeros((N + 1, 12))),
        u_pred=st.just(np.zeros((N, 4))),
        status=st.sampled_from(list(SolveStatus)),
        iterations=st.integers(0, 100),
        solve_time=sane,
    )
    return st.one_of(st.none(), good)


@pytest.mark.filterwarnings("error::RuntimeWarning")  # garbage is rejected before arithmetic
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(
        st.tuples(
            st.sampled_from([None, *Command]),
            st.data(),
            obstacles,
            telemetry,
            solutions(),
            floats,
        ),
        min_size=3,
        max_size=14,
    )
)
def test_garbage_in_a_step_result_out(ticks) -> None:
    pilot = Pilot(CFG)
    t = 0.0
    for i, (cmd, data, obs_list, tel, sol, hover) in enumerate(ticks):
        t = 0.1 * i
        if i < 2:  # a sane start and an arm, so that later ticks are in flight
            drone = Pose(t, np.array([0.0, 0.0, 0.08]), np.zeros(3))
            cmd = Command.ARM if i == 1 else cmd
        else:
            drone = data.draw(poses(t))
        if cmd is not None:
            ok, reason = pilot.command(t, cmd)
            assert isinstance(ok, bool) and isinstance(reason, str)
        pilot.set_hover_throttle(hover)
        obs = Observations(
            drone=drone, platform=data.draw(poses(t)), obstacles=obs_list, telemetry=tel
        )
        pilot.prepare(t, obs)
        step = pilot.finish(t, sol)
        assert isinstance(step, StepResult) and step.phase == pilot.phase
        if step.setpoint is not None:
            assert np.all(np.isfinite(step.setpoint.body_rates))
            assert math.isfinite(step.setpoint.thrust_n) and 0.0 <= step.setpoint.thrust_norm <= 1.0
