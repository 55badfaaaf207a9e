"""The one control step: observations in, the NMPC's problem out, its answer in, setpoint out.

    problem = pilot.prepare(now, obs)       # estimators, mission, references
    solution = nmpc.solve(problem)          # in process (bench) or in a worker (daemon)
    step = pilot.finish(now, solution)      # setpoint, actions, events; the fallback decides
                                            # when solution is None (failed, late, no problem)

The bench calls it on a simulated clock, the daemon on the wall clock; there is no second copy.
Nothing here raises on bad input: a rejected pose, a failed solve or an internal error is a
counted :class:`Event` and a defined behaviour (shifted plan, then the hover controller).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from landerd.config import Config
from landerd.controller.fallback import hover_command, shifted_solution
from landerd.controller.guard import StopGuard
from landerd.controller.model import make_model
from landerd.controller.setpoint import setpoint_from_command, setpoint_from_solution
from landerd.estimator.drone import DroneEstimator
from landerd.estimator.platform import PlatformTracker
from landerd.mission.excitation import excitation
from landerd.mission.machine import FLYING, Mission, MissionInput, Phase
from landerd.mission.reference import phase_reference, route_discs
from landerd.mission.route import point_along, route
from landerd.types import (
    NX,
    Action,
    Command,
    ControlProblem,
    Event,
    Observations,
    Setpoint,
    Solution,
    StageWeights,
    StepResult,
    Telemetry,
)


@dataclass
class _Tick:
    """What prepare() left for finish()."""

    t: float = -math.inf
    x: np.ndarray | None = None
    problem: ControlProblem | None = None
    platform_position: np.ndarray | None = None
    platform_velocity: np.ndarray | None = None
    surface_z: float = 0.0
    obstacles: np.ndarray | None = None  # the OCP's rows (x, y, r) near the drone
    events: list[Event] = field(default_factory=list)


class Pilot:
    """Estimator + platform tracker + mission + fallback, one step at a time."""

    def __init__(self, config: Config, hover_throttle: float | None = None) -> None:
        self.config = config
        self.model = make_model(config.vehicle, config.controller)
        self.hover_throttle = (
            hover_throttle if hover_throttle is not None else config.vehicle.hover_throttle
        )
        self.estimator = DroneEstimator(config.estimator, drag=config.vehicle.drag)
        self.tracker = PlatformTracker(config.estimator)
        self.mission = Mission(config.mission, config.vehicle)
        self.solver_failures = 0  # in a row
        self.guard = StopGuard(
            config.vehicle, config.controller, config.mission, config.daemon.rate_hz
        )
        self.counts: dict[str, int] = {
            "solver_failure": 0,
            "pilot_error": 0,
            "fallback": 0,
            "guard_brake": 0,
        }
        self._plan: Solution | None = None
        self._plan_t = -math.inf
        self._telemetry: Telemetry | None = None
        self._last_drone_t = -math.inf
        self._last_platform_t = -math.inf
        self._pending_events: list[Event] = []
        self._pending_actions: list[Action] = []
        self._tick = _Tick()
        n = config.controller.horizon_steps
        self._stage_times = config.controller.dt * np.arange(n + 1)

    # ------------------------------------------------------------- interface

    @property
    def phase(self) -> str:
        return self.mission.phase.value

    @property
    def phase_reason(self) -> str:
        return self.mission.phase_reason

    @property
    def telemetry(self) -> Telemetry | None:
        """The autopilot's telemetry as of the last tick (what the mission decides on)."""
        return self._telemetry

    def health(self, now: float) -> dict[str, float | int | str]:
        """Estimator and tracker health for status and the recorder (plain numbers)."""
        est = self.estimator.health
        out: dict[str, float | int | str] = {
            "phase": self.phase,
            "pose_age": self.estimator.age(now),
            "pose_innovation": est.innovation,
            "pose_nis": est.nis,
            "poses_accepted": est.accepted,
            "platform_age": self.tracker.age(now),
            "platform_innovation": self.tracker.innovation,
            "thrust_scale": self.estimator.thrust_scale,
            "solver_failures_in_a_row": self.solver_failures,
        }
        out.update({f"pose_{k}": v for k, v in est.counts.items()})
        out.update({f"platform_{k}": v for k, v in self.tracker.counts.items()})
        out.update(self.counts)
        return out

    def set_hover_throttle(self, value: float) -> None:
        """MOT_THST_HOVER as read from the autopilot (ignored unless in (0, 1))."""
        if isinstance(value, (int, float)) and 0.0 < value < 1.0 and math.isfinite(value):
            self.hover_throttle = float(value)
        else:
            self._pending_events.append(
                Event(self._tick.t, "bad_parameter", f"MOT_THST_HOVER {value!r} ignored")
            )

    def command(self, now: float, command: Command) -> tuple[bool, str]:
        """An operator command: accepted?, and why (or why not)."""
        try:
            ok, reason = self.mission.command(command, self._mission_input(now))
        except Exception as exc:  # never out of the loop
            self.counts["pilot_error"] += 1
            self._pending_events.append(Event(now, "pilot_error", f"command: {exc!r}"))
            return False, f"internal error: {exc}"
        self._collect()
        return ok, reason

    def adopt_airborne(self, now: float) -> tuple[bool, str]:
        """The simulator's airborne start (see ``Mission.adopt_airborne``): after a
        :meth:`prepare` has fused a pose and telemetry of the vehicle flying."""
        try:
            ok, reason = self.mission.adopt_airborne(self._mission_input(now))
        except Exception as exc:  # never out of the loop
            self.counts["pilot_error"] += 1
            self._pending_events.append(Event(now, "pilot_error", f"adopt_airborne: {exc!r}"))
            return False, f"internal error: {exc}"
        self._collect()
        return ok, reason

    def arm_result(
        self, now: float, ok: bool, texts: tuple[str, ...] = (), transient: bool = True
    ) -> None:
        """The autopilot's answer to an ARM action (see ``Mission.arm_result``)."""
        try:
            self.mission.arm_result(now, ok, texts, transient)
        except Exception as exc:  # never out of the loop
            self.counts["pilot_error"] += 1
            self._pending_events.append(Event(now, "pilot_error", f"arm_result: {exc!r}"))
        self._collect()

    def prepare(self, now: float, obs: Observations) -> ControlProblem | None:
        """Fuse the observations, move the mission, build the NMPC problem (None: no solve)."""
        self._tick = _Tick(t=now)
        try:
            self._ingest(now, obs)
            inp = self._mission_input(now)
            self.mission.update(inp)
            self._collect()
            self._tick.x = inp.drone
            self._tick.platform_position = inp.platform
            self._tick.platform_velocity = inp.platform_velocity
            if inp.drone is not None:
                self._tick.surface_z = self._surface_below(inp.drone, inp.platform)
                self._tick.obstacles = self._obstacles(inp.drone, obs)
            if self.mission.phase in FLYING and self._pose_fresh(inp):
                # the plan starts when its first setpoint will act: predict x0 over the delay
                t0 = now + self.config.estimator.control_delay
                x0 = self.estimator.state_at(t0) if t0 > now else inp.drone
                self._tick.problem = self._problem(t0, x0)
        except Exception as exc:  # never out of the loop: no problem, the fallback flies
            self.counts["pilot_error"] += 1
            self._tick.events.append(Event(now, "pilot_error", f"prepare: {exc!r}"))
            self._tick.problem = None
        return self._tick.problem

    def finish(self, now: float, solution: Solution | None) -> StepResult:
        """The setpoint and actions of this tick."""
        tick = self._tick
        fallback = ""
        used: Solution | None = None
        setpoint: Setpoint | None = None
        try:
            phase = self.mission.phase
            if tick.problem is not None:
                if solution is not None and solution.usable and _finite(solution):
                    self.solver_failures = 0
                    self._plan, self._plan_t = solution, tick.problem.t
                    used = solution
                    setpoint = setpoint_from_solution(
                        solution, self.model, self.hover_throttle, now
                    )
                else:
                    self.solver_failures += 1
                    self.counts["solver_failure"] += 1
                    status = solution.status.value if solution is not None else "no answer"
                    tick.events.append(
                        Event(
                            now,
                            "solver_failure",
                            f"solve failed ({status}), {self.solver_failures} in a row",
                            {"status": status, "in_a_row": self.solver_failures},
                        )
                    )
            if setpoint is not None and phase is Phase.IDENTIFY:
                setpoint = self._excited(setpoint, now)  # only on a fresh plan, never a fallback
            if setpoint is None and phase in FLYING:
                setpoint, fallback = self._fallback(now)
                self.counts["fallback"] += 1
            elif phase is Phase.TOUCHDOWN:
                setpoint = self._setpoint(np.zeros(3), 0.0, now)  # motors being cut: no thrust
            braking = self._guard(setpoint, now) if phase in FLYING else None
            if braking is not None:
                setpoint, fallback = braking, "guard"
            self._feed_thrust(setpoint, phase)
        except Exception as exc:
            self.counts["pilot_error"] += 1
            tick.events.append(Event(now, "pilot_error", f"finish: {exc!r}"))
            setpoint, fallback, used = None, "", None
            if self.mission.phase in FLYING:
                try:
                    setpoint, fallback = self._safe_setpoint(now), "hover"
                except Exception as again:  # nothing sane to send: the autopilot's timeout
                    tick.events.append(Event(now, "pilot_error", f"hover: {again!r}"))
        self._collect()
        events = tuple(self._pending_events) + tuple(tick.events)
        actions = tuple(self._pending_actions)
        self._pending_events, self._pending_actions = [], []
        tick.events = []
        problem = tick.problem
        return StepResult(
            t=now,
            phase=self.phase,
            setpoint=setpoint,
            actions=actions,
            events=events,
            estimate=tick.x,
            platform_position=tick.platform_position,
            platform_velocity=tick.platform_velocity,
            platform_prediction=problem.platform if problem is not None else None,
            disturbance=self.estimator.disturbance,
            solution=used,
            fallback=fallback,
        )

    # -------------------------------------------------------------- internals

    def _ingest(self, now: float, obs: Observations) -> None:
        if obs.telemetry is not None:
            self._telemetry = obs.telemetry
            self.estimator.add_telemetry(obs.telemetry)
        # the same newest pose arrives every tick until a new one comes: fuse each once
        if obs.drone is not None and obs.drone.t > self._last_drone_t:
            self._last_drone_t = obs.drone.t
            ev = self.estimator.add_pose(obs.drone, now)
            if ev is not None:
                self._tick.events.append(ev)
        if obs.platform is not None and obs.platform.t > self._last_platform_t:
            self._last_platform_t = obs.platform.t
            ev = self.tracker.add_pose(obs.platform, now)
            if ev is not None:
                self._tick.events.append(ev)

    def _mission_input(self, now: float) -> MissionInput:
        seen = self.tracker.initialised
        return MissionInput(
            t=now,
            drone=self.estimator.state_at(now),
            pose_age=self.estimator.age(now),
            platform=self.tracker.position(now) if seen else None,
            platform_velocity=self.tracker.velocity(now) if seen else None,
            platform_age=self.tracker.age(now),
            telemetry=self._telemetry,
            solver_failures=self.solver_failures,
            platform_prediction_error=self.tracker.horizon_error if seen else None,
        )

    def _pose_fresh(self, inp: MissionInput) -> bool:
        return inp.drone is not None and inp.pose_age <= self.config.mission.pose_coast_age

    def _problem(self, now: float, x: np.ndarray) -> ControlProblem:
        cfg = self.config
        times = now + self._stage_times
        platform_ok = self.tracker.initialised and (
            self.tracker.age(now) <= cfg.mission.platform_lost_age
        )
        pred = self.tracker.predict(times) if platform_ok else None
        vel = self.tracker.velocity(now) if platform_ok else None
        obstacles = self._tick.obstacles  # this tick's, picked once in prepare()
        assert obstacles is not None  # a problem is only posed on a fresh own pose
        ref = phase_reference(
            self.mission,
            x,
            times,
            pred,
            vel,
            cfg.controller,
            obstacles,
            disturbance=self.estimator.disturbance,
        )
        k = cfg.controller
        weights = StageWeights(
            q=np.asarray(k.q, dtype=float),
            r=np.asarray(k.input_weights, dtype=float),
            q_terminal=np.asarray(k.q_terminal, dtype=float),
            lambdas=ref.lambdas,
        )
        return ControlProblem(
            t=now,
            x0=x,
            x_ref=ref.x_ref,
            platform=ref.platform,
            obstacles=obstacles,
            weights=weights,
            surface_z=ref.surface_z,
            floor_z=ref.floor_z,
            disturbance=self.estimator.disturbance,
            thrust_scale=self.estimator.thrust_scale,
        )

    def _obstacles(self, x: np.ndarray, obs: Observations) -> np.ndarray:
        """The nearest ``max_obstacles`` cylinders; unused rows r <= 0 (the OCP's convention)."""
        m = self.config.controller.max_obstacles
        out = np.tile([0.0, 0.0, -1.0], (m, 1))
        rows = []
        for o in obs.obstacles:
            p = np.asarray(o.position, dtype=float)
            if p.shape == (2,) and np.all(np.isfinite(p)) and math.isfinite(o.radius):
                rows.append((float(np.linalg.norm(p - x[0:2])), p[0], p[1], float(o.radius)))
        rows.sort()
        for i, (_, ox, oy, r) in enumerate(rows[:m]):
            out[i] = (ox, oy, r)
        return out

    def _guard(self, setpoint: Setpoint | None, now: float) -> Setpoint | None:
        """The stop guard's braking setpoint (controller/guard.py) when ``setpoint`` would not
        stop clear of a pole, else None. A drone without a fresh pose is not guarded: the
        hover law only levels it."""
        x = self._tick.x
        stale = self.estimator.age(now) > self.config.mission.pose_failsafe_age
        if setpoint is None or x is None or stale:
            self.guard.reset()
            return None
        engaged = self.guard.brake_point is not None
        brake = self.guard.check(
            x,
            setpoint.body_rates,
            setpoint.thrust_n,
            self._tick.obstacles,
            self.estimator.disturbance,
            self.estimator.thrust_scale,
            self._tick.surface_z,
            self.mission.yaw_ref,
        )
        if brake is None:
            return None
        self.counts["guard_brake"] += 1
        if not engaged:
            clear = float(self.guard.last_clearance)
            self._tick.events.append(
                Event(
                    now,
                    "guard_brake",
                    f"braking: the command would not stop clear of a pole ({clear:+.2f} m)",
                    {"clearance_m": clear},
                )
            )
        return self._setpoint(*brake, now)

    def _fallback(self, now: float) -> tuple[Setpoint, str]:
        """The previous plan shifted to now while it is young enough, else the hover law."""
        cfg = self.config
        age = now - self._plan_t
        if self._plan is not None and age <= cfg.mission.shifted_plan_max_age:
            k = round(age / cfg.controller.dt)
            shifted = shifted_solution(self._plan, k)
            if shifted is not None:
                return setpoint_from_solution(shifted, self.model, self.hover_throttle, now), (
                    "shifted_plan"
                )
        return self._safe_setpoint(now), "hover"

    def _safe_setpoint(self, now: float) -> Setpoint:
        """The hover controller: hold the mission's point, or only level when the pose is stale."""
        x = self.estimator.state_at(now)
        fresh = x is not None and self.estimator.age(now) <= self.config.mission.pose_failsafe_age
        if x is None:
            x = np.zeros(NX)
        tel = self._telemetry
        if tel is not None and tel.euler is not None and np.all(np.isfinite(tel.euler)):
            x = x.copy()
            x[6:9] = tel.euler  # the autopilot's attitude is the freshest there is
        target = self.mission.hold_point if fresh else None
        if self.mission.phase in (Phase.APPROACH, Phase.TRACK, Phase.DESCEND) and fresh:
            target = x[0:3].copy()  # brake where we are until the mission aborts
        elif target is not None:
            target = self._around_poles(x, target)
        rates, thrust = hover_command(
            x,
            target,
            self.mission.yaw_ref,
            self.config.vehicle,
            self.config.mission,
            self.estimator.disturbance,
            self.estimator.thrust_scale,
        )
        return self._setpoint(rates, thrust, now)

    def _around_poles(self, x: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Where the hover law aims on its way to ``target``: a point along the route around
        the poles (it has no barrier of its own), ``target`` itself when the way is clear.

        The point leads by the distance at which the law's speed cap just saturates, so it
        flies the route at fallback_speed_max instead of slowing into every corner."""
        cfg = self.config
        discs = route_discs(self._tick.obstacles, cfg.controller, cfg.mission)
        if discs is None:
            return target
        path = route(x[0:2], target[0:2], discs)
        if len(path) <= 2:
            return target
        m = cfg.mission
        lead = m.fallback_speed_max * m.fallback_kd / m.fallback_kp
        points, _ = point_along(path, np.array([lead]))
        return np.array([points[0][0], points[0][1], target[2]])

    def _excited(self, setpoint: Setpoint, now: float) -> Setpoint:
        """The hold setpoint plus the IDENTIFY doublets (landerd/mission/excitation.py)."""
        since = now - self.mission.phase_since
        rates, thrust = excitation(self.config.mission, since)
        return self._setpoint(
            setpoint.body_rates + rates,
            setpoint.thrust_n + thrust * self.model.hover_thrust,
            now,
        )

    def _setpoint(self, rates: np.ndarray, thrust: float, now: float) -> Setpoint:
        """Rates + thrust through the one conversion (setpoint_from_command)."""
        return setpoint_from_command(rates, thrust, self.model, self.hover_throttle, now)

    def _feed_thrust(self, setpoint: Setpoint | None, phase: Phase) -> None:
        """Tell the estimator what thrust acts until the next tick, and whether to learn."""
        x = self._tick.x
        if setpoint is None or x is None or phase not in FLYING:
            self.estimator.set_thrust(None, airborne=False, at=self._tick.t)
            return
        height = x[2] - self._tick.surface_z
        ratio = float(self.model.ground_effect_ratio(height, xp=math))
        specific = setpoint.thrust_n * ratio / self.config.vehicle.mass
        feet = height - self.config.vehicle.gear_height
        self.estimator.set_thrust(
            specific,
            airborne=feet > self.config.estimator.learn_min_height,
            at=self._tick.t + self.config.estimator.control_delay,
        )

    def _surface_below(self, x: np.ndarray, platform: np.ndarray | None) -> float:
        c = self.config.mission
        if platform is not None and np.linalg.norm(x[0:2] - platform[0:2]) < c.deck_radius:
            return float(platform[2])
        return c.ground_z

    def _collect(self) -> None:
        events, actions = self.mission.drain()
        self._pending_events += events
        self._pending_actions += actions


def _finite(solution: Solution) -> bool:
    return bool(np.all(np.isfinite(solution.u0)) and np.all(np.isfinite(solution.x_pred)))
