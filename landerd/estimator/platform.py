"""The landing platform's track: position and velocity now, and its position over the horizon.

A Kalman filter per axis on mocap positions, constant acceleration (``ca``, default) or
constant velocity (``cv``); ``platform_accel_tau`` can let the acceleration fade over the
horizon (Singer's model; 0, the default, trusts it throughout). The choice was measured two
ways (1 mm noise, 100 Hz):

* open loop, `landerd bench tracker`, mean error of the prediction 1 s ahead in cm, cv / ca:
  static and 1 m/s line 1.0 / 1.7; 2 m circle at 1 m/s 27.8 / 7.7; hand-pushed walks
  19-37 / 37-84 (a push that changes is extrapolated: where ca loses, open loop);
* closed loop, what decides: the landing runner on the simulated world (truth plant, rti,
  the tilt reference of mission/reference.py), final point error in cm, seeds 7, 11, 12, 13:
  circle (3 m, 1 m/s): cv never settles in TRACK in 4 of 4 (it lags the turn by ~10 cm),
  ca lands 2.1-2.5; random (pushed) platform: cv 2.0 / never / 2.9 / 11.7, ca 7.1 / 4.9 /
  6.8 / 2.1; straight 1 m/s: both under 1 cm. A fading acceleration (tau 0.5 s or 1 s) was
  worse on both (tau 0.5: the circle lags again).

What the NMPC needs is the deck over the next few tenths of a second followed without lag,
curves included; ca gives that on the 1 m/s built-ins. It does not at speed: on the 3 m circle
of the tuning campaign (seed 1414) at 1.9-2.4 m/s its 1 s prediction was 27-57 cm off (its
acceleration lags the turning centripetal one) and the drone flew a circle 17-27 cm too wide.
``imm`` (:mod:`landerd.estimator.turn_imm`, a straight / coordinated-turn / wandering-turn / manoeuvre IMM)
stays on the arc: 3.5 cm 1 s ahead on the 2.05 m/s circle where ca was 34 cm. Jerk density 0.02 (0.01 missed a pushed landing of three,
0.05 two), which keeps the 1 s error on a straight line at 1.7 cm mean.

Every model's predictions are scored against the poses that come due
(:mod:`landerd.estimator.prediction_check`): :attr:`PlatformTracker.horizon_error`, which the
mission's ``commit: predicted`` descends on.

Gating by the one pose gate (:mod:`landerd.estimator.pose_gate`) with the platform's limits:
out of order, from the future, not finite, or a jump the platform cannot make are rejected and
counted; a run of rejections re-initialises the track.
"""

from __future__ import annotations

import math

import numpy as np

from landerd.config import EstimatorConfig
from landerd.estimator.kalman import ChainKalman
from landerd.estimator.pose_gate import GateLimits, PoseGate
from landerd.estimator.prediction_check import PredictionCheck
from landerd.estimator.turn_imm import TurnIMM
from landerd.types import Event, Pose


