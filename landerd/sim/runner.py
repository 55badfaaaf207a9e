"""One landing in simulated time: the world, the one control step, and a stand-in operator.

Each tick (``daemon.rate_hz``): mocap samples delivered by now and the autopilot's telemetry
become :class:`Observations`; ``Pilot.prepare -> Nmpc.solve -> Pilot.finish`` (the one control
step, as the daemon runs it) gives a setpoint and actions; the setpoint reaches the world's
autopilot ``compute_delay`` seconds later (``timing="fixed"``: a machine-
independent stand-in for the solve and link time; ``timing="measured"``: the solve's own wall
time plus the link, and an answer later than the daemon's solve budget is discarded as the
daemon's worker would discard it), and the actions (ARM, FORCE_DISARM, SET_MODE_LAND, ...) are
sent as the daemon sends them. The operator arms at ``operator.arm`` and asks to land from
``operator.land`` on (repeating until the pilot accepts).

Plants: ``"truth"`` is the scenario's world with every disturbance; ``"nominal"`` is the
controller's own model (``controller.model``; no mass/thrust error, drag, wind, noise, latency
or lag) driven with the NMPC's inputs directly (paper: rotor thrusts; loop: collective thrust
and rate commands), so a solver can be judged apart from model mismatch.

On the truth plant the autopilot is the ArduCopter stand-in flown in-process
(:class:`landerd.sim.inprocess.InProcessAutopilot`): the daemon's own MAVLink frames in, its
telemetry out, so the bench meets ArduPilot's rate input, thrust-as-thrust, GUID_TIMEOUT and
LAND exactly as ``landerd sim`` does. The nominal plant has no autopilot in between.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from landerd.config import Config, VehicleConfig
from landerd.controller.model import ControllerModel, LoopModel, controller_vehicle, make_model
from landerd.sim.inprocess import InProcessAutopilot
from landerd.sim.scenario import Scenario
from landerd.sim.world import World
from landerd.types import Action, Command, Observations, Pose, Solution, StepResult, Telemetry

Plant = Literal["truth", "nominal"]
Timing = Literal["fixed", "measured"]
LINK_DELAY = 0.005  # s, MAVLink to the autopilot (measured timing)

POSE_FORWARD_STEP = 0.025  # s, the daemon forwards mocap to the autopilot at 40 Hz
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


class _NominalPlant:
    """The controller's own model flown with the NMPC's inputs: no autopilot between."""

    def __init__(self, world: World, model: ControllerModel) -> None:
        self.world = world
        self.hover_throttle = world.hover_throttle
        self._loop = isinstance(model, LoopModel)

    def forward_pose(self, pose: Pose, velocity: np.ndarray | None) -> None:
        pass  # no autopilot EKF to feed

    def carry_out(self, action: Action) -> None:
        if action is Action.ARM:
            self.world.arm()
        elif action in (Action.DISARM, Action.FORCE_DISARM):
            self.world.disarm()

    def send(self, step: StepResult) -> None:
        if self._loop and step.setpoint is not None:
            # the loop model's inputs are the setpoint itself (also the fallback's)
            sp = step.setpoint
            self.world.command_inputs(np.concatenate(([sp.thrust_n], sp.body_rates)))
        elif step.solution is not None:
            self.world.command_thrusts(step.solution.u0)
        elif step.setpoint is not None:
            self.world.command_rates(step.setpoint.body_rates, step.setpoint.thrust_norm)

    def advance(self, duration: float) -> None:
        self.world.step(duration)

    def telemetry(self) -> Telemetry:
        return self.world.telemetry()


class _StandInAutopilot(InProcessAutopilot):
    def send(self, step: StepResult) -> None:
        if step.setpoint is not None:
            self.send_setpoint(step.setpoint)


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
    plant_model = make_model(config.vehicle, config.controller) if plant == "nominal" else None
    world = World(
        world_scenario, seed=seed, vehicle=_plant_vehicle(config, plant), model=plant_model
    )
    if nmpc is None:
        nmpc = make_nmpc(config.vehicle, config.controller, solver)
    else:
        nmpc.reset()
    autopilot: _NominalPlant | _StandInAutopilot
    if plant == "nominal":
        autopilot = _NominalPlant(world, world.model)
    else:
        autopilot = _StandInAutopilot(world, params={"MOT_THST_HOVER": world.hover_throttle})
    pilot = Pilot(config, hover_throttle=autopilot.hover_throttle)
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
    velocity: np.ndarray | None = None  # the estimate's, forwarded with the pose as the daemon does
    armed_asked = False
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
            telemetry=autopilot.telemetry(),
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

        if step.estimate is not None:
            velocity = step.estimate[3:6]
        _advance(autopilot, world, latest, velocity, delay)  # the solve and the link
        mode_before = autopilot.telemetry().mode
        for action in step.actions:
            autopilot.carry_out(action)
            if _hands_over(action, mode_before) and not _is_failsafe(step.phase):
                result.failsafes += 1  # a hand-over the phase name did not already count
        autopilot.send(step)
        _advance(autopilot, world, latest, velocity, tick - delay)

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


def _advance(
    autopilot: _NominalPlant | _StandInAutopilot,
    world: World,
    latest: dict[str, Pose],
    velocity: np.ndarray | None,
    duration: float,
) -> None:
    """Step the vehicle, forwarding the newest drone pose every POSE_FORWARD_STEP."""
    remaining = duration
    while remaining > 1e-9:
        h = min(POSE_FORWARD_STEP, remaining)
        autopilot.advance(h)
        remaining -= h
        for sample in world.mocap():
            latest[sample.object] = sample.pose
        drone = latest.get("drone")
        if drone is not None:
            autopilot.forward_pose(drone, velocity)


def _hands_over(action: Action, mode: str) -> bool:
    """Did this action hand the vehicle to one of ArduPilot's own modes?"""
    wanted = {Action.SET_MODE_LAND: "LAND", Action.SET_MODE_HOLD: "BRAKE"}.get(action)
    return wanted is not None and mode != wanted


def _plant_vehicle(config: Config, plant: Plant) -> VehicleConfig:
    """The airframe the world flies: the vehicle config, or exactly the NMPC's own copy of it."""
    return (
        config.vehicle
        if plant == "truth"
        else controller_vehicle(config.vehicle, config.controller)
    )


def _is_failsafe(phase: str) -> bool:
    p = phase.lower()
    return "failsafe" in p or "abort" in p
