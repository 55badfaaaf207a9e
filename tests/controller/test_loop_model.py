"""The loop model: ArduPilot's rate response as the NMPC plans with it, on every solver."""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest

from landerd.config import Config, LoopModelConfig, VehicleConfig
from landerd.controller.model import LoopModel, QuadModel, make_model, model_params
from landerd.controller.nmpc import make_nmpc
from landerd.controller.setpoint import setpoint_from_solution
from landerd.types import GRAVITY, NX, ControlProblem
from tests.controller.weights import stage_weights

LOOP = LoopModelConfig(rate_tau=(0.07, 0.07, 0.2), rate_accel_max=(19.2, 19.2, 4.71))
MODEL = LoopModel(VehicleConfig(), LOOP)
CTRL = dataclasses.replace(Config().controller, model="loop", loop=LOOP, cold_start_budget=0.0)
N = CTRL.horizon_steps


def hover(z: float = 2.0) -> np.ndarray:
    x = np.zeros(NX)
    x[2] = z
    return x


def test_hover_is_an_equilibrium() -> None:
    assert MODEL.u_hover[0] == pytest.approx(VehicleConfig().mass * GRAVITY)
    assert np.abs(MODEL.f_num(hover(20.0), MODEL.u_hover, model_params())).max() < 1e-4


def test_small_rate_step_is_first_order_with_tau() -> None:
    x, u = hover(), MODEL.u_hover.copy()
    u[1] = 0.05  # small: the acceleration limit is not reached (0.05 / 0.07 < 19.2)
    for _ in range(70):  # one tau at 1 ms
        x = MODEL.rk4(x, u, model_params(), 0.001)
    assert x[9] == pytest.approx(0.05 * (1 - math.exp(-1.0)), rel=1e-3)


def test_large_rate_step_is_acceleration_limited() -> None:
    x, u = hover(), MODEL.u_hover.copy()
    x[11], u[3] = -1.0, 1.0  # yaw: 2 / 0.2 = 10 rad/s^2 asked, 4.71 allowed
    xdot = MODEL.f_num(x, u, model_params())
    assert 4.4 < xdot[11] <= 4.71


def test_euler_shooting_step_is_the_exact_rate_response() -> None:
    """Euler at dt = 0.1 on tau = 0.07 would overshoot; the shooting derivative does not."""
    x, u = hover(), MODEL.u_hover.copy()
    u[1:4] = (0.02, -0.03, 0.01)
    dt = 0.1
    xdot = np.array(ca.evalf(MODEL.shooting_dynamics(x, u, model_params(), dt))).ravel()
    stepped = x + dt * xdot
    exact = u[1:4] * (1 - np.exp(-dt / np.array(LOOP.rate_tau)))
    assert stepped[9:12] == pytest.approx(exact, rel=2e-3)
    # the attitude turns by the interval's mean rate
    mean = u[1:4] * (1 - np.array(LOOP.rate_tau) / dt * (1 - np.exp(-dt / np.array(LOOP.rate_tau))))
    assert stepped[6:9] == pytest.approx(dt * mean, rel=2e-3, abs=1e-9)


def test_the_traced_float_dynamics_are_the_loop_model_to_the_last_bit() -> None:
    """The nominal plant flies the loop model through its straight-line copy (tanh included)."""
    from landerd.controller.model import _Floats

    rng = np.random.default_rng(4)
    for _ in range(2000):
        x = rng.normal(0.0, 1.0, 12).tolist()
        x[2] = float(rng.uniform(-0.2, 3.0))  # through the ground-effect floor
        u = [float(rng.uniform(0.0, 32.0)), *rng.normal(0.0, 2.0, 3).tolist()]
        p = [*rng.normal(0.0, 2.0, 3).tolist(), float(rng.uniform(0, 0.5)), 0.97]
        assert MODEL.f_floats(x, u, p) == MODEL.dynamics(x, u, p, _Floats)
    assert "tanh(" in MODEL.__dict__["_traced"].source


def test_make_model_follows_the_config() -> None:
    assert isinstance(make_model(VehicleConfig(), CTRL), LoopModel)
    paper = make_model(VehicleConfig(), dataclasses.replace(CTRL, model="paper"))
    assert isinstance(paper, QuadModel)
    # the bare airframe: no tuned factor slows the paper model's rotation any more
    assert paper.vehicle.inertia == VehicleConfig().inertia


