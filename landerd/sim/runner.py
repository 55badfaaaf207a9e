"""One landing in simulated time: the world, the one control step, and a stand-in operator.

Each tick (``daemon.rate_hz``): mocap samples delivered by now and the autopilot's telemetry
become :class:`Observations`; ``Pilot.prepare -> Nmpc.solve -> Pilot.finish`` (the one control
step, as the daemon runs it) gives a setpoint and actions; the setpoint reaches the world's
ArduPilot-like rate loop ``compute_delay`` seconds later (``timing="fixed"``: a machine-
independent stand-in for the solve and link time; ``timing="measured"``: the solve's own wall
time plus the link, and an answer later than the daemon's solve budget is discarded as the
daemon's worker would discard it), and the actions (ARM, FORCE_DISARM, SET_MODE_LAND, ...) are
carried out on the world. The operator arms at ``operator.arm`` and asks to land from
``operator.land`` on (repeating until the pilot accepts).

Plants: ``"truth"`` is the scenario's world with every disturbance; ``"nominal"`` is the
controller's own model (no mass/thrust error, drag, wind, noise, latency or lag) driven with the
NMPC's rotor thrusts directly, so a solver can be judged apart from model mismatch.

The small autopilot behaviours ArduPilot would add (LAND mode, position hold, GUID_TIMEOUT) are
here, not in the world: the world is physics only.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from landerd.config import Config, VehicleConfig
from landerd.sim.scenario import Scenario
from landerd.sim.world import World
from landerd.types import Action, Command, Observations, Pose, Solution, StepResult

Plant = Literal["truth", "nominal"]
Timing = Literal["fixed", "measured"]
LINK_DELAY = 0.005  # s, MAVLink to the autopilot (measured timing)

GUID_TIMEOUT = 3.0  # s, ArduPilot's default: no setpoint for this long -> level and hold
LAND_SPEED = 0.5  # m/s, ArduPilot's LAND_SPEED default (50 cm/s)
LAND_DISARM_DELAY = 2.0  # s on the ground in LAND before ArduPilot disarms by itself
SETTLE_AFTER_END = 0.5  # s simulated after the outcome is decided (the drone settles)


@dataclass
class RunResult:
    """What one landing produced (plain data: crosses process boundaries)."""

    scenario: str
    seed: int
    outcome: str  # "landed" | "missed" | "collided" | "timeout"
    fpe: float | None  # m, horizontal drone-to-deck-centre distance at first deck contact
    min_clearance: float | None  # m, closest approach to an obstacle surface (no margin)
    collided: bool
    touchdown_speed: float | None  # m/s, vertical, relative to the deck
    solve_times: list[float] = field(default_factory=list)  # s, per solve
    solver_failures: int = 0  # solves whose answer was not usable
    late_solves: int = 0  # answers over the daemon's solve budget (measured timing only)
    failsafes: int = 0  # entries into a failsafe/abort phase or a hand-over to LAND / HOLD
    land_command_t: float | None = None  # s, when the pilot accepted "land"
    land_retries: int = 0  # "land" asked again after an abort
    end_t: float = 0.0  # s, simulated
    phases: list[tuple[float, str]] = field(default_factory=list)  # (t, phase) on each change
    collided_with: str = ""  # "obstacle" | "deck" (flew into its side)

    @property
    def landed(self) -> bool:
        return self.outcome == "landed"

    @property
    def duration(self) -> float:
        """s from the accepted land command to touchdown (or to the end of the run)."""
        return self.end_t - (self.land_command_t if self.land_command_t is not None else 0.0)


class _AutopilotModes:
    """What ArduPilot does by itself in LAND, position hold and after GUID_TIMEOUT.

    Uses the truth state (ArduPilot's EKF on external navigation is close to it) and plain
    cascaded P loops: velocity -> tilt -> body rates; vertical speed -> throttle.
    """

    def __init__(self, world: World) -> None:
        self.world = world
        self.mode = "GUIDED"
        self._vz_int = 0.0
        self._on_ground_since: float | None = None

    def command(self, h: float) -> None:
        w = self.world
        x = w.truth
        vz_target = -LAND_SPEED if self.mode == "LAND" else 0.0
        # horizontal braking: a = -k v, small-angle tilt for it (yaw-rotated into the body)
        ax, ay = -1.2 * x[3], -1.2 * x[4]
        cy, sy = math.cos(x[8]), math.sin(x[8])
        pitch_d = float(np.clip((cy * ax + sy * ay) / 9.80665, -0.3, 0.3))
        roll_d = float(np.clip(-(-sy * ax + cy * ay) / 9.80665, -0.3, 0.3))
        rates = np.array([5.0 * (roll_d - x[6]), 5.0 * (pitch_d - x[7]), -1.0 * x[11]])
        err = vz_target - x[5]
        self._vz_int = float(np.clip(self._vz_int + 0.5 * err * h, -0.3, 0.3))
        tilt = max(math.cos(x[6]) * math.cos(x[7]), 0.5)
        throttle = w.hover_throttle * (1.0 + 0.6 * err + self._vz_int) / tilt
        w.command_rates(rates, throttle)
        if self.mode == "LAND" and w.armed:
            if w.contact != "air":
                if self._on_ground_since is None:
                    self._on_ground_since = w.t
                if w.t - self._on_ground_since >= LAND_DISARM_DELAY:
                    w.disarm()
            else:
                self._on_ground_since = None


def run_landing(
    scenario: Scenario,
    seed: int | None = None,
    config: Config | None = None,
    solver: str | None = None,
    plant: Plant = "truth",
    nmpc: Any = None,
    compute_delay: float = 0.02,
    timing: Timing = "fixed",
    on_step: Callable[[World, StepResult], None] | None = None,
) -> RunResult:
    """Fly one scenario to its outcome (or its time limit) and measure it.

    ``nmpc`` may be passed in to reuse one built solver across runs (it is reset first).
    """
    from landerd.controller.nmpc import make_nmpc  # heavy (CasADi); not needed to import us
    from landerd.pilot import Pilot

    config = config if config is not None else Config()
    seed = scenario.seed if seed is None else seed
    world_scenario = scenario if plant == "truth" else scenario.without_disturbances()
    world = World(world_scenario, seed=seed, vehicle=_plant_vehicle(config, plant))
    if nmpc is None:
        nmpc = make_nmpc(config.vehicle, config.controller, solver)
    else:
        nmpc.reset()
    pilot = Pilot(config, hover_throttle=world.hover_throttle)
    pilot.set_hover_throttle(world.hover_throttle)
    autopilot = _AutopilotModes(world)
    tick = 1.0 / config.daemon.rate_hz
    fixed_delay = min(max(compute_delay, 0.0), 0.5 * tick)
    budget = config.daemon.solve_budget * tick

    result = RunResult(
        scenario=scenario.name,
        seed=seed,
        outcome="timeout",
        fpe=None,
        min_clearance=None,
        collided=False,
        touchdown_speed=None,
    )
    latest: dict[str, Pose] = {}
    armed_asked = False
    last_setpoint_t = -math.inf
    last_phase = ""
    end_at: float | None = None
    hold_since: float | None = None

    while world.t < scenario.time_limit - 1e-9:
        now = world.t
        for sample in world.mocap():
            latest[sample.object] = sample.pose
        if not armed_asked and now >= scenario.operator.arm - 1e-9:
            armed_asked, _ = pilot.command(now, Command.ARM)
        if (
            armed_asked
            and result.land_command_t is None
            and now >= scenario.operator.land - 1e-9
            and pilot.command(now, Command.LAND)[0]
        ):
            result.land_command_t = now
        # after an abort the operator waits in HOLD a little, then asks again (a few times)
        hold_since = hold_since if last_phase == "HOLD" else None
        if last_phase == "HOLD" and hold_since is None:
            hold_since = now
        if (
            result.land_command_t is not None
            and hold_since is not None
            and result.land_retries < scenario.operator.land_retries
            and now - hold_since >= scenario.operator.retry_after - 1e-9
            and pilot.command(now, Command.LAND)[0]
        ):
            result.land_retries += 1
            hold_since = None
        obs = Observations(
            drone=latest.get("drone"),
            platform=latest.get("platform"),
            obstacles=world.obstacles,
            telemetry=world.telemetry(mode=autopilot.mode),
        )
        problem = pilot.prepare(now, obs)
        solution: Solution | None = None
        delay = fixed_delay
        if problem is not None:
            solution = nmpc.solve(problem)
            result.solve_times.append(solution.solve_time)
            if timing == "measured":
                if solution.solve_time > budget:
                    result.late_solves += 1
                    solution = None  # the daemon's worker answer would be discarded as late
                else:
                    delay = min(solution.solve_time + LINK_DELAY, 0.9 * tick)
            if solution is not None and not solution.usable:
                result.solver_failures += 1
                solution = None
        step = pilot.finish(now, solution)
        if step.phase != last_phase:
            result.phases.append((now, step.phase))
            if _is_failsafe(step.phase):
                result.failsafes += 1
            last_phase = step.phase
        if on_step is not None:
            on_step(world, step)

        world.step(delay)  # the answer reaches the autopilot after the solve and the link
        for action in step.actions:
            if _carry_out(action, world, autopilot) and not _is_failsafe(step.phase):
                result.failsafes += 1  # a hand-over the phase name did not already count
        if autopilot.mode == "GUIDED" and step.setpoint is not None:
            last_setpoint_t = now
            if plant == "nominal" and step.solution is not None:
                world.command_thrusts(step.solution.u0)
            else:
                world.command_rates(step.setpoint.body_rates, step.setpoint.thrust_norm)
        elif autopilot.mode == "GUIDED" and world.armed and now - last_setpoint_t > GUID_TIMEOUT:
            autopilot.command(tick)  # ArduPilot levels and holds when setpoints stop
        if autopilot.mode != "GUIDED":
            autopilot.command(tick)
        world.step(tick - delay)

        if end_at is None and (world.collided or world.landed or world.missed):
            end_at = world.t + SETTLE_AFTER_END
            result.end_t = world.t if not world.landed else float(world.landed_at or world.t)
        if end_at is not None and world.t >= end_at - 1e-9:
            break

    result.outcome = world.outcome if world.outcome != "flying" else "timeout"
    if result.outcome == "timeout":
        result.end_t = world.t
    result.fpe = world.fpe
    result.min_clearance = world.min_clearance
    result.collided = world.collided
    result.collided_with = world.collided_with
    result.touchdown_speed = world.touchdown_speed
    return result


def _plant_vehicle(config: Config, plant: Plant) -> VehicleConfig:
    """The airframe the world flies: the vehicle config, or exactly the NMPC's own copy of it.

    The NMPC may model rotation slower than the bare airframe (``controller.inertia_scale``,
    standing in for the autopilot's rate loop); the nominal plant is the controller's model, so
    it takes that inertia too.
    """
    scale = getattr(config.controller, "inertia_scale", 1.0)
    if plant == "truth" or scale == 1.0:
        return config.vehicle
    inertia = tuple(i * scale for i in config.vehicle.inertia)
    return dataclasses.replace(config.vehicle, inertia=inertia)


def _is_failsafe(phase: str) -> bool:
    p = phase.lower()
    return "failsafe" in p or "abort" in p


def _carry_out(action: Action, world: World, autopilot: _AutopilotModes) -> bool:
    """Do what the pilot asked; True when the vehicle was handed to ArduPilot's own modes."""
    handed = False
    if action is Action.ARM:
        world.arm()
    elif action in (Action.DISARM, Action.FORCE_DISARM):
        world.disarm()
    elif action is Action.SET_MODE_GUIDED:
        autopilot.mode = "GUIDED"
    elif action in (Action.SET_MODE_LAND, Action.SET_MODE_HOLD):
        mode = "LAND" if action is Action.SET_MODE_LAND else "HOLD"
        handed = autopilot.mode != mode
        autopilot.mode = mode
    return handed
