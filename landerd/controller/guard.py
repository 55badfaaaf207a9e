"""The last check before a setpoint flies: can the drone still stop clear of every pole?

The NMPC's barrier keeps its *plan* clear, but the plan is one RTI step from a linearisation.
In a fast chase through poles that step's first control can leave the drone where no plan keeps
the barrier: in tune2.yaml run 185, a cart pushed at 2.4 m/s, the RTI's plans ran through a pole
at slack 0.2-5, thrust and rates bang-bang between their bounds, and the truth went 21 cm inside
the margin, while the same run with the step iterated to convergence kept 24 cm.

So the command is checked as it will be flown, by a backup policy ("gatekeeper"): the
controller's loop model is rolled forward one control period under the candidate command, then
under the braking law (the hover law of :mod:`.fallback` holding the point where the braking
began) for ``controller.guard_horizon`` s. If that rollout comes within ``r + safety_margin +
guard_buffer`` of a pole's axis (or, already inside, any closer than now), the braking law flies
instead. Braking from here is the rollout the previous tick checked, so while the model holds, a
drone that was outside stays outside. ``guard_buffer`` covers what the model misses of the loop
over the braking, and ``guard_delay`` (s, default 0) holds the candidate that much longer before
the braking begins, for a loop slower than the model (a delay costs the closing speed times it
in distance); the NMPC's own barrier sits ``cbf_buffer`` (more) out, so the guard only acts
when the plan has already given way.

Its limits: it guards the poles, not the ground; and its braking is the hover law's, which the
loop model can over-rate from a state with the rates at their bounds (envelope.yaml runs 1693
and 1830 were braked and still came 22 and 14 cm inside the margin).
"""

from __future__ import annotations

import math

import numpy as np

from landerd.config import ControllerConfig, MissionConfig, VehicleConfig
from landerd.controller.fallback import hover_command
from landerd.controller.model import NP, P_AEXT, P_SURFACE, P_THRUST_SCALE, LoopModel

_SUBSTEP = 0.05  # s, the rollout's RK4 step (the rate response's time constant is ~0.075 s)
_TOL = 1e-3  # m: a rollout may graze the radius it starts at by this much (round-off)


class StopGuard:
    """The check and the braking law; it remembers where the braking began."""

    def __init__(
        self,
        vehicle: VehicleConfig,
        controller: ControllerConfig,
        mission: MissionConfig,
        rate_hz: float,
    ) -> None:
        # the loop the setpoint drives, whichever model the NMPC plans with
        self.model = LoopModel(vehicle, controller.loop)
        self.vehicle, self.mission = vehicle, mission
        self.margin = controller.safety_margin + controller.guard_buffer
        self.horizon = controller.guard_horizon
        self.period = 1.0 / rate_hz
        self.delay = controller.guard_delay
        self.brake_point: np.ndarray | None = None  # set while the guard is braking
        self.last_clearance = math.inf  # m beyond the guard's radius the last rollout kept

    def reset(self) -> None:
        self.brake_point = None

    def check(
        self,
        x: np.ndarray,
        rates: np.ndarray,
        thrust: float,
        obstacles: np.ndarray | None,
        disturbance: np.ndarray,
        thrust_scale: float,
        surface_z: float,
        yaw_ref: float,
    ) -> tuple[np.ndarray, float] | None:
        """None: fly the candidate (rates, thrust). Otherwise the braking command to fly."""
        finite = np.all(np.isfinite(x)) and np.all(np.isfinite(disturbance))
        poles = _near(x, obstacles, self.margin, self.horizon) if finite else None
        if poles is None or self.horizon <= 0:  # nothing near, or nothing to brake on
            self.brake_point = None
            return None
        p = np.zeros(NP)
        p[P_AEXT] = disturbance
        p[P_SURFACE] = surface_z
        p[P_THRUST_SCALE] = thrust_scale
        law = (yaw_ref, disturbance, thrust_scale)
        if self._clear(x, np.r_[thrust, rates], p, poles, law):
            self.brake_point = None
            return None
        if self.brake_point is None:
            self.brake_point = x[0:3].copy()
        return self._brake(x, self.brake_point, law)

    def _brake(
        self, x: np.ndarray, point: np.ndarray, law: tuple[float, np.ndarray, float]
    ) -> tuple[np.ndarray, float]:
        yaw_ref, disturbance, thrust_scale = law
        return hover_command(
            x, point, yaw_ref, self.vehicle, self.mission, disturbance, thrust_scale
        )

    def _clear(
        self,
        x: np.ndarray,
        u: np.ndarray,
        p: np.ndarray,
        poles: np.ndarray,
        law: tuple[float, np.ndarray, float],
    ) -> bool:
        """Whether the candidate for one period, then the braking law, stays clear."""
        need = np.minimum(_clearance(x, poles, self.margin), 0.0) - _TOL
        self.last_clearance = math.inf
        state = self._fly(x, u, p, self.period + self.delay, poles, need)
        if state is None:
            return False
        point = state[0:3].copy()
        for _ in range(math.ceil(self.horizon / self.period - 1e-9)):
            rates, thrust = self._brake(state, point, law)
            state = self._fly(state, np.r_[thrust, rates], p, self.period, poles, need)
            if state is None:
                return False
        return True

    def _fly(
        self,
        x: np.ndarray,
        u: np.ndarray,
        p: np.ndarray,
        duration: float,
        poles: np.ndarray,
        need: np.ndarray,
    ) -> np.ndarray | None:
        """x after ``duration`` with u held, or None if it came inside on the way."""
        steps = max(1, math.ceil(duration / _SUBSTEP - 1e-9))
        h = duration / steps
        for _ in range(steps):
            x = self.model.rk4(x, u, p, h)
            clearance = _clearance(x, poles, self.margin)
            self.last_clearance = min(self.last_clearance, float(clearance.min()))
            if np.any(clearance < need):
                return None
        return x


def _clearance(x: np.ndarray, poles: np.ndarray, margin: float) -> np.ndarray:
    """Distance from each pole's axis, less its radius and the margin (< 0: inside)."""
    return np.hypot(x[0] - poles[:, 0], x[1] - poles[:, 1]) - poles[:, 2] - margin


def _near(
    x: np.ndarray, obstacles: np.ndarray | None, margin: float, horizon: float
) -> np.ndarray | None:
    """The poles the drone could reach over the rollout (None: none can matter)."""
    if obstacles is None:
        return None
    rows = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    rows = rows[rows[:, 2] > 0]
    if not len(rows):
        return None
    speed = float(np.linalg.norm(x[3:6]))
    reach = (speed + 2.0) * (horizon + 1.0)  # generous: a few m/s^2 over the whole rollout
    rows = rows[_clearance(x, rows, margin) < reach]
    return rows if len(rows) else None
