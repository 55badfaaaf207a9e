"""One landing in simulated time: the world, the one control step, and a stand-in operator.

Each tick (``daemon.rate_hz``): mocap samples delivered by now and the autopilot's telemetry
become :class:`Observations`; ``Pilot.prepare -> Nmpc.solve -> Pilot.finish`` (the one control
step, as the daemon runs it) gives a setpoint and actions; the setpoint reaches the world's
autopilot ``compute_delay`` seconds later (``timing="fixed"``: a machine-
independent stand-in for the solve and link time; ``timing="measured"``: the solve's own wall
time plus the link, and an answer later than the daemon's solve budget is discarded as the
daemon's worker would discard it), and the actions (ARM, FORCE_DISARM, SET_MODE_LAND, ...) are
sent as the daemon sends them, and the autopilot's answer to ARM goes back to the pilot
(``Pilot.arm_result``) as the daemon's link hands it over.

Time: the world's clock starts at the autopilot's power-on. The stand-in boots as ArduCopter
does (EKF at ~5 s, the IMU-consistency pre-arm checks pass at ~23 s); meanwhile the daemon's
side runs as it would (poses forwarded, the control step ticking in IDLE) and the scenario's own
clock is held (the platform waits at its start, no mocap dropout begins). The operator waits for
"ready to arm" as a person would: the scenario's t = 0 is the first tick at which the telemetry
says the pre-arm checks pass (``RunResult.ready_t`` s after power-on; the nominal plant has no
autopilot and is ready at once). From then on ``operator.arm`` / ``operator.land``,
``motion.start_time``, the dropouts and ``time_limit`` count, and every time in the
:class:`RunResult` is on that clock. The operator arms at the first tick at or after
``operator.arm`` at which the telemetry does not say "not ready" (``prearm_ok`` is not False),
and asks to land from ``operator.land`` on (repeating until the pilot accepts). If the autopilot
is not ready ``BOOT_LIMIT`` s after power-on, the run ends "not ready to arm: <reason>".

An airborne start (``drone.start`` above the surface) is a vehicle found flying: powered on long
ago, armed in GUIDED, holding the start pose (``ArduCopterStandIn.start_in_flight``); the
mission adopts it in HOLD (``Pilot.adopt_airborne``) and the scenario's clock runs from t = 0.
One the bench cannot fly (inside an obstacle) is a ConfigError naming ``drone.start``.

Every run says why it ended: ``RunResult.outcome`` is one of :data:`OUTCOMES`, judged on the
truth's newest touchdown and the mission's last word (:func:`judge`); a landing is the newest
touchdown on the deck inside its footprint, the mission in LANDED and the motors off.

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

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from landerd.config import Config, ConfigError
from landerd.controller.model import ControllerModel, LoopModel, make_model
from landerd.io.mavlink import CommandResult
from landerd.sim.inprocess import InProcessAutopilot
from landerd.sim.scenario import Scenario
from landerd.sim.world import Touchdown, World
from landerd.types import Action, Command, Observations, Pose, Solution, StepResult, Telemetry

Plant = Literal["truth", "nominal"]
Timing = Literal["fixed", "measured"]
LINK_DELAY = 0.005  # s, MAVLink to the autopilot (measured timing)

POSE_FORWARD_STEP = 0.025  # s, the daemon forwards mocap to the autopilot at 40 Hz
SETTLE_AFTER_END = 0.5  # s simulated after the outcome is decided (the drone settles)
MISSION_SETTLE = 3.0  # s at most after that for the mission to reach LANDED / IDLE


OUTCOMES = (
    "landed",  # the newest touchdown on the deck inside its footprint, the mission in LANDED,
    #            the motors off
    "missed",  # down and disarmed beside the deck (the newest touchdown on the ground)
    "collided",  # an obstacle, or the side of the deck
    "arm refused: <ArduPilot's words>",  # a final ARM refusal ended TAKEOFF
    "failsafe",  # the autopilot took the vehicle (FAILSAFE) and it did not land
    "timed out in <PHASE>",  # the scenario's time limit, in the mission's phase then
    "not ready to arm: <reason>",  # the autopilot never said ready within BOOT_LIMIT
)
BOOT_LIMIT = 60.0  # s after power-on for the autopilot to say it is ready to arm


@dataclass
class RunResult:
    """What one landing produced (plain data: crosses process boundaries). Times are on the
    scenario's clock (t = 0 when the autopilot said ready to arm, ``ready_t`` after power-on)."""

    scenario: str
    seed: int
    outcome: str  # one of OUTCOMES
    fpe: float | None  # m, horizontal drone-to-deck-centre distance at the last touchdown (deck)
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
    ready_t: float | None = None  # s after power-on when the autopilot said ready to arm
    arm_attempts: int = 0  # ARM commands sent (retries of a passing refusal included)
    touchdowns: list[Touchdown] = field(default_factory=list)  # every one, scenario time
    final_phase: str = ""
    guard_brakes: int = 0  # ticks the stop guard flew its braking law (controller/guard.py)

    @property
    def landed(self) -> bool:
        return self.outcome == "landed"

    @property
    def duration(self) -> float:
        """s from the accepted land command to touchdown (or to the end of the run)."""
        return self.end_t - (self.land_command_t if self.land_command_t is not None else 0.0)


