"""From an NMPC plan to what the autopilot is sent: body rates and collective thrust.

Which rates and thrust a plan means is the model's (``ControllerModel.command``):

* ``paper``: the plan's rates at stage 1, ``x_pred[1][9:12]`` (stage 0 is the measurement, so
  these are the first rates the controller chose; it plans torques, not rate commands), and the
  first control's collective thrust ``sum(u0)``.
* ``loop``: the first control itself, ``u0 = [T, w_cmd]``: the model's inputs are what
  ArduPilot is sent, and its rate response to them is in the plan.

The thrust also goes in normalised form ``T * hover_throttle / (m g)``: ArduPilot with
GUID_OPTIONS bit 3 reads the thrust field as linearised T / T_max, and hover is MOT_THST_HOVER.
"""

from __future__ import annotations

import numpy as np

from landerd.controller.model import ControllerModel
from landerd.types import Setpoint, Solution


def setpoint_from_solution(
    solution: Solution, model: ControllerModel, hover_throttle: float, t: float
) -> Setpoint:
    """The setpoint of the plan's first interval."""
    rates, thrust = model.command(solution)
    return setpoint_from_command(rates, thrust, model, hover_throttle, t)


def setpoint_from_command(
    rates: np.ndarray, thrust: float, model: ControllerModel, hover_throttle: float, t: float
) -> Setpoint:
    """Body rates (FLU, rad/s) and collective thrust (N) as the setpoint sent."""
    rates = np.asarray(rates, dtype=float).copy()
    thrust = float(thrust)
    norm = thrust * hover_throttle / model.hover_thrust
    return Setpoint(
        t=t,
        body_rates=rates,
        thrust_n=thrust,
        thrust_norm=float(np.clip(norm, 0.0, 1.0)),
    )
