"""Closed loops through the one control step on the nominal-model plant.

The plant is the controller's own model (``QuadModel.rk4`` at 100 Hz, the NMPC's inertia)
with its own mass and thrust scale, the NMPC's rotor thrusts u0 held over the tick; when the pilot
flies a fallback (no solution) the plant runs a body-rate loop on the setpoint, as ArduPilot
would. It adds what a landing needs: ground and deck contact, a platform, perfect mocap poses,
an autopilot that carries out ARM / FORCE_DISARM / SET_MODE_LAND and reports it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest

from landerd.config import Config as _Config
from landerd.controller.model import QuadModel, model_params
from landerd.controller.nmpc import make_nmpc
from landerd.pilot import Pilot
from landerd.types import (
    Action,
    Command,
    Observations,
    ObstacleObs,
    Pose,
    StepResult,
    Telemetry,
)

RATE = 100.0
TICK = 0.1
DECK_HALF = 0.4  # m, half the deck footprint
DECK_TOP = 0.3  # m


def static_deck(_t: float) -> np.ndarray:
    return np.array([3.0, 0.0, DECK_TOP])


def line_deck(t: float) -> np.ndarray:
    return np.array([-3.0 + 1.0 * t, 1.5, DECK_TOP])


class Plant:
    """Nominal-model quadrotor with contact, a platform and a minimal autopilot."""

    def __init__(
        self,
        config: Config,
        deck: Callable[[float], np.ndarray] | None,
        mass_scale: float = 1.0,
        thrust_scale: float = 1.0,
    ) -> None:
        self.vehicle = config.vehicle
        # the NMPC's own (paper) model of the airframe, so that u0 held over the tick does on
        # the plant what the plan says it does
        truth = dataclasses.replace(config.vehicle, mass=config.vehicle.mass * mass_scale)
        self.model = QuadModel(truth)
        self.thrust_scale = thrust_scale
        self.deck = deck
        self.hover_throttle = config.vehicle.hover_throttle
        self.t = 0.0
        self.x = np.zeros(12)
        self.x[2] = config.vehicle.gear_height
        self.armed = False
        self.mode = "STABILIZE"
        self.u: np.ndarray | None = None  # rotor thrusts held (NMPC)
        self.rates_cmd: tuple[np.ndarray, float] | None = None  # fallback setpoint
        self.deck_contact_t: float | None = None
        self.deck_contact_xy: np.ndarray | None = None

    def telemetry(self) -> Telemetry:
        return Telemetry(
            t=self.t,
            armed=self.armed,
            mode=self.mode,
            euler=self.x[6:9].copy(),
            body_rates=self.x[9:12].copy(),
            attitude_t=self.t,
        )

    def pose(self) -> Pose:
        return Pose(self.t, self.x[0:3].copy(), self.x[6:9].copy())

    def deck_pose(self) -> Pose | None:
        return None if self.deck is None else Pose(self.t, self.deck(self.t), np.zeros(3))

    def apply(self, step: StepResult) -> None:
        for action in step.actions:
            if action is Action.ARM:
                self.armed = True
            elif action in (Action.FORCE_DISARM, Action.DISARM):
                self.armed = False
            elif action is Action.SET_MODE_GUIDED:
                self.mode = "GUIDED"
            elif action is Action.SET_MODE_LAND:
                self.mode = "LAND"
        self.u, self.rates_cmd = None, None
        if step.setpoint is None or self.mode != "GUIDED":
            return
        if step.solution is not None and not step.fallback:
            self.u = np.asarray(step.solution.u0, dtype=float)
        else:
            thrust = step.setpoint.thrust_norm * self.vehicle.mass * 9.80665 / self.hover_throttle
            self.rates_cmd = (np.asarray(step.setpoint.body_rates, dtype=float), thrust)

    def advance(self, duration: float) -> None:
        for _ in range(round(duration * RATE)):
            self._substep(1.0 / RATE)

    def _surface(self) -> tuple[float, np.ndarray]:
        if self.deck is not None:
            d = self.deck(self.t)
            if np.all(np.abs(self.x[0:2] - d[0:2]) <= DECK_HALF):
                dv = (self.deck(self.t + 0.01) - d) / 0.01
                return float(d[2]), dv
        return 0.0, np.zeros(3)

    def _motors(self) -> np.ndarray:
        if not self.armed:
            return np.zeros(4)
        if self.u is not None:
            return self.u
        if self.rates_cmd is not None:
            rates, thrust = self.rates_cmd
            inertia = np.asarray(self.model.vehicle.inertia)
            torque = inertia * 20.0 * (rates - self.x[9:12])
            return self.model.mix(thrust, torque)
        return np.zeros(4)

    def _substep(self, dt: float) -> None:
        surface, surface_v = self._surface()
        p = model_params(surface_z=surface, thrust_scale=self.thrust_scale)
        self.x = self.model.rk4(self.x, self._motors(), p, dt)
        self.t += dt
        surface, surface_v = self._surface()
        floor = surface + self.vehicle.gear_height
        if self.x[2] <= floor:  # resting on the ground or the deck: ride it
            if surface > 0.0 and self.deck_contact_t is None:
                self.deck_contact_t = self.t
                self.deck_contact_xy = self.x[0:2] - self.deck(self.t)[0:2]
            self.x[2] = floor
            self.x[3:6] = surface_v
            self.x[6:8] = 0.0
            self.x[9:12] = 0.0


def fly(
    config: Config,
    plant: Plant,
    duration: float,
    *,
    land_at: float | None = None,
    hide_platform: Callable[[StepResult], bool] | None = None,
    fail_solver: Callable[[float, str], bool] | None = None,
    hide_drone: Callable[[float], bool] | None = None,
    solver: str = "rti",
    obstacles: tuple[ObstacleObs, ...] = (),
) -> tuple[Pilot, list[StepResult], list[np.ndarray]]:
    """Fly from the ground: arm at the second tick, land at ``land_at``; returns the steps and truth."""
    nmpc = make_nmpc(config.vehicle, config.controller, solver)
    pilot = Pilot(config, hover_throttle=plant.hover_throttle)
    steps: list[StepResult] = []
    truth: list[np.ndarray] = []
    platform_hidden = False
    last_drone = plant.pose()
    last_deck = plant.deck_pose()
    while plant.t < duration - 1e-9:
        now = plant.t
        if not (hide_drone and hide_drone(now)):
            last_drone = plant.pose()
        if not platform_hidden:
            last_deck = plant.deck_pose()
        obs = Observations(
            drone=last_drone, platform=last_deck, obstacles=obstacles, telemetry=plant.telemetry()
        )
        if len(steps) == 1:  # one tick to see the pose first
            ok, why = pilot.command(now, Command.ARM)
            assert ok, why
        if land_at is not None and abs(now - land_at) < 1e-6:
            ok, why = pilot.command(now, Command.LAND)
            assert ok, why
        problem = pilot.prepare(now, obs)
        solution = nmpc.solve(problem) if problem is not None else None
        if solution is not None and (
            not solution.usable or (fail_solver and fail_solver(now, pilot.phase))
        ):
            solution = None
        step = pilot.finish(now, solution)
        steps.append(step)
        truth.append(plant.x.copy())
        if hide_platform is not None and not platform_hidden:
            platform_hidden = hide_platform(step)
        plant.apply(step)
        plant.advance(TICK)
    return pilot, steps, truth


def phases(steps: list[StepResult]) -> list[str]:
    out: list[str] = []
    for s in steps:
        if not out or out[-1] != s.phase:
            out.append(s.phase)
    return out


def transitions(steps: list[StepResult]) -> list[tuple[str, str, str]]:
    return [
        (e.data["from"], e.data["to"], e.data["reason"])
        for s in steps
        for e in s.events
        if e.kind == "transition"
    ]


def Config() -> _Config:  # noqa: N802 - the real Config, made deterministic
    """The shipped config, with the cold start unbounded in wall time (deterministic tests),
    on the paper's rotor-thrust model: this plant is that rigid body, driven by u0's thrusts."""
    cfg = _Config()
    return dataclasses.replace(
        cfg, controller=dataclasses.replace(cfg.controller, cold_start_budget=0.0, model="paper")
    )


SEQUENCE = ["IDLE", "TAKEOFF", "HOLD", "APPROACH", "TRACK", "DESCEND", "TOUCHDOWN", "LANDED"]


def test_hover_without_offset_on_weaker_thrust_and_heavier_vehicle() -> None:
    """Thrust 5 % weaker and mass 3 % heavier than the model: hold within 1 cm after settling."""
    config = Config()
    plant = Plant(config, deck=None, mass_scale=1.03, thrust_scale=0.95)
    pilot, steps, truth = fly(config, plant, 14.0)
    assert phases(steps) == ["IDLE", "TAKEOFF", "HOLD"]
    hold = pilot.mission.hold_point
    settled = np.array(truth[-30:])  # the last 3 s
    err = np.linalg.norm(settled[:, 0:3] - hold, axis=1)
    assert err.max() < 0.01, err.max()
    # the thrust error was learned, not integrated away by luck: 0.95 / 1.03
    assert pilot.estimator.thrust_scale == pytest.approx(0.95 / 1.03, abs=0.01)


def test_without_the_disturbance_estimate_the_same_loop_sags() -> None:
    """The contrast that makes the test above mean something: no learning, 13 cm low."""
    config = Config()
    frozen = dataclasses.replace(
        config.estimator, disturbance_noise=1e-12, disturbance_init_std=1e-9
    )
    config = dataclasses.replace(config, estimator=frozen)
    plant = Plant(config, deck=None, mass_scale=1.03, thrust_scale=0.95)
    pilot, _steps, truth = fly(config, plant, 8.0)
    assert pilot.mission.hold_point[2] - truth[-1][2] > 0.05


@pytest.mark.parametrize(("deck", "land_at"), [(static_deck, 5.0), (line_deck, 5.0)])
def test_whole_sequence_from_arm_to_landed(deck, land_at) -> None:
    """arm -> takeoff -> hold -> land -> approach -> track -> descend -> touchdown -> landed."""
    config = Config()
    plant = Plant(config, deck=deck)
    _pilot, steps, _truth = fly(config, plant, 16.0, land_at=land_at)
    assert phases(steps) == SEQUENCE, transitions(steps)
    touchdown = next(s for s in steps if s.phase == "TOUCHDOWN")
    assert Action.FORCE_DISARM in touchdown.actions
    assert not plant.armed
    # the drone came down on the deck, near its centre, and rides it
    assert plant.deck_contact_t is not None
    assert np.linalg.norm(plant.deck_contact_xy) < 0.05
    assert np.linalg.norm(plant.x[0:2] - deck(plant.t)[0:2]) < 0.1
    assert all(s.fallback == "" for s in steps if s.phase in ("TRACK", "DESCEND"))


def test_platform_lost_in_descent_goes_around_to_hold() -> None:
    config = Config()
    plant = Plant(config, deck=static_deck)
    descending: list[float] = []

    def hide(step: StepResult) -> bool:  # the platform vanishes 0.3 s into the descent
        if step.phase == "DESCEND":
            descending.append(step.t)
        return len(descending) >= 3

    pilot, steps, truth = fly(config, plant, 18.0, land_at=5.0, hide_platform=hide)
    assert phases(steps) == [
        "IDLE",
        "TAKEOFF",
        "HOLD",
        "APPROACH",
        "TRACK",
        "DESCEND",
        "ABORT",
        "HOLD",
    ]
    edges = transitions(steps)
    abort = next(e for e in edges if e[1] == "ABORT")
    assert abort[0] == "DESCEND" and abort[2].startswith("platform lost")
    assert edges[-1] == ("ABORT", "HOLD", "go-around complete")
    assert plant.deck_contact_t is None  # it never touched down
    hold = pilot.mission.hold_point
    assert np.allclose(hold[0:2], static_deck(0.0)[0:2], atol=0.02)
    assert np.linalg.norm(truth[-1][0:3] - hold) < 0.1


def test_solver_failures_fly_the_shifted_plan_then_hover_then_abort_to_hold() -> None:
    """From 6 s on in TRACK every solve fails: shifted plan, hover law, ABORT after k, HOLD."""
    config = Config()
    plant = Plant(config, deck=static_deck)
    failing: list[float] = []

    def fail(now: float, phase: str) -> bool:
        if phase == "TRACK" or failing:
            failing.append(now)
        return bool(failing)

    pilot, steps, truth = fly(config, plant, 16.0, land_at=5.0, fail_solver=fail)
    first = next(i for i, s in enumerate(steps) if s.t >= failing[0] - 1e-9)
    k = config.mission.solver_failures_abort
    labels = [s.fallback for s in steps[first:]]
    n_shift = round(config.mission.shifted_plan_max_age / config.controller.dt)
    assert labels[:n_shift] == ["shifted_plan"] * n_shift
    assert set(labels[n_shift:]) == {"hover"}  # never a tick without a setpoint
    assert all(s.setpoint is not None for s in steps[first:])
    failures = [e for s in steps for e in s.events if e.kind == "solver_failure"]
    assert len(failures) == len(failing)
    edges = transitions(steps)
    assert ("TRACK", "ABORT", f"{k} solver failures in a row") in edges
    assert edges[-1] == ("ABORT", "HOLD", "go-around complete")
    # the hover controller held the vehicle up: no altitude lost below the track height
    z = np.array([x[2] for x in truth[first:]])
    assert z.min() > DECK_TOP + config.mission.approach_height - 0.15
    assert np.linalg.norm(truth[-1][0:3] - pilot.mission.hold_point) < 0.15


@pytest.mark.parametrize("with_pole", [True, False])
def test_an_abort_in_the_approach_goes_around_the_pole_to_the_deck_at_walking_pace(
    with_pole: bool,
) -> None:
    """Every solve fails early in the approach, a pole between the drone and the deck (or
    none). The abort's hold point is above the deck (machine._abort), across the pole; the hover
    law, which has no barrier of its own, must fly there around the pole (along the route) and
    no faster than fallback_speed_max: a far hold point once asked it for full tilt all the way."""
    config = Config()
    plant = Plant(config, deck=static_deck)
    pole = ObstacleObs(np.array([1.5, 0.05]), 0.2)
    if not with_pole:
        pole = ObstacleObs(np.array([1.5, 30.0]), 0.2)  # far off the way: the straight line
    failing: list[float] = []

    def fail(now: float, phase: str) -> bool:
        if (phase == "APPROACH" and now >= 5.3 - 1e-9) or failing:
            failing.append(now)
        return bool(failing)

    pilot, steps, truth = fly(config, plant, 20.0, land_at=5.0, fail_solver=fail, obstacles=(pole,))
    first = next(i for i, s in enumerate(steps) if s.t >= failing[0] - 1e-9)
    assert ("APPROACH", "ABORT", "3 solver failures in a row") in transitions(steps)
    deck = static_deck(0.0)
    assert np.allclose(pilot.mission.hold_point[0:2], deck[0:2], atol=0.05)
    assert {s.fallback for s in steps[first + 10 :]} == {"hover"}
    path = np.array([x[0:2] for x in truth[first:]])
    clearance = np.hypot(*(path - pole.position).T) - pole.radius
    assert clearance.min() >= config.controller.safety_margin  # the spec's 0.30 m
    speed = np.array([np.linalg.norm(x[3:5]) for x in truth[first + 10 :]])
    assert speed.max() <= config.mission.fallback_speed_max * 1.15
    assert np.linalg.norm(truth[-1][0:3] - pilot.mission.hold_point) < 0.15


def test_own_pose_lost_briefly_coasts_for_good_hands_over_to_land_mode() -> None:
    config = Config()
    plant = Plant(config, deck=None)
    gap = (8.0, 8.0 + config.mission.pose_coast_age + 0.2)  # 0.35 s: coast, no transition
    _pilot, steps, truth = fly(config, plant, 10.0, hide_drone=lambda t: gap[0] <= t < gap[1])
    assert phases(steps) == ["IDLE", "TAKEOFF", "HOLD"]
    coasting = [s for s in steps if gap[0] + config.mission.pose_coast_age < s.t < gap[1]]
    assert coasting and all(s.fallback == "shifted_plan" for s in coasting)
    z = np.array([x[2] for x in truth[75:]])
    assert np.abs(z - config.mission.hold_altitude).max() < 0.05

    plant = Plant(config, deck=None)
    _pilot, steps, _truth = fly(config, plant, 10.0, hide_drone=lambda t: t >= 6.0)
    assert phases(steps) == ["IDLE", "TAKEOFF", "HOLD", "FAILSAFE"]
    fs = next(s for s in steps if s.phase == "FAILSAFE")
    assert Action.SET_MODE_LAND in fs.actions and fs.setpoint is None
    assert fs.t - 6.0 >= config.mission.pose_failsafe_age
    assert plant.mode == "LAND"


def test_ground_effect_aiming_at_the_resting_height_never_touches_down() -> None:
    """The prototype's finding: with the OGE hover thrust in the cost, a descent aimed at the
    resting height hovers above the deck (ground effect). The default aims below the deck top."""
    config = Config()
    naive = dataclasses.replace(config.mission, descent_undershoot=0.0)
    config = dataclasses.replace(config, mission=naive)
    plant = Plant(config, deck=static_deck)
    _pilot, steps, truth = fly(config, plant, 16.0, land_at=5.0)
    assert phases(steps)[-1] == "DESCEND" and plant.deck_contact_t is None
    feet = np.array([x[2] for x in truth[-20:]]) - config.vehicle.gear_height - DECK_TOP
    assert feet.min() > config.mission.touchdown_height  # stuck hovering above the deck