def judge(
    world: World,
    phase: str,
    phase_reason: str,
    failsafe_seen: bool,
    motors_off: bool | None = None,
) -> str:
    """Why the run ended (one of OUTCOMES), from the truth and the mission's last word.

    ``motors_off``: whether the autopilot has the motors off, where the world cannot tell (a
    real SITL's JSON physics always runs; ArduPilot disarms); default: the world's own state.
    """
    off = (not world.armed) if motors_off is None else motors_off
    if world.collided:
        return "collided"
    if world.landed and phase == "LANDED" and off:
        return "landed"
    if phase == "IDLE" and phase_reason.startswith("arm refused"):
        return phase_reason
    if failsafe_seen:
        return "failsafe"
    if world.missed and off:
        return "missed"
    return f"timed out in {phase}"


class _NominalPlant:
    """The controller's own model flown with the NMPC's inputs: no autopilot between."""

    def __init__(self, world: World, model: ControllerModel) -> None:
        self.world = world
        self.hover_throttle = world.hover_throttle
        self._loop = isinstance(model, LoopModel)

    def forward_pose(self, pose: Pose, velocity: np.ndarray | None) -> None:
        pass  # no autopilot EKF to feed

    def carry_out(self, action: Action) -> CommandResult | None:
        if action is Action.ARM:
            self.world.arm()
        elif action in (Action.DISARM, Action.FORCE_DISARM):
            self.world.disarm()
        return None  # nothing answers: nothing refuses

    def start_airborne(self) -> None:
        self.world.start_hovering()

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
        # no autopilot, no pre-arm checks: ready at once
        return dataclasses.replace(self.world.telemetry(), prearm_ok=True)


