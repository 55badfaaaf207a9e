"""The simulated world: truth physics of the drone, the platform, the obstacles and the mocap.

The drone is the simulated airframe (``sim/airframe.py``), its own physics and not the
controller's model: the truth vehicle (the controller's vehicle with the scenario's mass and
inertia scales), per-rotor ground effect by another law over the ground or the deck below each
rotor, rotor drag, unequal motors and the scenario's thrust scale. The world adds linear drag
relative to the wind (mean + Ornstein-Uhlenbeck gusts), first-order rotor lag, an
ArduPilot-like inner body-rate loop, ground and deck contact, obstacles and a motion-capture
system with rate, latency, noise and dropouts. A nominal plant (``model=``, the benches'
``--plant nominal``) integrates the controller's own model instead.

Integration: RK4 at ``truth.physics_rate`` (>= 200 Hz), inputs and rotor thrusts held over a
substep, drag and surface re-evaluated at every RK4 stage. The inner rate loop runs at the same
rate, as ArduPilot's fast loop does.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from landerd.config import VehicleConfig
from landerd.controller.model import QuadModel, model_params
from landerd.sim.airframe import Airframe, AirframeTruth, Deck
from landerd.sim.scenario import Scenario, deck_contains
from landerd.types import (
    GRAVITY,
    NU,
    NX,
    LandedState,
    ObstacleObs,
    Pose,
    Telemetry,
    rotation_matrix,
    wrap_angle,
)

_LIFTOFF_HEIGHT = 0.05  # m of feet clearance before a ground touch counts as a miss
_DECK_SIDE = 0.02  # m, feet this far below the deck top when crossing its edge hit its side
_SPEED_TAU = 2.0  # s, correlation time of a random platform's speed wander
_CART_TAU = 0.5  # s, how fast a pushed platform's speed follows the push


@dataclass(frozen=True, slots=True)
class MocapSample:
    """One mocap frame of one object: ``pose.t`` is the capture time."""

    object: str  # "drone" | "platform"
    pose: Pose
    delivered: float  # s, when the sample reaches the receiver (capture + latency)


@dataclass(frozen=True, slots=True)
class Touchdown:
    """One contact after flight: where, how far from the deck centre, how fast."""

    t: float  # s, world time
    where: str  # "deck" (on top, inside the footprint) | "deck_edge" (into its side) | "ground"
    fpe: float  # m, horizontal drone-to-deck-centre distance
    speed: float  # m/s down, relative to the surface touched


@dataclass(frozen=True, slots=True)
class PlatformTruth:
    position: np.ndarray  # (3,) deck top centre, m
    velocity: np.ndarray  # (3,) m/s


@dataclass(frozen=True, slots=True)
class Imu:
    specific_force: np.ndarray  # (3,) body FLU, m/s^2 (at rest: [0, 0, +g])
    gyro: np.ndarray  # (3,) body FLU, rad/s


class _PlatformPath:
    """Deck-top centre position and velocity over time for every motion type."""

    def __init__(self, scenario: Scenario, rng: np.random.Generator) -> None:
        self.motion = scenario.platform.motion
        self.height = scenario.platform.deck.height
        self._rng = rng
        m = self.motion
        self._xy = np.array(m.start, dtype=float)
        self._heading = math.atan2(m.velocity[1], m.velocity[0]) if any(m.velocity) else 0.0
        self._speed = m.speed
        self._speed_target = m.speed
        self._turn_rate = 0.0
        if m.type == "waypoints":
            pts = np.array(m.points, dtype=float)
            seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            self._pts, self._cum = pts, np.concatenate(([0.0], np.cumsum(seg)))
            self._xy = pts[0].copy()
        self._vxy = np.zeros(2)
        self._t = 0.0
        self._evaluate(0.0)

    def advance(self, h: float) -> None:
        """Move on by ``h`` seconds (the random walk integrates; the rest is closed form)."""
        self._t += h
        m = self.motion
        if m.type == "static":
            return  # where _evaluate(0) put it, for good
        if m.type == "random" and self._t > m.start_time:
            # A pushed cart has inertia: its turn rate and its speed wander smoothly
            # (Ornstein-Uhlenbeck), so velocity and acceleration stay continuous.
            rng = self._rng
            a = h / m.turn_tau
            self._turn_rate += -a * self._turn_rate + m.turn_std * math.sqrt(2 * a) * (
                rng.standard_normal()
            )
            self._heading += self._turn_rate * h
            if m.speed_std > 0:
                b = h / _SPEED_TAU
                self._speed_target += (m.speed - self._speed_target) * b + m.speed_std * math.sqrt(
                    2 * b
                ) * rng.standard_normal()
            self._speed += (max(0.0, self._speed_target) - self._speed) * h / _CART_TAU
            self._vxy = self._speed * np.array([math.cos(self._heading), math.sin(self._heading)])
            self._xy = self._xy + self._vxy * h
        else:
            self._evaluate(self._t)

    def _evaluate(self, t: float) -> None:
        m = self.motion
        tau = max(0.0, t - m.start_time)
        moving = t > m.start_time
        if m.type == "static" or m.type == "random":
            if m.type == "static":
                self._xy, self._vxy = np.array(m.start, dtype=float), np.zeros(2)
        elif m.type == "line":  # start + v tau, on floats
            (sx, sy), (vx, vy) = m.start, m.velocity
            self._xy = np.array([sx + vx * tau, sy + vy * tau])
            self._vxy = np.array([float(vx), float(vy)]) if moving else np.zeros(2)
        elif m.type == "circle":  # centre + r [cos a, sin a], on floats
            w = m.speed / m.radius
            a = m.phase + w * tau
            (cx, cy), r = m.center, m.radius
            self._xy = np.array([cx + r * math.cos(a), cy + r * math.sin(a)])
            self._vxy = (
                np.array([m.speed * -math.sin(a), m.speed * math.cos(a)]) if moving else np.zeros(2)
            )
        elif m.type == "waypoints":
            s = min(m.speed * tau, self._cum[-1])
            i = int(np.clip(np.searchsorted(self._cum, s, side="right") - 1, 0, len(self._pts) - 2))
            seg = self._pts[i + 1] - self._pts[i]
            length = float(np.linalg.norm(seg))
            direction = seg / length if length > 0 else np.zeros(2)
            self._xy = self._pts[i] + direction * (s - self._cum[i])
            arrived = s >= self._cum[-1]
            self._vxy = direction * m.speed if moving and not arrived else np.zeros(2)

    @property
    def position(self) -> np.ndarray:
        return np.array([self._xy[0], self._xy[1], self.height])

    @property
    def velocity(self) -> np.ndarray:
        return np.array([self._vxy[0], self._vxy[1], 0.0])


class World:
    """Truth physics. Time advances only through :meth:`step` (simulated time)."""

    def __init__(
        self,
        scenario: Scenario,
        seed: int | None = None,
        vehicle: VehicleConfig | None = None,
        model: Any = None,
    ) -> None:
        """``model``: dynamics to integrate instead of the truth's rigid body, driven by
        :meth:`command_inputs` (the nominal plant: the controller's own model)."""
        self.scenario = scenario
        self.seed = scenario.seed if seed is None else seed
        self.vehicle = vehicle if vehicle is not None else VehicleConfig()  # controller's
        tr = scenario.truth
        self.truth_vehicle = dataclasses.replace(
            self.vehicle,
            mass=self.vehicle.mass * tr.mass_scale,
            inertia=tuple(i * tr.inertia_scale for i in self.vehicle.inertia),
        )
        # the rate loop's mixer, and the dynamics of a nominal plant (``model`` given)
        self.model = QuadModel(self.truth_vehicle) if model is None else model
        self.airframe = (
            Airframe(
                self.truth_vehicle,
                AirframeTruth(
                    thrust_scale=tr.thrust_scale,
                    motor_scales=tuple(tr.motor_scales),  # type: ignore[arg-type]
                    rotor_drag=tr.rotor_drag,
                    ground_effect_body=tr.ground_effect_body,
                ),
            )
            if model is None
            else None
        )
        # independent streams, so that e.g. more mocap noise leaves the gusts as they were
        # (a fifth stream leaves the first four as they were: spawn's children are by index)
        streams = np.random.SeedSequence(self.seed).spawn(5)
        self._rng_mocap, self._rng_wind, self._rng_platform, self._rng_gyro, self._rng_accel = (
            np.random.default_rng(s) for s in streams
        )
        self._h = 1.0 / tr.physics_rate
        self._accel_alpha = self._alpha(self._h)  # the accelerometer's low-pass per substep
        self._drag = np.array(tr.drag, dtype=float)
        self._rate_kp = np.array(tr.rate_gains)
        self._inertia = np.array(self.vehicle.inertia)
        self._wind_mean = np.array(scenario.wind.mean, dtype=float)
        self._gust = np.zeros(3)
        self._platform = _PlatformPath(scenario, self._rng_platform)
        self.obstacles = tuple(
            ObstacleObs(position=np.array(o.position, dtype=float), radius=o.radius)
            for o in scenario.obstacles
        )

        self.t = 0.0
        # world time at which the scenario's own clock (platform path, mocap dropouts) started;
        # None: held, while an operator waits for the autopilot to be ready
        self.clock_start: float | None = 0.0
        self._x = np.zeros(NX)
        start = np.array(scenario.drone.start, dtype=float)
        self._x[0:3] = start
        self._x[8] = scenario.drone.yaw
        self._u = np.zeros(NU)  # rotor thrusts now (after the lag), N
        self._u_demand = np.zeros(NU)
        self._accel = np.zeros(3)  # world acceleration of the last substep (for the IMU)
        self._accel_filtered = [0.0, 0.0, 0.0]  # the same through the accelerometer's low-pass
        self.armed = False
        self._mode = "rates"  # "rates" | "motors" | "thrusts" | "inputs"
        self._rate_target = np.zeros(3)
        self._throttle = 0.0
        self._rate_int = np.zeros(3)
        self._gyro_filtered = np.zeros(3)  # what the rate loop sees

        # contact and outcome
        self.contact = "air"  # "air" | "ground" | "deck"
        self._deck_offset = np.zeros(2)
        self._has_flown = False
        self.touchdowns: list[Touchdown] = []  # every contact after flight, in order
        self.collided = False
        self.collided_at: float | None = None
        self.collided_with = ""  # "obstacle" | "deck" (flew into its side)
        self.min_clearance: float | None = None  # m, closest approach to an obstacle surface
        self._settle_on_surface()

        # mocap
        self._next_capture = 0  # frame index; frames at k / rate
        self._pending: deque[MocapSample] = deque()
        self._latest: dict[str, MocapSample] = {}

    # --------------------------------------------------------------------- inspection

    @property
    def truth(self) -> np.ndarray:
        """The drone's 12-state, world frame (a copy)."""
        return self._x.copy()

    @property
    def platform(self) -> PlatformTruth:
        return PlatformTruth(self._platform.position, self._platform.velocity)

    @property
    def wind(self) -> np.ndarray:
        return self._wind_mean + self._gust

    @property
    def rotor_thrusts(self) -> np.ndarray:
        """Rotor thrust demands after the motor lag, N (before the truth thrust scale)."""
        return self._u.copy()

    @property
    def hover_throttle(self) -> float:
        """MOT_THST_HOVER the autopilot reports: the scenario's, else the nominal airframe's.

        The nominal value is what the autopilot was tuned for (controller vehicle, thrust as
        thrust), so the truth's mass and thrust errors remain for the estimator to find.
        """
        if self.scenario.truth.hover_throttle is not None:
            return self.scenario.truth.hover_throttle
        return self.vehicle.mass * GRAVITY / (NU * self.vehicle.thrust_max)

    @property
    def last_touchdown(self) -> Touchdown | None:
        return self.touchdowns[-1] if self.touchdowns else None

    def _last_on_deck(self) -> Touchdown | None:
        last = self.last_touchdown
        return last if last is not None and last.where == "deck" else None

    @property
    def landed(self) -> bool:
        """The newest touchdown is on the deck (judged on the last one, not the first)."""
        return self._last_on_deck() is not None

    @property
    def missed(self) -> bool:
        """The newest touchdown is beside the deck."""
        last = self.last_touchdown
        return last is not None and last.where == "ground"

    @property
    def landed_at(self) -> float | None:
        last = self._last_on_deck()
        return None if last is None else last.t

    @property
    def fpe(self) -> float | None:
        """m, FPE of the newest touchdown if it is on the deck."""
        last = self._last_on_deck()
        return None if last is None else last.fpe

    @property
    def touchdown_speed(self) -> float | None:
        """m/s, vertical speed relative to the deck at the newest touchdown on it."""
        last = self._last_on_deck()
        return None if last is None else last.speed

    @property
    def has_flown(self) -> bool:
        return self._has_flown

    @property
    def outcome(self) -> str:
        """ "collided" | "landed" | "missed" | "flying" (first matching; the newest touchdown
        decides between landed and missed)."""
        if self.collided:
            return "collided"
        if self.landed:
            return "landed"
        if self.missed:
            return "missed"
        return "flying"

    def surface_z(self, x: float, y: float) -> float:
        """Height of the surface below (x, y): the deck top over the footprint, else ground."""
        deck = self.scenario.platform.deck
        if deck_contains(deck, self._platform.position[:2], (x, y)):
            return deck.height
        return 0.0

    def imu(self) -> Imu:
        """Specific force and gyro in the body frame (truth, no noise)."""
        r = rotation_matrix(*self._x[6:9])
        f = r.T @ (self._accel + np.array([0.0, 0.0, GRAVITY]))
        return Imu(specific_force=f, gyro=self._x[9:12].copy())

    def _alpha(self, h: float) -> float:
        """The accelerometer low-pass's gain over h (truth.accel_filter_hz)."""
        return 1.0 - math.exp(-2.0 * math.pi * self.scenario.truth.accel_filter_hz * h)

    def accelerometer(self) -> np.ndarray:
        """The specific force (body FLU, m/s^2) as the autopilot's accelerometer reports it:
        low-passed at ``truth.accel_filter_hz``, with ``truth.accel_bias`` and white noise of
        ``truth.accel_std`` (its own random stream: the other noises stay as they were)."""
        tr = self.scenario.truth
        r = rotation_matrix(*self._x[6:9])
        f = r.T @ (np.array(self._accel_filtered) + np.array([0.0, 0.0, GRAVITY]))
        f = f + np.array(tr.accel_bias, dtype=float)
        if tr.accel_std > 0:
            f = f + self._rng_accel.normal(0.0, tr.accel_std, 3)
        return f

    def telemetry(self, mode: str = "GUIDED") -> Telemetry:
        """What an ArduPilot ATTITUDE / EXTENDED_SYS_STATE would say now (gyro noise added)."""
        std = self.scenario.truth.gyro_std
        rates = self._x[9:12] + (self._rng_gyro.normal(0.0, std, 3) if std > 0 else 0.0)
        on_surface = self.contact != "air"
        return Telemetry(
            t=self.t,
            armed=self.armed,
            mode=mode,
            landed=LandedState.ON_GROUND if on_surface else LandedState.IN_AIR,
            euler=self._x[6:9].copy(),
            body_rates=np.asarray(rates, dtype=float),
            attitude_t=self.t,
            specific_force=self.accelerometer(),
            imu_t=self.t,
        )

    # -------------------------------------------------------------------------- inputs

    @property
    def scenario_t(self) -> float | None:
        """s on the scenario's clock (None while it is held)."""
        return None if self.clock_start is None else self.t - self.clock_start

    def hold_scenario_clock(self) -> None:
        """Stop the scenario's clock before it starts: the platform waits at its start, no
        mocap dropout begins. For an operator whose scenario timings start once the autopilot
        is ready to arm (~23 s after power-on), not at power-on."""
        self.clock_start = None

    def start_scenario_clock(self) -> None:
        """The scenario's t = 0 is now (platform path, ``motion.start_time``, dropouts)."""
        if self.clock_start is None:
            self.clock_start = self.t

    def arm(self) -> None:
        self.armed = True
        self._rate_int[:] = 0.0

    @property
    def ground_rest_z(self) -> float:
        """m, the drone's centre height resting on the ground."""
        return self.vehicle.gear_height

    def start_hovering(self) -> None:
        """Armed, rotors at the truth's hover thrust, throttle to match (an airborne start)."""
        self.armed = True
        tr = self.scenario.truth
        per_rotor = self.truth_vehicle.mass * GRAVITY / (NU * tr.thrust_scale)
        self._u = np.full(NU, per_rotor)
        self._u_demand = self._u.copy()
        self._throttle = per_rotor / self.vehicle.thrust_max
        self._rate_target = np.zeros(3)

    def disarm(self) -> None:
        """Motors off now (also in flight: ArduPilot's forced disarm)."""
        self.armed = False
        self._u_demand[:] = 0.0
        self._throttle = 0.0

    def command_rates(self, body_rates_flu: np.ndarray, throttle: float) -> None:
        """Body-rate setpoint (FLU, rad/s) and throttle in [0, 1] = collective / (4 thrust_max).

        Held until the next command, like ArduPilot holds the last SET_ATTITUDE_TARGET.
        """
        rates = np.asarray(body_rates_flu, dtype=float)
        if (
            rates.shape != (3,)
            or not all(map(math.isfinite, rates.tolist()))
            or not math.isfinite(throttle)
        ):
            return  # a bad setpoint is dropped, the last good one stays
        self._mode = "rates"
        self._rate_target = rates.copy()
        self._throttle = min(max(float(throttle), 0.0), 1.0)

    def command_motors(self, fractions: np.ndarray) -> None:
        """Direct rotor demands in [0, 1] of thrust_max, model rotor order (JSON physics)."""
        f = np.asarray(fractions, dtype=float)
        if f.shape != (NU,) or not np.all(np.isfinite(f)):
            return
        self._mode = "motors"
        self._u_demand = np.clip(f, 0.0, 1.0) * self.vehicle.thrust_max

    def command_thrusts(self, thrusts_n: np.ndarray) -> None:
        """Direct rotor thrust demands in newtons (the nominal plant of the solver bench)."""
        u = np.asarray(thrusts_n, dtype=float)
        if u.shape != (NU,) or not np.all(np.isfinite(u)):
            return
        self._mode = "thrusts"
        self._u_demand = np.clip(u, self.vehicle.thrust_min, self.vehicle.thrust_max)

    def command_inputs(self, u: np.ndarray) -> None:
        """The model's own inputs, unclipped (the nominal plant flying the controller's model)."""
        u = np.asarray(u, dtype=float)
        if u.shape != (NU,) or not np.all(np.isfinite(u)):
            return
        self._mode = "inputs"
        self._u_demand = u.copy()

    # ---------------------------------------------------------------------- simulation

    def step(self, dt: float) -> None:
        """Advance ``dt`` seconds of simulated time in substeps of 1 / physics_rate."""
        target = self.t + dt
        while self.t < target - 1e-9:
            self._substep(min(self._h, target - self.t))

    def mocap(self) -> list[MocapSample]:
        """Samples delivered since the last call (capture time + latency <= now), in order."""
        out = []
        while self._pending and self._pending[0].delivered <= self.t + 1e-9:
            sample = self._pending.popleft()
            self._latest[sample.object] = sample
            out.append(sample)
        return out

    def latest_mocap(self, obj: str) -> MocapSample | None:
        """The newest delivered sample of ``obj``, whether or not :meth:`mocap` returned it."""
        newest = self._latest.get(obj)
        for sample in self._pending:
            if sample.delivered > self.t + 1e-9:
                break
            if sample.object == obj:
                newest = sample
        return newest

    # --------------------------------------------------------------------- internals

    def _substep(self, h: float) -> None:
        self._advance_wind(h)
        self._update_rotors(h)
        v_before = self._x[3:6].copy()
        feet_before = self._x[2] - self.vehicle.gear_height
        if self.contact == "air" or self._lifts_off():
            if self.contact != "air":
                self.contact = "air"
            self._x = self._rk4(self._x, h)  # Euler angles wrapped to [-pi, pi) in there
        if self.clock_start is not None:
            self._platform.advance(h)
        self.t = round(self.t + h, 9)  # no drift of the clock over a long run
        if self.contact != "air":
            self._settle_on_surface()
        else:
            self._check_contact(feet_before)
        self._accel = (self._x[3:6] - v_before) / h
        b = self._accel_alpha if h == self._h else self._alpha(h)
        self._accel_filtered = [
            f + b * (a - f) for f, a in zip(self._accel_filtered, self._accel.tolist(), strict=True)
        ]
        self._check_obstacles()
        self._capture_mocap()

    def _advance_wind(self, h: float) -> None:
        w = self.scenario.wind
        if w.gust_std > 0:
            a = h / w.gust_tau
            c = w.gust_std * math.sqrt(2 * a)
            n = self._rng_wind.standard_normal(3).tolist()
            g = self._gust.tolist()  # floats: the array expression, element for element
            self._gust = np.array([gi + (-a * gi + c * ni) for gi, ni in zip(g, n, strict=True)])

    def _update_rotors(self, h: float) -> None:
        if not self.armed:
            self._u_demand = np.zeros(NU)
        elif self._mode == "rates":
            self._u_demand = self._rate_loop(h)
        tau = self.scenario.truth.motor_tau
        alpha = 1.0 if tau <= 0 else 1.0 - math.exp(-h / tau)
        u, demand = self._u.tolist(), self._u_demand.tolist()  # floats: u + alpha (demand - u)
        self._u = np.array([a + alpha * (d - a) for a, d in zip(u, demand, strict=True)])

    def _rate_loop(self, h: float) -> np.ndarray:
        """ArduPilot-like rate PI: angular acceleration demand -> torque (nominal inertia).

        On Python floats (400 Hz; the array version's expressions element for element, the
        mixer's product without BLAS: the last bits may differ, see test_pinned_flight)."""
        tr = self.scenario.truth
        kp = self._rate_kp.tolist()
        gyro = self._x[9:12].tolist()
        if tr.gyro_filter_hz > 0:
            a = 1.0 - math.exp(-2.0 * math.pi * tr.gyro_filter_hz * h)
            g = self._gyro_filtered.tolist()
            seen = [gi + a * (wi - gi) for gi, wi in zip(g, gyro, strict=True)]
        else:
            seen = gyro
        self._gyro_filtered = np.array(seen)
        # The rate target arrives already shaped (ATC_ACCEL_* limits, attitude-target loop) by
        # the autopilot that commands us: landerd/sim/autopilot_control.py.
        err = [t - g for t, g in zip(self._rate_target.tolist(), seen, strict=True)]
        if self.contact == "air":  # ArduPilot relaxes the integrators while landed
            ki = tr.rate_integral
            acc = self._rate_int.tolist()
            integral = [
                min(max(r + ki * k * e * h, -5.0), 5.0)
                for r, k, e in zip(acc, kp, err, strict=True)
            ]
        else:
            integral = [0.0, 0.0, 0.0]
        self._rate_int = np.array(integral)
        torque = [
            i * (k * e + r)
            for i, k, e, r in zip(self._inertia.tolist(), kp, err, integral, strict=True)
        ]
        collective = self._throttle * NU * self.vehicle.thrust_max
        return np.array(self.model.mix_floats(collective, torque))

    def _params(self, x: np.ndarray) -> np.ndarray:
        a_ext = -self._drag * (x[3:6] - self.wind)
        return model_params(a_ext, self.surface_z(x[0], x[1]), self.scenario.truth.thrust_scale)

    def _stage_params(self) -> Callable[[list[float]], list[float]]:
        """:meth:`_params` on float lists for this substep's RK4 stages (wind, gusts and the
        deck hold still within a substep): the same operations, without an array per stage."""
        nd0, nd1, nd2 = (-self._drag).tolist()
        w0, w1, w2 = self.wind.tolist()
        deck = self.scenario.platform.deck
        centre = self._platform.position[:2].tolist()
        scale = self.scenario.truth.thrust_scale

        def params(x: list[float]) -> list[float]:
            surface = deck.height if deck_contains(deck, centre, (x[0], x[1])) else 0.0
            return [nd0 * (x[3] - w0), nd1 * (x[4] - w1), nd2 * (x[5] - w2), surface, scale]

        return params

    def _deck(self) -> Deck:
        """The deck's footprint and top for this substep (it holds still within one)."""
        deck = self.scenario.platform.deck
        if deck.height <= 0.0:
            return None
        cx, cy = self._platform.position[:2].tolist()
        return (cx, cy, 0.5 * deck.size[0], 0.5 * deck.size[1], deck.height)

    def _derivative(self) -> Callable[[list[float]], list[float]]:
        """xdot(x) for this substep: the truth airframe's, or the nominal plant's model's."""
        u = self._u.tolist()
        if self.airframe is None:
            f, params = self.model.f_floats, self._stage_params()
            return lambda x: f(x, u, params(x))
        airframe, deck = self.airframe, self._deck()
        nd0, nd1, nd2 = (-self._drag).tolist()
        wind = self.wind.tolist()
        w0, w1, w2 = wind

        def xdot(x: list[float]) -> list[float]:
            a_ext = [nd0 * (x[3] - w0), nd1 * (x[4] - w1), nd2 * (x[5] - w2)]
            return airframe.f(x, u, a_ext, wind, deck)

        return xdot

    def _rk4(self, x: np.ndarray, h: float) -> np.ndarray:
        # On Python floats: element for element the array expressions x + 0.5 h k1, ...,
        # x + h/6 (k1 + 2 k2 + 2 k3 + k4), so the result is the same to the last bit, at a
        # fraction of the cost of 12-element arrays (tests/sim/test_pinned_flight.py).
        f = self._derivative()
        x1 = x.tolist()
        c = 0.5 * h
        k1 = f(x1)
        x2 = [a + c * k for a, k in zip(x1, k1, strict=True)]
        k2 = f(x2)
        x3 = [a + c * k for a, k in zip(x1, k2, strict=True)]
        k3 = f(x3)
        x4 = [a + h * k for a, k in zip(x1, k3, strict=True)]
        k4 = f(x4)
        c6 = h / 6.0
        out = [
            a + c6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            for a, b1, b2, b3, b4 in zip(x1, k1, k2, k3, k4, strict=True)
        ]
        # wrap_angle on floats: Python's % is numpy's remainder (floor modulo), bit for bit
        out[6:9] = [(a + math.pi) % (2.0 * math.pi) - math.pi for a in out[6:9]]
        return np.array(out)

    def _vertical_accel(self) -> float:
        """Upward acceleration thrust would give at the current state (resting check)."""
        x = self._x
        if self.airframe is not None:
            return self.airframe.vertical_accel(x.tolist(), self._u.tolist(), self._deck())
        scale = self.scenario.truth.thrust_scale
        ratio = float(self.model.ground_effect_ratio(x[2] - self.surface_z(x[0], x[1]), np))
        thrust = self.model.collective(self._u) * scale * ratio
        return thrust * math.cos(x[6]) * math.cos(x[7]) / self.truth_vehicle.mass - GRAVITY

    def _lifts_off(self) -> bool:
        return self.armed and self._vertical_accel() > 0.0

    def _settle_on_surface(self) -> None:
        """Rest on the ground or ride the deck: level, no rates, moving with the surface."""
        x = self._x
        gear = self.vehicle.gear_height
        if self.contact == "deck":
            pos = self._platform.position
            x[0:2] = pos[:2] + self._deck_offset
            x[2] = pos[2] + gear
            x[3:6] = self._platform.velocity
        else:
            surface = self.surface_z(x[0], x[1])
            if x[2] - gear > surface + 1e-9 and self.contact == "air":
                return  # starts in the air
            self.contact = "ground" if surface == 0.0 else "deck"
            if self.contact == "deck":
                self._deck_offset = x[0:2] - self._platform.position[:2]
                self._settle_on_surface()
                return
            x[2] = surface + gear
            x[3:6] = 0.0
        x[6:8] = 0.0
        x[9:12] = 0.0

    def _check_contact(self, feet_before: float) -> None:
        x = self._x
        gear = self.vehicle.gear_height
        feet = x[2] - gear
        if feet > _LIFTOFF_HEIGHT:
            self._has_flown = True
        surface = self.surface_z(x[0], x[1])
        if feet > surface:
            return
        # flying into the side of the deck, not down onto it, is a crash, not a landing
        into_side = surface > 0.0 and feet_before < surface - _DECK_SIDE
        if into_side and not self.collided:
            self.collided = True
            self.collided_at = self.t
            self.collided_with = "deck"
        deck = self._platform
        if self._has_flown:
            where = "deck_edge" if into_side else ("deck" if surface > 0.0 else "ground")
            fpe = float(np.hypot(x[0] - deck.position[0], x[1] - deck.position[1]))
            speed = float((deck.velocity[2] if surface > 0.0 else 0.0) - x[5])
            self.touchdowns.append(Touchdown(self.t, where, fpe, speed))
        if surface > 0.0:  # deck
            self.contact = "deck"
            self._deck_offset = x[0:2] - deck.position[:2]
        else:
            self.contact = "ground"
        self._settle_on_surface()

    def _check_obstacles(self) -> None:
        if not self.obstacles:
            return
        x = self._x
        feet = x[2] - self.vehicle.gear_height
        for obs, spec in zip(self.obstacles, self.scenario.obstacles, strict=True):
            if feet > spec.height:
                continue
            d = math.hypot(x[0] - obs.position[0], x[1] - obs.position[1]) - obs.radius
            if self.min_clearance is None or d < self.min_clearance:
                self.min_clearance = d
            if d < self.vehicle.radius and not self.collided:
                self.collided = True
                self.collided_at = self.t
                self.collided_with = "obstacle"

    def _capture_mocap(self) -> None:
        mc = self.scenario.mocap
        if self.t + 1e-9 < self._next_capture / mc.rate:
            return
        self._next_capture = math.floor(self.t * mc.rate + 1e-6) + 1  # index of the next frame
        st = self.scenario_t
        for obj in ("drone", "platform"):
            if st is not None and any(
                d.object == obj and d.start <= st < d.end for d in mc.dropouts
            ):
                continue
            if obj == "drone":
                pos, euler = self._x[0:3].copy(), self._x[6:9].copy()
            else:
                pos, euler = self._platform.position, np.zeros(3)
            if mc.position_std > 0:
                pos = pos + self._rng_mocap.normal(0.0, mc.position_std, 3)
            if mc.attitude_std > 0:
                euler = np.asarray(
                    wrap_angle(euler + self._rng_mocap.normal(0.0, mc.attitude_std, 3))
                )
            pose = Pose(t=self.t, position=pos, euler=euler)
            self._pending.append(MocapSample(obj, pose, self.t + mc.latency))


def platform_track(
    scenario: Scenario, seed: int, every: float = 0.1, until: float | None = None
) -> np.ndarray:
    """Deck-top centres ``(n, 3)`` at ``0, every, 2 every ...`` up to ``until`` (default: the
    time limit), on the path :class:`World` ``(scenario, seed)`` moves the platform along (the
    same random stream and substep, for a random push), without flying a drone."""
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(4)[2])
    path = _PlatformPath(scenario, rng)
    # a random push integrates at the world's substep; the other paths are closed forms of t
    h = 1.0 / scenario.truth.physics_rate if scenario.platform.motion.type == "random" else every
    per_sample = max(1, round(every / h))
    out = [path.position]
    end = scenario.time_limit if until is None else min(until, scenario.time_limit)
    for _ in range(int(end / (per_sample * h) + 1e-9)):
        for _ in range(per_sample):
            path.advance(h)
        out.append(path.position)
    return np.array(out)
