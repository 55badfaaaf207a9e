"""The drone's 12-state estimate from mocap poses and autopilot telemetry.

Position: per axis a Kalman filter on ``[p, v, d]`` driven by the model's own acceleration,
``a = R(euler) e_z * T / m - g e_z - k v + d``, where T/m is the specific thrust the pilot last
commanded (ground effect included) and k the model's air drag (``vehicle.drag``). ``d`` is a
random walk: the slowly varying residual between the model and the vehicle (mass, thrust
scale, wind). Handing it back to the NMPC as the model's
external acceleration removes the steady-state offset (offset-free MPC with an input
disturbance). On the ground or before lift-off the residual is the ground's reaction, so the
pilot marks the vehicle not airborne and ``d`` is frozen. With ``disturbance_model:
thrust_scale`` the z residual is a thrust error, so it acts along the thrust and tilts with it
(as the OCP's thrust_scale does): a weak airframe's residual is not learned as a sideways push
that changes with every tilt.

The tilt that turns the thrust is the one measured at each moment: the poses' and the
autopilot's roll and pitch are kept for ``_TILT_KEEP`` s, and a prediction is flown in pieces
between them. A single tilt for a whole gap, the newest, was wrong by the whole of a tilt
change over a 40 ms mocap latency: up to 0.13 m/s of velocity error on a loop that flips its
tilt in 0.1 s, which the NMPC chased into a limit cycle at its rate bounds (envelope run 421:
36 cm off a static deck for 30 s).

Attitude: a constant-rate Kalman filter on the (unwrapped) Euler angles. Body rates come from
the autopilot's gyro when a fresh ATTITUDE message has them, else from that filter.

Latency: pose timestamps are the measurement times (minus ``pose_latency`` if the receiver
stamps arrival); :meth:`state_at` predicts forward to the time asked for.

Gating (:mod:`landerd.estimator.pose_gate`, against the filter's prediction): a pose from the
future, out of order, not finite, or implying a jump no quadrotor can make is rejected and
counted; after ``pose_reset_after`` rejections in a row the filter re-initialises on the new
stream (the old one may have been the wrong one).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

from landerd.config import EstimatorConfig
from landerd.estimator.kalman import ChainKalman
from landerd.estimator.pose_gate import GateLimits, PoseGate
from landerd.types import GRAVITY, NX, Event, Pose, Telemetry, rotation_matrix, wrap_angle

_D = 2  # index of the disturbance in the position chain
_TILT_KEEP = 0.5  # s of measured tilts kept behind the filter's time
# Thrusts and tilts kept at most: while the poses are stale the filter's time stands still and
# every tick adds one of each; unbounded, an orphaned daemon's tick grew with them until its
# loop never yielded (91 % CPU after 53 min, SIGTERM never handled). 256 ticks outlast the
# pose failsafe (1.5 s) at 50 Hz; what is dropped is dead reckoning far past it.
_HISTORY_MAX = 256


def euler_rates_to_body(euler: np.ndarray, euler_dot: np.ndarray) -> np.ndarray:
    """Body rates (FLU) from Euler-angle rates, R = Rz Ry Rx (inverse of the model's W)."""
    roll, pitch = float(euler[0]), float(euler[1])
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    w = np.array([[1.0, 0.0, -sp], [0.0, cr, sr * cp], [0.0, -sr, cr * cp]])
    return w @ euler_dot


def body_rates_to_euler(euler: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """Euler-angle rates from body rates (the model's kinematics)."""
    roll, pitch = float(euler[0]), float(euler[1])
    cr, sr = math.cos(roll), math.sin(roll)
    cp = max(math.cos(pitch), 1e-3)
    tp = math.sin(pitch) / cp
    w = np.array([[1.0, sr * tp, cr * tp], [0.0, cr, -sr], [0.0, sr / cp, cr / cp]])
    return w @ rates


@dataclass
class EstimatorHealth:
    """What the recorder and the mission want to know about the estimate."""

    last_pose_t: float | None = None
    innovation: float = 0.0  # m, norm of the last accepted position innovation
    nis: float = 0.0  # normalised innovation squared of that pose
    accepted: int = 0
    counts: dict[str, int] = field(default_factory=dict)  # the pose gate's, by reason

    def age(self, now: float) -> float:
        return math.inf if self.last_pose_t is None else now - self.last_pose_t


class DroneEstimator:
    """Mocap poses + optional telemetry -> 12-state estimate and disturbance at a requested time."""

    def __init__(self, config: EstimatorConfig, drag: tuple[float, ...] = (0.0, 0.0, 0.0)) -> None:
        self.config = config
        self._drag = np.asarray(drag, dtype=float)  # vehicle.drag: the model's, as the OCP's
        c = config
        self._pos = ChainKalman(
            3,
            3,
            {1: c.accel_noise, _D: c.disturbance_noise},
            c.pose_std,
            (c.velocity_init_std, c.disturbance_init_std),
        )
        self._att = ChainKalman(2, 3, {1: c.attitude_rate_noise}, c.attitude_std, (1.0,))
        # T/m along body z from a time on (None: on the ground), as the pilot scheduled it
        self._thrust: list[tuple[float, float | None]] = [(-math.inf, None)]
        self._airborne = False
        self._learn_paused_until = -math.inf  # after a gap in the poses
        self._paused_std: float | None = None  # d's uncertainty before the pause
        self._pos.freeze(_D)
        self._rates: np.ndarray | None = None
        self._rates_t = -math.inf
        self._tilt: np.ndarray | None = None  # the autopilot's roll, pitch
        self._tilt_t = -math.inf
        # the accelerometer's horizontal drag, world x-y (z 0), low-passed, and its time
        self._imu_drag = np.zeros(3)
        self._imu_t = -math.inf
        self._now = -math.inf  # the newest time any input or request has carried
        # (t, roll, pitch) measured: accepted poses and the autopilot's attitude, time-ordered
        self._tilts: list[tuple[float, float, float]] = []
        self.gate = PoseGate(GateLimits.drone(config))
        self.health = EstimatorHealth(counts=self.gate.counts)

    # ------------------------------------------------------------------ inputs

    def set_thrust(
        self, specific_thrust: float | None, airborne: bool, at: float | None = None
    ) -> None:
        """The thrust acceleration (N/kg, body z) acting from time ``at`` (None: already).

        Until ``at`` the previous thrust acts: the setpoint reaches the motors after the solve
        and the link, and a residual taken against the wrong thrust would be learned as ``d``.
        ``airborne``: learn ``d`` (on the ground the residual is the ground's reaction).
        """
        value = specific_thrust if airborne else None
        if at is None:
            self._thrust = [(-math.inf, value)]
        else:
            self._thrust = [e for e in self._thrust if e[0] < at] + [(at, value)]
            del self._thrust[:-_HISTORY_MAX]
        self._airborne = airborne
        self._learning(self._pos.t if self._pos.t is not None else -math.inf)

    def add_telemetry(self, telemetry: Telemetry) -> None:
        """The autopilot's gyro rates and its roll/pitch (its IMU: fresher than any pose)."""
        t = telemetry.attitude_t if telemetry.attitude_t is not None else telemetry.t
        self._now = max(self._now, telemetry.t)
        if self.config.imu_drag and telemetry.specific_force is not None:
            self._add_specific_force(telemetry)
        if telemetry.body_rates is not None:
            rates = np.asarray(telemetry.body_rates, dtype=float)
            if rates.shape == (3,) and np.all(np.isfinite(rates)) and t >= self._rates_t:
                self._rates, self._rates_t = rates, t
        if telemetry.euler is not None:
            euler = np.asarray(telemetry.euler, dtype=float)
            if euler.shape == (3,) and np.all(np.isfinite(euler)) and t >= self._tilt_t:
                self._tilt, self._tilt_t = euler[0:2].copy(), t
                self._add_tilt(t, euler)

    def _add_specific_force(self, telemetry: Telemetry) -> None:
        """The accelerometer's body x-y specific force is the drag on the airframe (the thrust
        is along body z): rotated to the world, plus the model's own linear drag (the model
        subtracts it again), it is what the model misses of the horizontal acceleration, with
        no lag. Position-only, d trails a gust by 0.3-0.5 s (tune2 run 36: residual 0.25 m/s^2
        against 0.35 of the signal)."""
        t = telemetry.imu_t if telemetry.imu_t is not None else telemetry.t
        force = np.asarray(telemetry.specific_force, dtype=float)
        if force.shape != (3,) or not np.all(np.isfinite(force)) or t <= self._imu_t:
            return
        euler = telemetry.euler if telemetry.euler is not None else self._att.x[0]
        body = np.array([force[0], force[1], 0.0])
        drag = rotation_matrix(*np.asarray(euler, dtype=float)) @ body
        drag += self._drag * self._pos.x[1]
        drag[2] = 0.0
        # a bounce off the ground or a failing sensor must not hand the NMPC a push beyond
        # what d itself may learn
        m = self.config.disturbance_max
        drag = np.clip(drag, -m, m)
        gap = t - self._imu_t
        a = (
            1.0
            if gap > self.config.rates_max_age
            else 1.0 - math.exp(-gap / self.config.imu_drag_tau)
        )
        self._imu_drag = self._imu_drag + a * (drag - self._imu_drag)
        self._imu_t = t

    def _imu_drag_now(self) -> np.ndarray | None:
        """The accelerometer's drag while it is fresh and the vehicle flies, else None."""
        if not (self._airborne and self._fresh(self._imu_t, self._now)):
            return None
        return self._imu_drag

    def add_pose(self, pose: Pose, now: float) -> Event | None:
        """Fuse one pose; returns an Event when it is rejected or resets the filter."""
        c = self.config
        self._now = max(self._now, now)
        t = pose.t - c.pose_latency
        position = np.asarray(pose.position, dtype=float)
        euler = np.asarray(pose.euler, dtype=float)
        predict = self._predicted_pose if self._pos.initialised else None
        verdict = self.gate.check(t, position, euler, now, predict)
        if verdict.kind == "reset":
            self._init(t, position, euler)
            return Event(now, "estimator_reset", verdict.why)
        if not verdict.accepted:
            data = {"jump": verdict.jump} if verdict.kind == "outlier" else {}
            return Event(now, f"pose_{verdict.kind}", f"drone pose rejected: {verdict.why}", data)
        if not self._pos.initialised:
            self._init(t, position, euler)
            return None
        dt = t - self._pos.t
        self._add_tilt(t, euler)
        self._pos_predict(t, self._att.predicted(t)[0])
        event = None
        if dt > c.reacquire_gap:
            # back after a gap: the dead-reckoned error is in position and velocity, not in the
            # vehicle; learning it as d would corrupt the thrust scale. Pause d until the
            # velocity has settled again, with the uncertainty it had before the gap.
            if _D in self._pos.noise:
                pdd = self._pos.p[_D, _D] - c.disturbance_noise * dt
                self._paused_std = math.sqrt(max(pdd, 1e-6))
            self._learn_paused_until = t + c.reacquire_hold
            event = Event(now, "pose_reacquired", f"own pose back after {dt:.2f} s")
        self._learning(t)
        inn = self._pos.update(position)
        self._clip_disturbance()
        self._att.predict(t)
        unwrapped = self._att.x[0] + wrap_angle(euler - self._att.x[0])
        self._att.update(unwrapped)
        self._record(t, float(np.linalg.norm(inn.residual)), inn.nis)
        return event

    # ----------------------------------------------------------------- outputs

    @property
    def initialised(self) -> bool:
        return self._pos.initialised

    def age(self, now: float) -> float:
        """Seconds since the last accepted pose was measured (latency included)."""
        return self.health.age(now)

    def state_at(self, t: float) -> np.ndarray | None:
        """The 12-state at time t, predicted forward from the last fused pose."""
        if not self._pos.initialised:
            return None
        self._now = max(self._now, t)
        att = self._att.predicted(t)
        rates_fresh = self._rates is not None and self._fresh(self._rates_t, t)
        euler0 = self._att.x[0]
        if rates_fresh:
            rates = self._rates
            euler = euler0 + body_rates_to_euler(euler0, rates) * max(0.0, t - self._att.t)
        else:
            euler = att[0]
            rates = euler_rates_to_body(euler, att[1])
        if self._fresh(self._tilt_t, t):
            euler = self._with_tilt(euler, t)
        # the thrust along the tilts measured over the gap, then toward the one predicted at t
        pos = self._pos_predicted(t, euler)
        x = np.zeros(NX)
        x[0:3] = pos[0]
        x[3:6] = pos[1]
        x[6:9] = wrap_angle(euler)
        x[9:12] = rates
        return x

    @property
    def disturbance(self) -> np.ndarray:
        """Estimated external acceleration (world, m/s^2), as the NMPC's a_ext."""
        d = self._pos.x[_D].copy()
        if self.config.disturbance_model == "thrust_scale":
            d[2] = 0.0
        imu = self._imu_drag_now()
        if imu is None:
            return d
        m = self.config.disturbance_max
        return np.clip(d + imu, -m, m)

    @property
    def specific_thrust(self) -> float | None:
        """The thrust acceleration acting now (the last scheduled)."""
        return self._thrust[-1][1]

    @property
    def thrust_scale(self) -> float:
        """Estimated thrust-scale error (thrust_scale model: the z residual as a gain)."""
        if self.config.disturbance_model != "thrust_scale":
            return 1.0
        # near hover s T/m = g and the residual is (s - 1) T/m, so s = g / (g - d_z),
        # independent of the thrust commanded this tick
        return float(GRAVITY / (GRAVITY - self._pos.x[_D][2]))

    # ---------------------------------------------------------------- internal

    def _predicted_pose(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Where the filter expects the pose at t (the gate's reference)."""
        return self._pos_predicted(t, self._att.x[0])[0], self._att.predicted(t)[0]

    def _learning(self, t: float) -> None:
        """Learn d only airborne and not just after a gap; frozen, its gain is zero."""
        c = self.config
        want = self._airborne and t >= self._learn_paused_until
        frozen = _D not in self._pos.noise
        if want and frozen:
            std = self._paused_std if self._paused_std is not None else c.disturbance_init_std
            self._pos.unfreeze(_D, c.disturbance_noise, std)
            self._paused_std = None
        elif not want and not frozen:
            self._pos.freeze(_D)

    def _fresh(self, sample_t: float, t: float) -> bool:
        """A telemetry sample is fresh at t (one stamped in the future, another clock, is not)."""
        age = t - sample_t
        return -self.config.pose_future_tolerance <= age <= self.config.rates_max_age

    def _with_tilt(self, euler: np.ndarray, t: float) -> np.ndarray:
        if self._tilt is None or not self._fresh(self._tilt_t, t):
            return euler
        return np.array([self._tilt[0], self._tilt[1], euler[2]])

    def _accel(self, euler: np.ndarray, specific: float | None) -> np.ndarray:
        if specific is None:
            return -self._pos.x[_D]  # on the ground: nothing moves it, d takes no part
        bz = rotation_matrix(*euler)[:, 2]
        a = bz * specific - np.array([0.0, 0.0, GRAVITY]) - self._drag * self._pos.x[1]
        imu = self._imu_drag_now()
        if imu is not None:
            a += imu
        if self.config.disturbance_model == "thrust_scale" and bz[2] > 0.5:
            # the z residual is a thrust error: it acts along the thrust, so it tilts with it
            # (as the OCP's thrust_scale does); x and y keep only what is not thrust
            a[0:2] += bz[0:2] * self._pos.x[_D][2] / bz[2]
        return a

    def _add_tilt(self, t: float, euler: np.ndarray) -> None:
        bisect.insort(self._tilts, (t, float(euler[0]), float(euler[1])))
        horizon = (self._pos.t if self._pos.t is not None else t) - _TILT_KEEP
        while len(self._tilts) > 2 and self._tilts[1][0] < horizon:
            self._tilts.pop(0)
        del self._tilts[:-_HISTORY_MAX]

    def _tilt_between(self, t: float, end: tuple[float, np.ndarray], yaw: float) -> np.ndarray:
        """Euler angles at t: the measured tilts interpolated, then toward ``end`` (the
        attitude at a later time where nothing is measured yet)."""
        samples = self._tilts
        t_end, e_end = end
        if not samples or t >= t_end:
            return np.array([e_end[0], e_end[1], yaw])
        i = bisect.bisect_left(samples, (t,))
        if i == 0:
            return np.array([samples[0][1], samples[0][2], yaw])
        t0, r0, p0 = samples[i - 1]
        if i < len(samples):
            t1, r1, p1 = samples[i]
        else:
            if t_end - t0 <= 1e-9:
                return np.array([e_end[0], e_end[1], yaw])
            t1, r1, p1 = t_end, float(e_end[0]), float(e_end[1])
        w = 0.0 if t1 - t0 <= 1e-9 else (t - t0) / (t1 - t0)
        return np.array([r0 + w * (r1 - r0), p0 + w * (p1 - p0), yaw])

    def _segments(self, t: float) -> list[tuple[float, float | None]]:
        """(end time, thrust) of each piece of constant thrust from the filter's time to t."""
        t0 = self._pos.t
        out: list[tuple[float, float | None]] = []
        for i, (start, value) in enumerate(self._thrust):
            end = self._thrust[i + 1][0] if i + 1 < len(self._thrust) else math.inf
            if end > t0 and start < t:
                out.append((min(end, t), value))
        return out or [(t, self._thrust[-1][1])]

    def _pos_predict(self, t: float, euler: np.ndarray, forget: bool = True) -> None:
        """The position chain to t; ``euler``: the attitude at t (its yaw is used throughout).

        Pieces end at every thrust change and every measured tilt, each flown on the tilt at
        its middle: as many pieces as samples, however long the gap (a stale pose stream
        must not make a tick slower)."""
        yaw = float(euler[2])
        start = self._pos.t
        cuts = [s[0] for s in self._tilts if start < s[0] < t]
        for end, value in self._segments(t):
            for b in [c for c in cuts if self._pos.t < c < end] + [end]:
                mid = 0.5 * (self._pos.t + b)
                tilt = self._tilt_between(mid, (t, euler), yaw)
                self._pos.predict(b, self._accel(tilt, value))
        # forget thrusts that no longer matter (not on a look-ahead: the filter goes back to
        # its own time, and the next pose needs the thrusts from there on)
        while forget and len(self._thrust) > 1 and self._thrust[1][0] <= self._pos.t:
            self._thrust.pop(0)

    def _pos_predicted(self, t: float, euler: np.ndarray) -> np.ndarray:
        saved = (self._pos.x.copy(), self._pos.p.copy(), self._pos.t)
        self._pos_predict(t, euler, forget=False)
        x = self._pos.x
        self._pos.x, self._pos.p, self._pos.t = saved
        return x

    def _clip_disturbance(self) -> None:
        m = self.config.disturbance_max
        self._pos.x[_D] = np.clip(self._pos.x[_D], -m, m)

    def _init(self, t: float, position: np.ndarray, euler: np.ndarray) -> None:
        d = self._pos.x[_D].copy()  # a re-acquisition keeps what was learned of the vehicle
        self._pos.reset(t, position)
        self._pos.x[_D] = d
        if _D not in self._pos.noise:
            self._pos.freeze(_D)  # reset() gave it a variance again
        self._att.reset(t, euler)
        self._record(t, 0.0, 0.0)

    def _record(self, t: float, innovation: float, nis: float) -> None:
        self.health.last_pose_t = t
        self.health.innovation = innovation
        self.health.nis = nis
        self.health.accepted += 1