class _StandInAutopilot(InProcessAutopilot):
    def send(self, step: StepResult) -> None:
        if step.setpoint is not None:
            self.send_setpoint(step.setpoint)

    def start_airborne(self) -> None:
        self.vehicle.start_in_flight()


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
    A scenario the bench cannot fly is a :class:`ConfigError` naming the key.
    """
    from landerd.controller.nmpc import make_nmpc  # heavy (CasADi); not needed to import us
    from landerd.pilot import Pilot

    config = config if config is not None else Config()
    seed = scenario.seed if seed is None else seed
    world_scenario = scenario if plant == "truth" else scenario.without_disturbances()
    plant_model = make_model(config.vehicle, config.controller) if plant == "nominal" else None
    world = World(world_scenario, seed=seed, vehicle=config.vehicle, model=plant_model)
    airborne = world.contact == "air"
    if airborne:
        _check_airborne_start(world)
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
        outcome="",
        fpe=None,
        min_clearance=None,
        collided=False,
        touchdown_speed=None,
    )
    if airborne:
        autopilot.start_airborne()  # found flying: its scenario clock runs from power-on
    else:
        world.hold_scenario_clock()  # until the autopilot says ready to arm
    latest: dict[str, Pose] = {}
    velocity: np.ndarray | None = None  # the estimate's, forwarded with the pose as the daemon does
    armed_asked = airborne
    adopted = not airborne
    last_phase = ""
    decided_at: float | None = None
    hold_since: float | None = None
    failsafe_seen = False
    op = scenario.operator

    while True:
        now = world.t
        t0 = world.clock_start
        if t0 is not None and now - t0 >= scenario.time_limit - 1e-9:
            break
        for sample in world.mocap():
            latest[sample.object] = sample.pose
        tel = autopilot.telemetry()
        if t0 is None:
            # the operator waits until the autopilot says "ready to arm", as a person would;
            # the scenario's clock (platform, dropouts, operator's times) starts then
            if tel.prearm_ok is True:
                world.start_scenario_clock()
                t0 = now
                result.ready_t = now
            elif now >= BOOT_LIMIT:
                result.outcome = f"not ready to arm: {tel.prearm_reason or 'no reason given'}"
                break
        st = None if t0 is None else now - t0
        if st is not None and last_phase == "":
            last_phase = pilot.phase
            result.phases.append((st, last_phase))
        if (
            st is not None
            and not armed_asked
            and st >= op.arm - 1e-9
            and tel.prearm_ok is not False
        ):
            armed_asked, _ = pilot.command(now, Command.ARM)
        if (
            st is not None
            and armed_asked
            and result.land_command_t is None
            and st >= op.land - 1e-9
            and pilot.command(now, Command.LAND)[0]
        ):
            result.land_command_t = st
            hold_since = None  # HOLD before the first 'land' is not a wait after an abort
        # after an abort the operator waits in HOLD a little, then asks again (a few times)
        hold_since = hold_since if last_phase == "HOLD" else None
        if last_phase == "HOLD" and hold_since is None:
            hold_since = now
        if (
            result.land_command_t is not None
            and hold_since is not None
            and result.land_retries < op.land_retries
            and now - hold_since >= op.retry_after - 1e-9
            and pilot.command(now, Command.LAND)[0]
        ):
            result.land_retries += 1
            hold_since = None
        obs = Observations(
            drone=latest.get("drone"),
            platform=latest.get("platform"),
            obstacles=world.obstacles,
            telemetry=tel,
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
        if not adopted:
            adopted = pilot.adopt_airborne(now)[0]
            if not adopted and now > AIRBORNE_ADOPT_LIMIT:
                raise ConfigError(None, "drone.start", "the airborne vehicle was not adopted")
        if st is not None and step.phase != last_phase:
            result.phases.append((st, step.phase))
            if _is_failsafe(step.phase):
                result.failsafes += 1
            failsafe_seen = failsafe_seen or step.phase == "FAILSAFE"
            last_phase = step.phase
        if on_step is not None:
            on_step(world, step)

        if step.estimate is not None:
            velocity = step.estimate[3:6]
        _advance(autopilot, world, latest, velocity, delay)  # the solve and the link
        mode_before = autopilot.telemetry().mode
        for action in step.actions:
            answer = autopilot.carry_out(action)
            if action is Action.ARM and answer is not None:
                result.arm_attempts += 1
                transient = _StandInAutopilot.transient(answer)
                pilot.arm_result(world.t, answer.ok, answer.texts, transient)
            if _hands_over(action, mode_before) and not _is_failsafe(step.phase):
                result.failsafes += 1  # a hand-over the phase name did not already count
                failsafe_seen = failsafe_seen or action is Action.SET_MODE_LAND
        autopilot.send(step)
        _advance(autopilot, world, latest, velocity, tick - delay)

        if decided_at is None and _decided(world, pilot):
            decided_at = world.t
        if decided_at is not None and _over(world, pilot, world.t - decided_at):
            break

    t0 = world.clock_start if world.clock_start is not None else world.t
    result.final_phase = pilot.phase
    result.guard_brakes = pilot.counts["guard_brake"]
    if not result.outcome:
        result.outcome = judge(world, pilot.phase, pilot.phase_reason, failsafe_seen)
    landed_at = world.landed_at
    result.end_t = (landed_at if result.landed and landed_at is not None else world.t) - t0
    result.touchdowns = [dataclasses.replace(td, t=td.t - t0) for td in world.touchdowns]
    result.fpe = world.fpe
    result.min_clearance = world.min_clearance
    result.collided = world.collided
    result.collided_with = world.collided_with
    result.touchdown_speed = world.touchdown_speed
    return result


AIRBORNE_ADOPT_LIMIT = 2.0  # s for the mission to see the airborne vehicle flying in GUIDED


def _decided(world: World, pilot: Any) -> bool:
    """The run is over: a collision, a final ARM refusal, or the vehicle down with its
    motors off after flying (on the deck or beside it)."""
    if world.collided:
        return True
    if pilot.phase == "IDLE" and pilot.phase_reason.startswith("arm refused"):
        return True
    return world.has_flown and not world.armed and world.contact != "air"


def _over(world: World, pilot: Any, since_decided: float) -> bool:
    """Stop once the drone has settled and the mission has had its say (it sees the disarm in
    the next 1 Hz HEARTBEAT), or MISSION_SETTLE after the outcome was decided."""
    if since_decided < SETTLE_AFTER_END - 1e-9:
        return False
    return world.collided or pilot.phase in ("LANDED", "IDLE") or since_decided >= MISSION_SETTLE


def _check_airborne_start(world: World) -> None:
    """An airborne start the bench can fly: clear of every obstacle."""
    x = world.truth
    for i, obs in enumerate(world.obstacles):
        d = float(np.hypot(x[0] - obs.position[0], x[1] - obs.position[1])) - obs.radius
        if (
            d < world.vehicle.radius
            and x[2] - world.vehicle.gear_height <= world.scenario.obstacles[i].height
        ):
            raise ConfigError(None, "drone.start", f"an airborne start inside obstacles[{i}]")


def _advance(
    autopilot: _NominalPlant | _StandInAutopilot,
    world: World,
    latest: dict[str, Pose],
    velocity: np.ndarray | None,
    duration: float,
) -> None:
    """Step the vehicle, forwarding each new drone pose (at most every POSE_FORWARD_STEP), as
    the daemon forwards what VICON delivers: in a dropout nothing goes to the autopilot."""
    remaining = duration
    while remaining > 1e-9:
        h = min(POSE_FORWARD_STEP, remaining)
        autopilot.advance(h)
        remaining -= h
        for sample in world.mocap():
            latest[sample.object] = sample.pose
        drone = latest.get("drone")
        if drone is not None and drone.t > latest.get("forwarded", _NEVER).t:
            autopilot.forward_pose(drone, velocity)
            latest["forwarded"] = drone


_NEVER = Pose(t=-math.inf, position=np.zeros(3), euler=np.zeros(3))


def _hands_over(action: Action, mode: str) -> bool:
    """Did this action hand the vehicle to one of ArduPilot's own modes?"""
    wanted = {Action.SET_MODE_LAND: "LAND", Action.SET_MODE_HOLD: "BRAKE"}.get(action)
    return wanted is not None and mode != wanted


def _is_failsafe(phase: str) -> bool:
    p = phase.lower()
    return "failsafe" in p or "abort" in p
