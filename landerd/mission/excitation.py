"""The IDENTIFY phase's excitation: body-rate and thrust doublets added to the hold setpoint.

A doublet (+a for T, then -a for T) turns the vehicle by a T and straight back, so the attitude
and the position come back to hold by themselves and the NMPC holding the point only has to
mop up; its reversal commands a 2a rate change, which excites the acceleration limit at an
amplitude that stays small (roll and pitch: the stand-in's loop overshoots, so its doublets are
long and small, see ``MissionConfig.identify_rate_step``). Per axis two doublets, then the thrust doublets, with a quiet gap
after each (the response settles, the window of the fit sees its end). A plain function of the
time since the phase began: the pilot adds it to the setpoint it would have sent anyway.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from landerd.config import MissionConfig

_SETTLE = 1.0  # s of plain hold before the first doublet
_REPEATS = 2  # doublets per axis
_GAP = 1.0  # s after each roll/pitch doublet
_YAW_TIME = 0.6  # s, each half of a yaw doublet (yaw is slow: ATC_ACCEL_Y_MAX)
_THRUST_TIME = 0.5  # s, each half of a thrust doublet
_YAW_SMALL = 0.25  # of identify_yaw_step: the small yaw doublets


@dataclass(frozen=True)
class Doublet:
    start: float  # s since the phase began
    half: float  # s, each half
    axis: int  # 0..2 body rate (roll, pitch, yaw), 3 thrust
    amplitude: float  # rad/s, or a fraction of the hover thrust


def schedule(c: MissionConfig) -> tuple[list[Doublet], float]:
    """The doublets and the phase's duration (s), from the mission config."""
    out: list[Doublet] = []
    t = _SETTLE
    for axis, amp, half, gap in (
        (0, c.identify_rate_step, c.identify_step_time, _GAP),
        (1, c.identify_rate_step, c.identify_step_time, _GAP),
        (2, c.identify_yaw_step, _YAW_TIME, 2 * _GAP),
        # small yaw doublets too: a large one is acceleration-limited nearly all the way (a tau
        # is ~0.2 rad/s), so tau is seen only in the small ones
        (2, _YAW_SMALL * c.identify_yaw_step, _YAW_TIME, _GAP),
        (3, c.identify_thrust_step, _THRUST_TIME, 2 * _GAP),
    ):
        for _ in range(_REPEATS):
            out.append(Doublet(t, half, axis, amp))
            t += 2 * half + gap
    return out, t


def excitation(c: MissionConfig, since: float) -> tuple[np.ndarray, float]:
    """(body-rate offset FLU rad/s (3,), thrust offset as a fraction of hover) at ``since``."""
    rates = np.zeros(3)
    thrust = 0.0
    for d in schedule(c)[0]:
        dt = since - d.start
        if 0.0 <= dt < 2 * d.half:
            value = d.amplitude if dt < d.half else -d.amplitude
            if d.axis < 3:
                rates[d.axis] = value
            else:
                thrust = value
    return rates, thrust
