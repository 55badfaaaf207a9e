"""Whether a mocap pose can be believed: the one plausibility gate for a stream of poses.

A pose is rejected, and counted by reason, when it is

* ``invalid``: not finite, or a coordinate beyond any room (``pose_max_abs``);
* ``future``: stamped later than now (plus a tolerance for clock granularity);
* ``stale``: not newer than the last accepted pose (out of order, or a repeat);
* ``outlier``: a jump the body cannot make since the last accepted pose: farther than
  ``max_speed dt + gate``; or, against the caller's own prediction at the pose's time (a
  filter's), an innovation beyond ``gate + max_accel dt^2 / 2``; or an attitude change beyond
  ``max_rate dt + 0.5 rad``.

After ``reset_after`` outliers in a row the new stream is taken (the verdict ``reset``): the
old one may have been the wrong one (a re-surveyed platform, a VICON re-calibration). Where
``run_reset_after`` is set (the platform), a run of that many outliers that is itself a motion
the body can make is taken at once: it is the caller's prediction that went wrong (a burst of
poses after a stall fused into a wild velocity), and waiting ``reset_after`` poses would lose
the platform. The run comes with the verdict, so that the caller can start from its motion.

The drone estimator, the platform tracker and the daemon's external-navigation path (the pose
forwarded to ArduPilot's EKF as ODOMETRY) each keep a gate of their own over their own stream,
so that what the autopilot is told passes the same test as what the estimator fuses.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from landerd.config import EstimatorConfig
from landerd.types import wrap_angle

# (position, attitude or None) the caller expects at a time (its filter's prediction)
Prediction = Callable[[float], tuple[np.ndarray, np.ndarray | None]]

REJECTIONS = ("invalid", "future", "stale", "outlier")
_ATTITUDE_SLACK = 0.5  # rad on top of max_rate dt: mocap attitude noise and a slow stream
_RECENT = 256  # rejection times kept for bursts
_PLATFORM_RUN_RESET = 3  # poses: a plausible run this long is the platform's true motion


@dataclass(frozen=True)
class GateLimits:
    """What the body can do (and what no room holds)."""

    gate: float  # m, position slack on top of the motion bound
    max_speed: float  # m/s
    max_accel: float  # m/s^2, widens the innovation gate with the gap
    max_rate: float | None  # rad/s; None: attitude is not gated (the platform's)
    future_tolerance: float  # s
    max_abs: float  # m
    reset_after: int  # outliers in a row that start a new stream
    run_reset_after: int | None = None  # outliers in a row that, if plausible, start one now

    @classmethod
    def drone(cls, c: EstimatorConfig) -> GateLimits:
        return cls(
            c.pose_gate,
            c.pose_max_speed,
            c.pose_max_accel,
            c.pose_max_rate,
            c.pose_future_tolerance,
            c.pose_max_abs,
            c.pose_reset_after,
        )

    @classmethod
    def platform(cls, c: EstimatorConfig) -> GateLimits:
        return cls(
            c.platform_gate,
            c.platform_max_speed,
            c.platform_max_accel,
            None,
            c.pose_future_tolerance,
            c.pose_max_abs,
            c.pose_reset_after,
            _PLATFORM_RUN_RESET,
        )


@dataclass(frozen=True)
class Verdict:
    kind: str  # "accepted", "reset" (accepted: a new stream), or one of REJECTIONS
    why: str = ""
    jump: float = 0.0  # m, the position innovation (outliers)
    run: tuple[tuple[float, np.ndarray], ...] = ()  # reset: the rejected run, oldest first

    @property
    def accepted(self) -> bool:
        return self.kind in ("accepted", "reset")


class PoseGate:
    """One stream's gate: remembers the last accepted pose and counts what it turned away."""

    def __init__(self, limits: GateLimits) -> None:
        self.limits = limits
        self.counts = {"outlier": 0, "stale": 0, "future": 0, "invalid": 0, "reset": 0}
        self.accepted = 0
        self._last: tuple[float, np.ndarray, np.ndarray | None] | None = None
        self._in_row = 0
        self._run: list[tuple[float, np.ndarray]] = []  # the outliers of the current row
        self._rejected_at: deque[float] = deque(maxlen=_RECENT)

    def check(
        self,
        t: float,
        position: np.ndarray,
        euler: np.ndarray | None,
        now: float,
        predict: Prediction | None = None,
    ) -> Verdict:
        """The verdict on a pose measured at ``t`` (``euler`` None: position only)."""
        lim = self.limits
        p = np.asarray(position, dtype=float)
        e = None if euler is None else np.asarray(euler, dtype=float)
        if (
            p.shape != (3,)
            or not math.isfinite(t)
            or not np.all(np.isfinite(p))
            or np.max(np.abs(p)) > lim.max_abs
            or (e is not None and (e.shape != (3,) or not np.all(np.isfinite(e))))
            or (e is not None and np.max(np.abs(e)) > 4.0 * math.pi)
        ):
            return self._reject("invalid", now, "pose not finite or out of any room")
        if t > now + lim.future_tolerance:
            return self._reject("future", now, f"pose stamped {t - now:.3f} s in the future")
        if self._last is None:
            return self._accept("accepted", t, p, e)
        t0, p0, e0 = self._last
        if t <= t0:
            return self._reject("stale", now, f"pose {t0 - t:.3f} s older than the last")
        dt = t - t0
        why, jump = self._implausible(dt, p, e, p0, e0, predict(t) if predict else None)
        if not why:
            self._in_row = 0
            return self._accept("accepted", t, p, e)
        self._in_row += 1
        self._run.append((t, p))
        run = tuple(self._run)
        if self._in_row >= lim.reset_after:
            self.counts["reset"] += 1
            verdict = self._accept("reset", t, p, e, f"{lim.reset_after} poses rejected in a row")
            return Verdict(verdict.kind, verdict.why, run=run)
        n = lim.run_reset_after
        if n is not None and len(run) >= n and self._plausible(run[-n:]):
            self.counts["reset"] += 1
            self._accept("reset", t, p, e)
            return Verdict("reset", f"{n} rejected poses move as the body can: taken", run=run)
        return self._reject("outlier", now, why, jump)

    def _plausible(self, run: tuple[tuple[float, np.ndarray], ...]) -> bool:
        """Does this run of poses move as the body can (step by step)?"""
        lim = self.limits
        for (t0, p0), (t1, p1) in itertools.pairwise(run):
            dt = t1 - t0
            if dt <= 0 or float(np.linalg.norm(p1 - p0)) > lim.max_speed * dt + lim.gate:
                return False
        return True

    def rejections_since(self, t: float) -> int:
        """Rejections at or after ``now`` = t (a burst is many in a short window)."""
        return sum(1 for when in self._rejected_at if when >= t)

    # ----------------------------------------------------------------- internal

    def _implausible(
        self,
        dt: float,
        p: np.ndarray,
        e: np.ndarray | None,
        p0: np.ndarray,
        e0: np.ndarray | None,
        predicted: tuple[np.ndarray, np.ndarray | None] | None,
    ) -> tuple[str, float]:
        lim = self.limits
        jump = 0.0
        if predicted is not None:
            jump = float(np.linalg.norm(p - predicted[0]))
            if jump > lim.gate + 0.5 * lim.max_accel * dt * dt:
                return f"position innovation {jump:.3f} m", jump
        moved = float(np.linalg.norm(p - p0))
        if moved > lim.max_speed * dt + lim.gate:
            return f"implied speed {moved / dt:.1f} m/s", jump
        if lim.max_rate is not None and e is not None:
            e_ref = predicted[1] if predicted is not None and predicted[1] is not None else e0
            if e_ref is not None:
                turned = float(np.max(np.abs(wrap_angle(e - e_ref))))
                if turned > lim.max_rate * dt + _ATTITUDE_SLACK:
                    return f"attitude jump {turned:.2f} rad", jump
        return "", jump

    def _accept(
        self, kind: str, t: float, p: np.ndarray, e: np.ndarray | None, why: str = ""
    ) -> Verdict:
        self._last = (t, p, e)
        self._in_row = 0
        self._run = []
        self.accepted += 1
        return Verdict(kind, why)

    def _reject(self, kind: str, now: float, why: str, jump: float = 0.0) -> Verdict:
        self.counts[kind] += 1
        self._rejected_at.append(now)
        return Verdict(kind, why, jump)
