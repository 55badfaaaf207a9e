"""controller.cbf_braking: the barrier keeps the distance to stop from the closing speed."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from landerd.config import Config
from landerd.controller.model import make_model, model_params
from landerd.controller.nmpc import make_nmpc
from landerd.controller.ocp import Ocp
from landerd.types import NU, NX, ControlProblem, SolveStatus
from tests.controller.weights import stage_weights

BASE = dataclasses.replace(Config().controller, cold_start_budget=0.0)
VEHICLE = Config().vehicle
N = BASE.horizon_steps
POLE = (1.0, 0.0, 0.2)  # x, y, radius


def controller(braking: float):
    return dataclasses.replace(BASE, cbf_braking=braking)


def barrier(x: np.ndarray, r_safe: float, braking: float) -> float:
    """The braking barrier written out again, in numpy: d^2 - (r_safe + c^2 / 2a)^2."""
    rel = x[0:2] - np.array(POLE[0:2])
    d = float(np.hypot(*rel))
    closing = max(0.0, -float(rel @ x[3:5]) / d)
    reach = r_safe + (closing**2 / (2 * braking) if braking > 0 else 0.0)
    return d**2 - reach**2


@pytest.mark.parametrize("braking", [0.0, 3.0])
def test_the_ocp_rows_are_the_braking_barrier_decay(braking: float) -> None:
    """Each stage's CBF row is h(x_k+1) - (1 - gamma) h(x_k) + s_k, with x_k+1 the Euler step of
    (x_k, u_k); braking 0 gives the paper's h = d^2 - r_safe^2."""
    ctrl = controller(braking)
    ocp = Ocp(make_model(VEHICLE, ctrl), ctrl)
    lay = ocp.layout
    g = ca.Function("g", [ocp.w, ocp.p], [ocp.g])
    rng = np.random.default_rng(5)
    p = np.zeros(lay.np)
    p[lay.p_thrust_scale] = 1.0
    obs = np.tile((0.0, 0.0, -1.0), (lay.m, 1))
    obs[0] = POLE
    p[lay.p_obstacles : lay.p_surface] = obs.ravel()
    p[lay.p_surface : lay.p_surface + N + 1] = -5.0  # far from the ground
    w = rng.normal(0.0, 0.3, lay.nw)
    for k in range(N + 1):
        i = lay.x_index(k)
        w[i : i + 2] = (-1.5 + 0.1 * k, 0.1)  # coming at the pole along x, 1.5-2.5 m off
        w[i + 2] = 1.0
        w[i + 3 : i + 5] = (2.0, rng.normal(0.0, 0.5))
    rows = np.asarray(g(w, p)).ravel()
    r_safe = POLE[2] + ctrl.safety_margin + ctrl.cbf_buffer
    per = NX + lay.nc
    for k in range(N):
        x_k = w[lay.x_index(k) : lay.x_index(k) + NX]
        x_next = rows[k * per : k * per + NX] + w[lay.x_index(k + 1) : lay.x_index(k + 1) + NX]
        s_k = w[lay.u_index(k) + NU]
        want = barrier(x_next, r_safe, braking) - (1 - ctrl.gamma) * barrier(x_k, r_safe, braking)
        # (the OCP regularises the distance by 1e-6 m^2: 1e-7 m^2 here)
        assert rows[k * per + NX] == pytest.approx(want + s_k, abs=1e-6)
        assert np.all(rows[k * per + NX + 1 : (k + 1) * per] == 1.0 + s_k)  # unused slots


def head_on(speed: float, start: float = -1.5) -> ControlProblem:
    """At speed toward POLE from x = start, its target beyond it on the same line."""
    x0 = np.zeros(NX)
    x0[0:3], x0[3] = (start, 0.0, 1.0), speed
    x_ref = np.zeros((N + 1, NX))
    x_ref[:, 0:3] = (4.0, 0.0, 1.0)
    return ControlProblem(
        t=0.0,
        x0=x0,
        x_ref=x_ref,
        platform=np.tile((4.0, 0.0, 1.0), (N + 1, 1)),
        obstacles=np.array([POLE]),
        weights=stage_weights(BASE),
        surface_z=np.zeros(N + 1),
        disturbance=np.zeros(3),
    )


def stop_short(plan: np.ndarray, braking: float) -> np.ndarray:
    """Per stage: distance to r_safe left after stopping from the closing speed at braking."""
    r_safe = POLE[2] + BASE.safety_margin + BASE.cbf_buffer
    rel = plan[:, 0:2] - np.array(POLE[0:2])
    d = np.hypot(rel[:, 0], rel[:, 1])
    closing = np.maximum(0.0, -np.sum(rel * plan[:, 3:5], axis=1) / d)
    return d - r_safe - closing**2 / (2 * braking)


def test_a_plan_closing_on_a_pole_keeps_the_distance_to_stop() -> None:
    """2.5 m/s head-on from 4.5 m: the paper's barrier lets the plan end closing faster than it
    could stop at 3 m/s^2 (its horizon cannot see the braking); with cbf_braking 3 every stage
    of the plan keeps that distance, with no slack, and it brakes within the horizon."""
    paper = make_nmpc(VEHICLE, controller(0.0), "rti").solve(head_on(2.5, -3.5))
    braked = make_nmpc(VEHICLE, controller(3.0), "rti").solve(head_on(2.5, -3.5))
    assert paper.status == braked.status == SolveStatus.OK
    assert paper.slack_max == braked.slack_max == 0.0
    assert stop_short(paper.x_pred, 3.0)[-1] < -0.5
    assert stop_short(braked.x_pred, 3.0).min() > -1e-3
    assert braked.x_pred[-1, 3] < paper.x_pred[-1, 3] - 1.0


def test_the_default_controller_flown_head_on_stops_at_the_barrier() -> None:
    """On the controller's own model (RK4, first control held), 2.5 m/s head-on at a pole with
    the target beyond it and no route around: the default controller (the exact penalty on
    every stage) never comes within the barrier's radius of the pole. With the later stages'
    slack made cheap (slack_decay 0.5) the same flight passed 7 mm from the pole's axis."""
    nmpc = make_nmpc(VEHICLE, BASE, "rti")
    model = nmpc.model
    prob = head_on(2.5)
    x = prob.x0.copy()
    r_safe = POLE[2] + BASE.safety_margin + BASE.cbf_buffer
    closest = np.inf
    for _tick in range(40):
        sol = nmpc.solve(dataclasses.replace(prob, x0=x))
        assert sol.usable, sol.status
        for _ in range(10):
            x = model.rk4(x, sol.u0, model_params(), nmpc.dt / 10)
            closest = min(closest, float(np.hypot(x[0] - POLE[0], x[1] - POLE[1])))
    assert closest > r_safe - 0.02