def test_the_default_controller_model_is_the_loop() -> None:
    assert Config().controller.model == "loop"
    assert isinstance(make_model(Config().vehicle, Config().controller), LoopModel)


def problem(x0: np.ndarray, target=(0.0, 0.0, 1.0)) -> ControlProblem:
    x_ref = np.zeros((N + 1, NX))
    x_ref[:, 0:3] = target
    return ControlProblem(
        t=0.0,
        x0=x0,
        x_ref=x_ref,
        platform=np.tile(np.array(target), (N + 1, 1)),
        obstacles=np.zeros((0, 3)),
        weights=stage_weights(CTRL),
        surface_z=np.zeros(N + 1),
        disturbance=np.zeros(3),
    )


@pytest.mark.parametrize("solver", ["rti", "ipopt", "sqp", "fatrop"])
def test_every_solver_flies_the_loop_model_back_to_its_point(solver: str) -> None:
    """Closed loop on the loop model itself (RK4, 10 ms), the setpoint's rates and thrust as
    its inputs: the plan's inputs within bounds, and the displaced hover recovered."""
    nmpc = make_nmpc(VehicleConfig(), CTRL, solver)
    x = hover(1.5)
    x[0:2] = (0.6, -0.4)
    x[3:6] = (0.5, 0.3, -0.2)
    x[6] = 0.1
    b = CTRL.bounds
    for _ in range(40):
        sol = nmpc.solve(problem(x))
        assert sol.usable, (solver, sol.status, nmpc.last_error)
        assert np.abs(sol.u_pred[:, 1:4]).max() <= b.rate_max + 1e-6
        assert np.all(sol.u_pred[:, 0] <= 4 * VehicleConfig().thrust_max + 1e-6)
        sp = setpoint_from_solution(sol, nmpc.model, 0.39, 0.0)
        assert np.allclose(sp.body_rates, sol.u0[1:4]) and sp.thrust_n == sol.u0[0]
        u = np.concatenate(([sp.thrust_n], sp.body_rates))
        for _ in range(10):
            x = MODEL.rk4(x, u, model_params(), 0.01)
    assert np.linalg.norm(x[0:3] - [0.0, 0.0, 1.0]) < 0.03
    assert np.linalg.norm(x[3:6]) < 0.05


@pytest.mark.parametrize("solver", ["rti", "ipopt"])
def test_a_climb_asks_at_most_the_thrust_ceiling(solver: str) -> None:
    """A point 5 m above: the plan climbs with the collective at controller.bounds.
    thrust_ceiling of the rotors' full one, not beyond (the rest is the rate loop's)."""
    full = 4 * VehicleConfig().thrust_max
    for ceiling in (0.7, 0.9):
        bounds = dataclasses.replace(CTRL.bounds, thrust_ceiling=ceiling)
        nmpc = make_nmpc(VehicleConfig(), dataclasses.replace(CTRL, bounds=bounds), solver)
        sol = nmpc.solve(problem(hover(1.0), target=(0.0, 0.0, 6.0)))
        assert sol.usable, (solver, sol.status)
        assert sol.u_pred[:, 0].max() <= ceiling * full + 1e-6
        assert sol.u0[0] >= ceiling * full - 1e-3  # the climb does ask for all of it


@pytest.mark.parametrize("kind", ["paper", "loop"])
def test_both_models_slow_the_vehicle_by_its_drag(kind: str) -> None:
    """vehicle.drag acts on the velocity in both models (one formula): level at hover thrust,
    moving at (2, -1, 0.5) m/s, the acceleration is -drag * v, and zero drag gives none."""
    drag = (0.3, 0.3, 0.1)
    for k in (drag, (0.0, 0.0, 0.0)):
        veh = dataclasses.replace(VehicleConfig(), drag=k)
        model = LoopModel(veh, LOOP) if kind == "loop" else QuadModel(veh)
        x = hover(20.0)
        x[3:6] = [2.0, -1.0, 0.5]
        xdot = model.f_num(x, model.u_hover, model_params())
        assert xdot[3:6] == pytest.approx(-np.array(k) * x[3:6], abs=1e-4), (kind, k)
