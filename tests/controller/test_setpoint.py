"""From a plan to the autopilot's setpoint: rates of stage 1, thrust in N and normalised."""

from __future__ import annotations

import numpy as np
import pytest

from landerd.config import VehicleConfig
from landerd.controller.model import QuadModel
from landerd.controller.setpoint import setpoint_from_solution
from landerd.types import NX, Solution, SolveStatus

MODEL = QuadModel(VehicleConfig())
N = 10


def plan(u0: np.ndarray, rates1: np.ndarray) -> Solution:
    x_pred = np.zeros((N + 1, NX))
    x_pred[0, 9:12] = (9.0, 9.0, 9.0)  # the measurement: never commanded
    x_pred[1, 9:12] = rates1
    return Solution(
        u0=u0,
        x_pred=x_pred,
        u_pred=np.tile(u0, (N, 1)),
        status=SolveStatus.OK,
        iterations=1,
        solve_time=1e-4,
    )


def test_hover_plan_gives_hover_throttle() -> None:
    sp = setpoint_from_solution(plan(MODEL.u_hover, np.zeros(3)), MODEL, 0.39, t=12.5)
    assert sp.t == 12.5
    assert sp.thrust_n == pytest.approx(MODEL.vehicle.mass * 9.80665)
    assert sp.thrust_norm == pytest.approx(0.39)
    assert np.allclose(sp.body_rates, 0.0)


def test_rates_are_the_first_planned_rates() -> None:
    rates = np.array([0.3, -0.2, 0.1])
    sp = setpoint_from_solution(plan(MODEL.u_hover, rates), MODEL, 0.39, t=0.0)
    assert np.allclose(sp.body_rates, rates)


def test_thrust_scales_linearly_and_clips() -> None:
    double = setpoint_from_solution(plan(2 * MODEL.u_hover, np.zeros(3)), MODEL, 0.39, t=0.0)
    assert double.thrust_norm == pytest.approx(0.78)
    assert double.thrust_n == pytest.approx(2 * MODEL.hover_thrust)
    full = setpoint_from_solution(plan(np.full(4, 8.0), np.zeros(3)), MODEL, 0.6, t=0.0)
    assert full.thrust_norm == 1.0
    off = setpoint_from_solution(plan(np.zeros(4), np.zeros(3)), MODEL, 0.39, t=0.0)
    assert off.thrust_norm == 0.0 and off.thrust_n == 0.0
