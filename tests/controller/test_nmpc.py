"""The NMPC-CBF: regulation, bounds and CBF rows in the plan, solver agreement, failure status."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from landerd.config import Config, ControllerConfig
from landerd.controller.codegen import cache_dir
from landerd.controller.model import QuadModel, model_params
from landerd.controller.nmpc import SOLVERS, Nmpc, make_nmpc
from landerd.types import NX, ControlProblem, SolveStatus, StageWeights
from tests.controller.weights import stage_weights

# No wall-clock budget on cold starts: the tests must not depend on this machine's load. The
# paper's rotor-thrust model (the loop model has its own tests: test_loop_model.py). The
# problems below were laid out for a 0.34 m barrier (margin + a 4 cm buffer): with the derived
# 26 cm buffer the pole of test_rti_agrees_with_ipopt sits on the plan's straight line and
# the two solvers' plans differ by 5e-3 at the last stage (their first controls still < 1e-3)
# the exact penalty on every stage (slack_decay 1): these problems compare the solvers on the
# paper's soft barrier, and fatrop does not converge on the decayed weights of the last stages
# of test_plan_respects_bounds_and_cbf (101 iterations; the loop model's default solver is rti)
CFG = dataclasses.replace(
    Config(),
    controller=dataclasses.replace(
        Config().controller,
        cold_start_budget=0.0,
        model="paper",
        cbf_buffer=0.04,
        slack_decay=1.0,
        cbf_braking=0.0,  # the paper's h (test_braking_barrier.py has the braking one)
    ),
)
N = CFG.controller.horizon_steps
DATA = Path(__file__).parent / "data"


def weights(controller: ControllerConfig = CFG.controller) -> StageWeights:
    return stage_weights(controller)  # the paper model: its R is controller.r


def problem(
    x0: np.ndarray,
    target: tuple[float, float, float] = (0.0, 0.0, 1.0),
    obstacles: list[tuple[float, float, float]] | None = None,
) -> ControlProblem:
    x_ref = np.zeros((N + 1, NX))
    x_ref[:, 0:3] = target
    return ControlProblem(
        t=0.0,
        x0=np.asarray(x0, float),
        x_ref=x_ref,
        platform=np.tile(np.array(target), (N + 1, 1)),
        obstacles=np.array(obstacles if obstacles else [], float).reshape(-1, 3),
        weights=weights(),
        surface_z=np.zeros(N + 1),
        disturbance=np.zeros(3),
    )


def state(p: tuple[float, float, float], v: tuple[float, float, float] = (0, 0, 0)) -> np.ndarray:
    x = np.zeros(NX)
    x[0:3], x[3:6] = p, v
    return x


@pytest.fixture(scope="module")
def solvers() -> dict[str, Nmpc]:
    return {name: make_nmpc(CFG.vehicle, CFG.controller, name) for name in SOLVERS}


def close_loop(
    nmpc: Nmpc, x: np.ndarray, seconds: float, obstacles=None
) -> tuple[np.ndarray, list]:
    """The nominal plant (RK4 at 100 Hz, first control held over the interval)."""
    model = nmpc.model
    p = model_params()
    sols = []
    for _ in range(round(seconds / nmpc.dt)):
        sol = nmpc.solve(problem(x, obstacles=obstacles))
        assert sol.usable, sol.status
        sols.append(sol)
        for _ in range(10):
            x = model.rk4(x, sol.u0, p, nmpc.dt / 10)
    return x, sols


@pytest.mark.parametrize("name", SOLVERS)
def test_displaced_hover_comes_back(solvers: dict[str, Nmpc], name: str) -> None:
    nmpc = solvers[name]
    nmpc.reset()
    x0 = state((0.6, -0.4, 1.5), (0.5, 0.3, -0.2))
    x0[6] = 0.1  # rolled
    x, _ = close_loop(nmpc, x0, 4.0)
    assert np.linalg.norm(x[0:3] - [0.0, 0.0, 1.0]) < 0.03
    assert np.linalg.norm(x[3:6]) < 0.05
    assert np.abs(x[6:8]).max() < 0.02


SAFETY_MARGIN = 0.30  # m, the paper's margin around each obstacle


def check_plan(nmpc: Nmpc, prob: ControlProblem, sol, cbf_tol: float) -> None:
    """Bounds and the CBF rows of the returned plan, up to the reported slack."""
    c, veh = nmpc.config, nmpc.model.vehicle
    b = c.bounds
    eps = 1e-6
    assert np.all(sol.u_pred >= veh.thrust_min - eps)
    assert np.all(sol.u_pred <= veh.thrust_max + eps)
    assert np.allclose(sol.x_pred[0], prob.x0)
    assert np.abs(sol.x_pred[1:, 9:12]).max() <= b.rate_max + eps
    assert np.abs(sol.x_pred[2:, 6:8]).max() <= b.tilt_max + eps
    assert np.abs(sol.x_pred[2:, 3:6]).max() <= b.speed_max + eps
    assert sol.slack_max >= 0.0  # reported clipped at zero
    assert c.safety_margin == SAFETY_MARGIN
    for xo, yo, r in prob.obstacles:
        if r <= 0:
            continue
        r_safe = r + SAFETY_MARGIN + c.cbf_buffer  # what the plan must keep
        h = (sol.x_pred[:, 0] - xo) ** 2 + (sol.x_pred[:, 1] - yo) ** 2 - r_safe**2
        rows = h[1:] - (1 - c.gamma) * h[:-1]
        assert rows.min() >= -sol.slack_max - cbf_tol


# An obstacle on the straight line to the target, the drone coming at it.
OBSTACLE = [(1.0, 0.05, 0.2)]
X_TOWARD = state((-0.5, 0.0, 1.0), (1.0, 0.0, 0.0))


@pytest.mark.parametrize("name", SOLVERS)
def test_plan_respects_bounds_and_cbf(solvers: dict[str, Nmpc], name: str) -> None:
    nmpc = solvers[name]
    nmpc.reset()
    prob = problem(X_TOWARD, target=(2.5, 0.0, 1.0), obstacles=OBSTACLE)
    sol = nmpc.solve(prob)  # cold: converged (the RTI iterates its first solve)
    assert sol.status == SolveStatus.OK
    check_plan(nmpc, prob, sol, cbf_tol=1e-6)
    # the avoidance is active: without the obstacle the plan goes through it
    nmpc.reset()
    free = nmpc.solve(problem(X_TOWARD, target=(2.5, 0.0, 1.0)))
    assert np.abs(free.x_pred[:, 1]).max() < 0.02 < np.abs(sol.x_pred[:, 1]).max()


def test_rti_ticks_keep_the_cbf(solvers: dict[str, Nmpc]) -> None:
    """Warm RTI ticks: one Gauss-Newton step each, so the quadratic CBF rows hold to the
    linearisation error (a step's squared position change, well under 1e-3 m^2 here)."""
    nmpc = solvers["rti"]
    nmpc.reset()
    x = X_TOWARD.copy()
    model = nmpc.model
    for tick in range(25):
        prob = problem(x, target=(2.5, 0.0, 1.0), obstacles=OBSTACLE)
        sol = nmpc.solve(prob)
        assert sol.status == SolveStatus.OK
        assert sol.iterations == 1 or tick == 0  # the first tick converges
        check_plan(nmpc, prob, sol, cbf_tol=1e-3)
        for _k in range(10):
            x = model.rk4(x, sol.u0, model_params(), 0.01)
        xo, yo, r = OBSTACLE[0]
        assert np.hypot(x[0] - xo, x[1] - yo) > r + CFG.controller.safety_margin - 0.02


def test_rti_agrees_with_ipopt(solvers: dict[str, Nmpc]) -> None:
    """On one problem both converge to the same local optimum (tolerance 1e-6 on the KKT error,
    resp. on the Gauss-Newton step), so their first controls agree far below 1e-3 N (0.03 % of
    the 3.7 N hover thrust of a rotor). In closed loop the RTI takes one step per tick from the
    shifted plan, so during a transient it trails the converged answer by about the change of
    the problem over one tick (measured 0.11 N at most here, hence 0.2 N), and once the problem
    stops changing the iteration contracts onto the optimum (below 1e-3 N within 1.5 s)."""
    ipopt, rti = solvers["ipopt"], solvers["rti"]
    prob = problem(X_TOWARD, target=(2.5, 0.0, 1.0), obstacles=OBSTACLE)
    ipopt.reset()
    rti.reset()
    a, b = ipopt.solve(prob), rti.solve(prob)
    assert np.abs(a.u0 - b.u0).max() < 1e-3
    assert np.abs(a.x_pred - b.x_pred).max() < 1e-3

    ipopt.reset()
    rti.reset()
    x = state((0.6, -0.4, 1.5), (0.5, 0.3, -0.2))
    x[6] = 0.1
    model = rti.model
    gaps = []
    for _ in range(30):
        prob = problem(x)
        a, b = ipopt.solve(prob), rti.solve(prob)
        gaps.append(float(np.abs(a.u0 - b.u0).max()))
        for _k in range(10):
            x = model.rk4(x, b.u0, model_params(), 0.01)
    assert max(gaps) < 0.2
    assert max(gaps[15:]) < 1e-3


def test_unused_obstacle_slots_change_nothing(solvers: dict[str, Nmpc]) -> None:
    nmpc = solvers["rti"]
    x0 = state((0.3, 0.2, 1.2), (0.5, 0.0, 0.0))
    nmpc.reset()
    free = nmpc.solve(problem(x0))
    nmpc.reset()
    unused = nmpc.solve(problem(x0, obstacles=[(0.5, 0.0, 0.0), (0.0, 0.5, -1.0)]))
    assert np.abs(free.u_pred - unused.u_pred).max() < 1e-9


@pytest.mark.parametrize("name", SOLVERS)
def test_bad_input_is_a_status_not_an_exception(solvers: dict[str, Nmpc], name: str) -> None:
    nmpc = solvers[name]
    x0 = state((0.0, 0.0, 1.0))
    nan_state = x0.copy()
    nan_state[3] = np.nan
    assert nmpc.solve(problem(nan_state)).status == SolveStatus.FAILED
    bad = dataclasses.replace(problem(x0), x_ref=np.zeros((3, NX)))
    sol = nmpc.solve(bad)
    assert sol.status == SolveStatus.FAILED and not sol.usable
    assert sol.u0.shape == (4,) and sol.x_pred.shape == (N + 1, NX)
    garbage = dataclasses.replace(problem(x0), x0="not a state", weights=None)
    assert nmpc.solve(garbage).status == SolveStatus.FAILED
    assert nmpc.solve(problem(x0)).status == SolveStatus.OK  # and the next tick works


INSIDE = state((0.8, 0.0, 1.0), (1.5, 0.0, 0.0))  # within r_safe of OBSTACLE, heading in


@pytest.mark.parametrize("decay", [1.0, 0.5])
def test_stage_k_slack_costs_slack_decay_to_the_k(decay: float) -> None:
    """controller.slack_decay: a unit of CBF slack at stage k costs decay^k of what it costs at
    stage 0 (L1 and L2 alike), in the OCP every solver takes its cost from."""
    from landerd.controller.ocp import Ocp

    ctrl = dataclasses.replace(CFG.controller, slack_decay=decay)
    ocp = Ocp(QuadModel(CFG.vehicle), ctrl)
    lay = ocp.layout
    f = ca.Function("f", [ocp.w, ocp.p], [ocp.f])
    p = np.zeros(lay.np)
    p[lay.p_thrust_scale] = 1.0  # (zero would divide the hover input by it)
    w0 = np.zeros(lay.nw)
    base = float(f(w0, p))
    unit = ctrl.slack_l1 * 0.3 + ctrl.slack_l2 * 0.09
    for k in (0, 3, N - 1):
        w = w0.copy()
        w[lay.u_index(k) + 4] = 0.3  # the slack follows the stage's four inputs
        assert float(f(w, p)) - base == pytest.approx(unit * decay**k, rel=1e-9)


@pytest.mark.parametrize("name", ["ipopt", "rti"])
def test_hard_cbf_fails_as_status_where_soft_still_plans(name: str) -> None:
    prob = problem(INSIDE, target=(2.5, 0.0, 1.0), obstacles=OBSTACLE)
    hard_cfg = dataclasses.replace(CFG.controller, cbf="hard")
    hard = make_nmpc(CFG.vehicle, hard_cfg, name).solve(prob)
    assert hard.status == SolveStatus.INFEASIBLE
    soft_nmpc = make_nmpc(CFG.vehicle, CFG.controller, name)
    soft = soft_nmpc.solve(prob)
    assert soft.status == SolveStatus.OK
    assert soft.slack_max > 0.0
    check_plan(soft_nmpc, prob, soft, cbf_tol=1e-6)
    # and it steers out: the plan ends outside the safe radius
    xo, yo, r = OBSTACLE[0]
    end = soft.x_pred[-1]
    assert np.hypot(end[0] - xo, end[1] - yo) > r + CFG.controller.safety_margin


def test_unknown_solver_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown solver"):
        make_nmpc(CFG.vehicle, CFG.controller, "nope")


def test_model_shared_with_the_plant() -> None:
    nmpc = make_nmpc(CFG.vehicle, CFG.controller, "rti")
    assert isinstance(nmpc.model, QuadModel)
    assert nmpc.horizon_steps == N and nmpc.dt == CFG.controller.dt


def test_compiled_linearisation_matches_the_virtual_machine() -> None:
    """controller.codegen changes speed, not answers."""
    vm_cfg = dataclasses.replace(CFG.controller, codegen=False)
    vm = make_nmpc(CFG.vehicle, vm_cfg, "rti")
    cc = make_nmpc(CFG.vehicle, CFG.controller, "rti")
    assert cc._rti.compiled and not vm._rti.compiled
    assert list(cache_dir().glob("rti_linearise-*.so"))
    prob = problem(X_TOWARD, target=(2.5, 0.0, 1.0), obstacles=OBSTACLE)
    a, b = vm.solve(prob), cc.solve(prob)
    assert np.abs(a.u_pred - b.u_pred).max() < 1e-9


@pytest.mark.parametrize("model", ["paper", "loop"])
def test_rti_plans_back_inside_a_speed_bound_the_measurement_is_past(model: str) -> None:
    """A gust or the lagged loop overshooting in a chase: the measured speed is past
    bounds.speed_max, and level, the first stages cannot brake below it. The hard boxes have no
    answer at all; the soft QP relaxes them (the stage slack) and plans the braking."""
    controller = dataclasses.replace(CFG.controller, model=model)
    nmpc = make_nmpc(CFG.vehicle, controller, "rti")
    v_max = controller.bounds.speed_max
    x0 = state((0.0, 0.0, 1.0), (v_max + 1.0, 0.0, 0.0))
    prob = problem(x0, target=(3.0, 0.0, 1.0))
    sol = nmpc.solve(prob)
    assert sol.status == SolveStatus.OK, sol.status
    assert 0.5 < sol.box_slack < 1.0 + 1e-6  # given up only as far as it must be
    speed = sol.x_pred[:, 3]
    assert speed[2] > v_max  # stage 2 cannot be inside it: relaxed, not dropped silently
    assert speed[-1] < v_max  # and the plan brakes back inside
    assert np.all(np.diff(speed[1:]) < 1e-6)  # never speeding up
    # the same tick with a speed the bound allows needs no slack
    nmpc.reset()
    calm = nmpc.solve(problem(state((0.0, 0.0, 1.0), (v_max - 1.0, 0.0, 0.0)), (3.0, 0.0, 1.0)))
    assert calm.status == SolveStatus.OK and calm.box_slack == 0.0


@pytest.mark.parametrize("name", SOLVERS)
def test_the_plan_keeps_above_the_floor_it_is_given(solvers: dict[str, Nmpc], name: str) -> None:
    """A reference below the floor (a dive the cost would take): every solver keeps the plan's
    z at or above ControlProblem.floor_z from stage 2 on; without the floor it goes lower."""
    nmpc = solvers[name]
    x0 = state((0.0, 0.0, 1.0))
    nmpc.reset()
    free = nmpc.solve(problem(x0, target=(0.0, 0.0, 0.0)))
    assert free.x_pred[2:, 2].min() < 0.6
    floored = dataclasses.replace(problem(x0, target=(0.0, 0.0, 0.0)), floor_z=np.full(N + 1, 0.6))
    nmpc.reset()
    sol = nmpc.solve(floored)
    assert sol.status == SolveStatus.OK, sol.status
    assert sol.x_pred[2:, 2].min() >= 0.6 - 1e-5
    bad = dataclasses.replace(floored, floor_z=np.full(N + 1, np.nan))
    assert nmpc.solve(bad).status == SolveStatus.FAILED  # bad input is a status


def test_a_speed_past_its_bound_does_not_loosen_the_floor() -> None:
    """Each kind of box has its own slack: a plan that must exceed speed_max (measured past it)
    still keeps its height floor (one shared slack let plans dive 1.4 m below it)."""
    nmpc = make_nmpc(CFG.vehicle, dataclasses.replace(CFG.controller, model="loop"), "rti")
    v_max = CFG.controller.bounds.speed_max
    x0 = state((0.0, 0.0, 1.0), (v_max + 1.0, 0.0, 0.0))
    prob = dataclasses.replace(problem(x0, target=(3.0, 0.0, 0.0)), floor_z=np.full(N + 1, 1.0))
    sol = nmpc.solve(prob)
    assert sol.status == SolveStatus.OK, sol.status
    assert sol.box_slack > 0.5  # the speed bound is given up ...
    assert sol.x_pred[2:, 2].min() >= 1.0 - 1e-4  # ... the floor is not


def transient_gaps(rti: Nmpc, ipopt: Nmpc) -> tuple[list[float], list[int]]:
    """RTI against the converged answer tick by tick, flying the RTI's first control from a
    displaced, moving, tilted start: (max |u0 gap| per tick, Gauss-Newton steps per tick)."""
    ipopt.reset()
    rti.reset()
    x = state((0.6, -0.4, 1.5), (0.5, 0.3, -0.2))
    x[6] = 0.1
    gaps, steps = [], []
    for _ in range(30):
        prob = problem(x)
        a, b = ipopt.solve(prob), rti.solve(prob)
        assert b.status == SolveStatus.OK
        gaps.append(float(np.abs(a.u0 - b.u0).max()))
        steps.append(b.iterations)
        for _k in range(10):
            x = rti.model.rk4(x, b.u0, model_params(), 0.01)
    return gaps, steps


def test_more_steps_per_tick_trail_the_converged_answer_less(solvers: dict[str, Nmpc]) -> None:
    """controller.rti_steps: during a transient each extra Gauss-Newton step contracts the tick's
    answer onto the converged one (one step trails it by about the problem's change over a
    tick, 0.13 N here; three steps by under 1e-3 N), and a tick stops stepping once a step is
    below the tolerance, so a settled problem costs fewer steps than the cap."""
    three = make_nmpc(CFG.vehicle, dataclasses.replace(CFG.controller, rti_steps=3), "rti")
    one_gaps, one_steps = transient_gaps(solvers["rti"], solvers["ipopt"])
    three_gaps, three_steps = transient_gaps(three, solvers["ipopt"])
    assert set(one_steps[1:]) == {1}
    assert max(one_gaps[1:]) > 0.05  # the transient is real: one step trails it
    assert max(three_gaps[1:]) < 0.1 * max(one_gaps[1:])
    assert max(three_steps[1:]) == 3
    assert min(three_steps[1:]) < 3


def test_a_failed_extra_step_keeps_the_first_steps_plan() -> None:
    """An extra step whose QP fails must not cost the tick its answer: the first step's plan
    flies, with status OK, exactly as rti_steps 1 would have flown it."""
    controller = dataclasses.replace(CFG.controller, rti_steps=3)
    prob = problem(state((0.6, -0.4, 1.5), (0.5, 0.3, -0.2)))
    reference = make_nmpc(CFG.vehicle, dataclasses.replace(controller, rti_steps=1), "rti")
    nmpc = make_nmpc(CFG.vehicle, controller, "rti")
    for solver in (reference, nmpc):
        solver.solve(prob)  # the cold start converges; the next tick is warm
    real_step = nmpc._rti.step
    calls = []

    def second_step_fails() -> tuple[np.ndarray, bool, int]:
        w, ok, iterations = real_step()
        calls.append(ok)
        return (w * np.nan, False, iterations) if len(calls) == 2 else (w, ok, iterations)

    nmpc._rti.step = second_step_fails
    moved = problem(state((0.55, -0.35, 1.45), (0.6, 0.2, -0.1)))
    want, got = reference.solve(moved), nmpc.solve(moved)
    assert len(calls) == 2
    assert got.status == SolveStatus.OK and got.iterations == 1
    assert np.array_equal(got.u0, want.u0)
    assert np.array_equal(got.x_pred, want.x_pred)


def recorded_dive() -> tuple[ControlProblem, np.ndarray]:
    """A warm RTI tick recorded in tune2.yaml run 183 (estimator.imu_drag on, default configs):
    APPROACH at 0.5 m chasing a deck 10 m off at 2.2 m/s, sinking at 1.2 m/s, the floor 0.4 m.
    Its problem and the warm start (the previous tick's plan)."""
    d = np.load(DATA / "rti_dive_tick.npz")
    weights = StageWeights(q=d["q"], r=d["r"], q_terminal=d["q_terminal"], lambdas=d["lambdas"])
    prob = ControlProblem(
        t=float(d["t"]),
        x0=d["x0"],
        x_ref=d["x_ref"],
        platform=d["platform"],
        obstacles=d["obstacles"],
        weights=weights,
        surface_z=d["surface_z"],
        disturbance=d["disturbance"],
        thrust_scale=float(d["thrust_scale"]),
        floor_z=d["floor_z"],
    )
    return prob, d["warm_start"]


@pytest.mark.parametrize("scale", [1.0, 10.0])
def test_the_height_slack_costs_enough_that_a_chase_does_not_dive(scale: float) -> None:
    """controller.height_slack_scale on the recorded tick: at 1 the plan's dive below the floor
    (an L1 cost of slack_l1 per metre) was cheaper than the chase it bought, so the RTI cut
    thrust to its floor and planned 0.7 m below the plan floor, into the ground (the flight hit
    it at 1.25 m/s); at 10 the first control is full thrust and the plan stays above ground."""
    prob, warm = recorded_dive()
    controller = dataclasses.replace(Config().controller, height_slack_scale=scale)
    nmpc = make_nmpc(Config().vehicle, controller, "rti")
    nmpc._w = warm.copy()  # the warm tick as flown
    sol = nmpc.solve(prob)
    assert sol.status == SolveStatus.OK
    _, upper = nmpc.model.input_bounds(controller.bounds)
    ceiling = float(upper[0])
    lowest = float(sol.x_pred[2:, 2].min())
    if scale == 1.0:
        assert sol.u0[0] < 0.5 * ceiling and lowest < 0.0
    else:
        assert sol.u0[0] > 0.99 * ceiling and lowest > 0.0
