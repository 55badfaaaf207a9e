"""From an NMPC plan to what the autopilot is sent: body rates and collective thrust.

Body rates: the plan's rates at stage 1, ``x_pred[1][9:12]``. Stage 0 is the measurement (no
decision changes it), so the first rates the controller chose are those it plans to reach by the
end of the first interval; ArduPilot's rate loop settles in a few tens of milliseconds, well
inside the 0.1 s interval, so commanding them is what makes the vehicle follow the plan.

Thrust: the first control's collective thrust, ``sum(u0)`` in newtons (what the plan applies over
the first interval), and its normalised form ``T * hover_throttle / (m g)``: ArduPilot with
GUID_OPTIONS bit 3 reads the thrust field as linearised T / T_max, and hover is MOT_THST_HOVER.
"""

from __future__ import annotations

import numpy as np

from landerd.controller.model import QuadModel
from landerd.types import RATE, Setpoint, Solution


def setpoint_from_solution(
    solution: Solution, model: QuadModel, hover_throttle: float, t: float
) -> Setpoint:
    """The setpoint of the plan's first interval."""
    rates = np.asarray(solution.x_pred[1][RATE], dtype=float).copy()
    thrust = float(np.sum(solution.u0))
    norm = thrust * hover_throttle / model.hover_thrust
    return Setpoint(
        t=t,
        body_rates=rates,
        thrust_n=thrust,
        thrust_norm=float(np.clip(norm, 0.0, 1.0)),
    )
