"""The control step's interface: problems, refusals, actions, bad input, hover throttle."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from landerd.config import Config
from landerd.pilot import Pilot
from landerd.types import (
    Action,
    Command,
    Observations,
    ObstacleObs,
    Pose,
    Solution,
    SolveStatus,
    Telemetry,
)

CFG = Config()
N = CFG.controller.horizon_steps


def ground_pose(t: float) -> Pose:
    return Pose(t, np.array([0.0, 0.0, CFG.vehicle.gear_height]), np.zeros(3))


def test_idle_asks_for_no_solve_and_sends_nothing() -> None:
    pilot = Pilot(CFG)
    assert pilot.prepare(0.0, Observations(drone=ground_pose(0.0))) is None
    step = pilot.finish(0.0, None)
    assert step.phase == "IDLE" and step.setpoint is None and step.actions == ()
    assert step.estimate is not None and step.fallback == ""


def test_arm_queues_guided_and_arm_then_poses_the_takeoff_problem() -> None:
    pilot = Pilot(CFG)
    assert pilot.command(0.0, Command.ARM) == (False, "no fresh own pose")
    pilot.prepare(0.0, Observations(drone=ground_pose(0.0)))
    pilot.finish(0.0, None)
    assert pilot.command(0.05, Command.LAND) == (False, "land only from HOLD, now IDLE")
    assert pilot.command(0.05, Command.ARM) == (True, "taking off")
    obstacles = (
        ObstacleObs(np.array([5.0, 0.0]), 0.3),
        ObstacleObs(np.array([1.0, 0.0]), 0.2),
        ObstacleObs(np.array([np.nan, 0.0]), 0.2),  # garbage: dropped
    )
    problem = pilot.prepare(0.1, Observations(drone=ground_pose(0.1), obstacles=obstacles))
    assert problem is not None and pilot.phase == "TAKEOFF"
    assert problem.x_ref.shape == (N + 1, 12) and problem.platform.shape == (N + 1, 3)
    assert problem.surface_z.shape == (N + 1,)
    assert np.all(np.diff(problem.x_ref[:, 2]) > 0)  # the takeoff reference climbs
    assert problem.x_ref[-1, 2] < CFG.mission.hold_altitude  # at a bounded rate
    obs = problem.obstacles
    assert obs.shape == (CFG.controller.max_obstacles, 3)
    assert np.allclose(obs[0], [1.0, 0.0, 0.2]) and np.allclose(obs[1], [5.0, 0.0, 0.3])
    assert np.all(obs[2:, 2] < 0)  # unused slots
    assert np.allclose(problem.weights.lambdas, 0.0)  # no platform seen: no J_pos
    step = pilot.finish(0.1, None)  # a failed first solve: no plan yet, so the hover law
    assert step.actions[:2] == (Action.SET_MODE_GUIDED, Action.ARM)
    assert step.fallback == "hover" and step.setpoint is not None
    kinds = [e.kind for e in step.events]
    assert "command_refused" in kinds and "command" in kinds and "solver_failure" in kinds
    assert "transition" in kinds


def test_garbage_never_raises_and_is_counted() -> None:
    pilot = Pilot(CFG)
    pilot.prepare(0.0, Observations(drone=ground_pose(0.0)))
    pilot.finish(0.0, None)
    bad = [
        Pose(0.1, np.array([np.nan, 0.0, 0.0]), np.zeros(3)),
        Pose(0.2, np.array([1.0, 2.0]), np.zeros(3)),
        Pose(0.3, np.array([40.0, 0.0, 0.0]), np.zeros(3)),  # 40 m in 0.1 s
    ]
    for i, pose in enumerate(bad):
        t = 0.1 * (i + 1)
        pilot.prepare(
            t,
            Observations(
                drone=pose, platform=pose, telemetry=Telemetry(t, body_rates=np.array([np.nan] * 3))
            ),
        )
        step = pilot.finish(t, None)
        assert step.phase == "IDLE"
        assert any(e.kind.startswith("pose_") for e in step.events)
    counts = pilot.estimator.health.counts
    assert counts["invalid"] == 2 and counts["outlier"] == 1
    assert np.allclose(pilot.estimator.state_at(0.4)[0:3], [0.0, 0.0, CFG.vehicle.gear_height])


def test_a_non_finite_solution_is_a_failure_not_a_setpoint() -> None:
    pilot = Pilot(CFG)
    pilot.prepare(0.0, Observations(drone=ground_pose(0.0)))
    pilot.finish(0.0, None)
    pilot.command(0.0, Command.ARM)
    problem = pilot.prepare(0.1, Observations(drone=ground_pose(0.1)))
    nan = Solution(
        u0=np.full(4, np.nan),
        x_pred=np.zeros((N + 1, 12)),
        u_pred=np.zeros((N, 4)),
        status=SolveStatus.OK,
        iterations=1,
        solve_time=0.001,
    )
    assert problem is not None
    step = pilot.finish(0.1, nan)
    assert step.solution is None and step.fallback == "hover"
    assert np.isfinite(step.setpoint.thrust_n) and pilot.solver_failures == 1


def test_hover_throttle_scales_thrust_norm_and_bad_values_are_ignored() -> None:
    pilot = Pilot(CFG, hover_throttle=0.3)
    pilot.set_hover_throttle(1.7)
    pilot.set_hover_throttle(float("nan"))
    assert pilot.hover_throttle == 0.3
    pilot.set_hover_throttle(0.45)
    assert pilot.hover_throttle == 0.45
    pilot.prepare(0.0, Observations(drone=ground_pose(0.0)))
    step = pilot.finish(0.0, None)
    assert [e.kind for e in step.events].count("bad_parameter") == 2
    pilot.command(0.0, Command.ARM)
    pilot.prepare(0.1, Observations(drone=ground_pose(0.1)))
    sp = pilot.finish(0.1, None).setpoint
    mg = CFG.vehicle.mass * 9.80665
    assert abs(sp.thrust_norm - min(1.0, sp.thrust_n * 0.45 / mg)) < 1e-9


def test_health_reports_ages_innovations_and_counts() -> None:
    pilot = Pilot(CFG)
    assert pilot.health(0.0)["pose_age"] == float("inf")
    for i in range(5):
        t = 0.1 * i
        pilot.prepare(t, Observations(drone=ground_pose(t)))
        pilot.finish(t, None)
    pilot.prepare(0.5, Observations(drone=Pose(0.5, np.array([9.0, 0, 0]), np.zeros(3))))
    pilot.finish(0.5, None)
    h = pilot.health(0.6)
    assert abs(h["pose_age"] - 0.2) < 1e-9 and h["poses_accepted"] == 5
    assert h["pose_outlier"] == 1 and h["platform_age"] == float("inf")
    assert h["phase"] == "IDLE" and h["thrust_scale"] == 1.0


@pytest.mark.parametrize("model", ["loop", "paper"])
def test_a_malformed_solution_is_an_error_event_and_the_hover_law_flies(model: str) -> None:
    cfg = dataclasses.replace(CFG, controller=dataclasses.replace(CFG.controller, model=model))
    pilot = Pilot(cfg)
    pilot.prepare(0.0, Observations(drone=ground_pose(0.0)))
    pilot.finish(0.0, None)
    pilot.command(0.0, Command.ARM)
    assert pilot.prepare(0.1, Observations(drone=ground_pose(0.1))) is not None
    short = Solution(
        u0=np.full(3, 3.0),  # not one control (loop reads its setpoint from u0 alone)
        x_pred=np.zeros((1, 12)),  # no stage 1: paper's setpoint cannot be read from it
        u_pred=np.zeros((0, 4)),
        status=SolveStatus.OK,
        iterations=1,
        solve_time=0.001,
    )
    step = pilot.finish(0.1, short)
    assert any(e.kind == "pilot_error" for e in step.events)
    assert step.fallback == "hover" and step.setpoint is not None and step.solution is None
    assert pilot.counts["pilot_error"] == 1


def test_the_mission_sees_the_trackers_scored_prediction_error() -> None:
    """The deck on a 2 m circle at 1 m/s: once 1 s of predictions has come due, the mission's
    input carries the tracker's horizon error, and it tells the predictor that lags the turn (ca
    7.5 cm) from the one that follows it (imm 2.8 cm this early in the track: its wander mode,
    whose turn relaxes, still holds some of the probability; 1.4 cm while that turn was held)."""
    seen = {}
    for model in ("ca", "imm"):
        cfg = dataclasses.replace(
            CFG,
            estimator=dataclasses.replace(
                CFG.estimator, platform_model=model, platform_check_ahead=1.0
            ),
        )
        pilot = Pilot(cfg)
        for i in range(300):
            t = i / 100
            deck = np.array([2.0 * np.cos(t / 2), 2.0 * np.sin(t / 2), 0.3])
            obs = Observations(drone=ground_pose(t), platform=Pose(t, deck, np.zeros(3)))
            pilot.prepare(t, obs)
            pilot.finish(t, None)
            if i == 50:
                assert pilot._mission_input(t).platform_prediction_error is None
        seen[model] = pilot._mission_input(3.0).platform_prediction_error
    assert seen["imm"] is not None and seen["ca"] is not None
    assert seen["imm"] < 0.04 < seen["ca"]


def test_a_command_that_cannot_stop_clear_of_a_pole_is_replaced_by_braking() -> None:
    """The stop guard in the control step: at 2 m/s along a line through a pole, the same
    coasting answer flies while braking after it stays clear, then the braking law does, with
    one guard_brake event and a count per braked tick."""
    pilot = Pilot(CFG)
    pole = (ObstacleObs(np.array([0.0, 0.0]), 0.2),)

    def obs(t: float) -> Observations:
        pose = Pose(t, np.array([-6.0 + 2.0 * t, 0.0, 1.5]), np.zeros(3))
        return Observations(drone=pose, obstacles=pole)

    pilot.prepare(0.0, obs(0.0))
    pilot.finish(0.0, None)
    assert pilot.command(0.0, Command.ARM)[0]
    coast = Solution(
        u0=np.array([CFG.vehicle.mass * 9.81, 0.0, 0.0, 0.0]),
        x_pred=np.zeros((N + 1, 12)),
        u_pred=np.zeros((N, 4)),
        status=SolveStatus.OK,
        iterations=1,
        solve_time=0.001,
    )
    kinds: list[str] = []
    for i in range(1, 26):  # to x = -1.0 m: 0.5 m outside the guard's radius
        t = 0.1 * i
        assert pilot.prepare(t, obs(t)) is not None
        step = pilot.finish(t, coast)
        kinds += [e.kind for e in step.events]
        x = -6.0 + 2.0 * t
        if x <= -3.0:  # 2.4 m out: braking from here is easily clear
            assert step.fallback == "" and step.setpoint.thrust_n == coast.u0[0]
    assert step.fallback == "guard" and step.solution is coast
    assert kinds.count("guard_brake") == 1 and pilot.counts["guard_brake"] >= 1
    assert step.setpoint.body_rates[1] < -0.5  # pitching back: braking against +x