class PlatformTracker:
    """Mocap poses of the platform -> deck-top position, velocity, horizon prediction."""

    def __init__(self, config: EstimatorConfig) -> None:
        self.config = config
        c = config
        self._kf: ChainKalman | TurnIMM
        if c.platform_model == "imm":
            self._kf = TurnIMM(
                c.platform_std,
                c.platform_imm_accel_noise,
                c.platform_manoeuvre_noise,
                c.platform_turn_noise,
                c.platform_wander_noise,
                c.platform_mode_switch,
                c.platform_accel_noise,
                c.platform_wander_tau,
            )
        elif c.platform_model == "ca":
            self._kf = ChainKalman(3, 3, {2: c.platform_jerk_noise}, c.platform_std, (1.0, 1.0))
        else:
            self._kf = ChainKalman(2, 3, {1: c.platform_accel_noise}, c.platform_std, (1.0,))
        self._offset = np.asarray(c.platform_offset, dtype=float)
        self.gate = PoseGate(GateLimits.platform(config))
        self.check = PredictionCheck(c.platform_check_ahead, c.platform_check_window)
        self.counts = self.gate.counts
        self.last_t: float | None = None
        self.innovation = 0.0

    @property
    def initialised(self) -> bool:
        return self._kf.initialised

    def age(self, now: float) -> float:
        return math.inf if self.last_t is None else now - self.last_t

    def add_pose(self, pose: Pose, now: float) -> Event | None:
        c = self.config
        t = pose.t - c.pose_latency
        z = np.asarray(pose.position, dtype=float)
        if z.shape == (3,):
            z = z + self._offset
        predict = self._predicted if self._kf.initialised else None
        verdict = self.gate.check(t, z, None, now, predict)
        if verdict.kind == "reset":
            self._start(t, z, _run_velocity(verdict.run))
            return Event(now, "platform_reset", verdict.why)
        if not verdict.accepted:
            data = {"jump": verdict.jump} if verdict.kind == "outlier" else {}
            return Event(
                now, f"platform_{verdict.kind}", f"platform pose rejected: {verdict.why}", data
            )
        if not self._kf.initialised:
            self._start(t, z)
            return None
        self._kf.predict(t)
        inn = self._kf.update(z)
        self.innovation = float(np.linalg.norm(inn.residual))
        self.last_t = t
        ahead = self.predict(np.array([t + c.platform_check_ahead]))[0]
        self.check.add(t, z[0:2], self.velocity(t)[0:2], ahead)
        return None

    @property
    def horizon_error(self) -> float | None:
        """m, RMS horizontal error of the deck predicted ``platform_check_ahead`` s before
        (over the last ``platform_check_window`` s); None until one has come due."""
        return self.check.error

    def position(self, t: float) -> np.ndarray:
        return np.array(self._kf.predicted(t)[0], dtype=float)

    def velocity(self, t: float) -> np.ndarray:
        return np.array(self._kf.predicted(t)[1], dtype=float)

    def prediction_std(self, dt: float) -> float | None:
        """Horizontal standard deviation (m) of the deck predicted dt ahead; None when the
        model does not give one (cv, ca: their per-axis chains do not know a turn)."""
        if isinstance(self._kf, TurnIMM) and self._kf.initialised:
            return self._kf.position_std(dt)
        return None

    def predict(self, times: np.ndarray) -> np.ndarray:
        """Deck-top position at each time (the horizon's stages): (len(times), 3).

        With ca the acceleration is trusted for ``platform_accel_tau`` and fades after it
        (p + v t + a tau^2 (t/tau - 1 + exp(-t/tau)), Singer's model): a turn is followed, a
        change of push is not extrapolated for the whole horizon. 0 trusts it throughout.
        """
        if isinstance(self._kf, TurnIMM):
            return self._kf.positions(np.asarray(times, dtype=float))
        now = self._kf.t if self._kf.t is not None else 0.0
        x = self._kf.x
        tau = self.config.platform_accel_tau
        dt = np.maximum(np.asarray(times, dtype=float) - now, 0.0)
        pos = x[0][None, :] + dt[:, None] * x[1][None, :]
        if self._kf.order > 2:
            fading = tau * tau * (dt / tau - 1.0 + np.exp(-dt / tau)) if tau > 0 else None
            gain = fading if fading is not None else 0.5 * dt * dt
            pos = pos + gain[:, None] * x[2][None, :]
        return pos

    def _predicted(self, t: float) -> tuple[np.ndarray, None]:
        return np.asarray(self._kf.predicted(t)[0]), None

    def _start(self, t: float, z: np.ndarray, velocity: np.ndarray | None = None) -> None:
        self._kf.reset(t, z, velocity)
        self.check.reset()
        self.last_t = t
        self.innovation = 0.0


def _run_velocity(run: tuple[tuple[float, np.ndarray], ...]) -> np.ndarray | None:
    """The velocity of a run of poses (least squares): a restarted track starts moving with
    the platform, not at rest (which a moving deck would leave again at once)."""
    if len(run) < 2:
        return None
    t = np.array([r[0] for r in run])
    p = np.array([r[1] for r in run])
    tc = t - t.mean()
    denom = float(tc @ tc)
    if denom <= 0.0:
        return None
    return (tc @ (p - p.mean(axis=0))) / denom
