"""ArduPilot's motor output stage (AP_MotorsMulticopter), in one place.

ArduPilot linearises thrust: a thrust fraction ``t`` in [0, 1] becomes an actuator value
between MOT_SPIN_MIN and MOT_SPIN_MAX through the inverse of the curve
``thrust = (1 - expo) r + expo r^2`` (MOT_THST_EXPO), and the actuator value becomes a PWM
between MOT_PWM_MIN and MOT_PWM_MAX. A physics that maps PWM back through the same curve makes
ArduPilot's linearisation exact, so its hover throttle (MOT_THST_HOVER) is the thrust fraction
that holds the vehicle up. The stand-in uses the forward map for SERVO_OUTPUT_RAW, the JSON
physics server the inverse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class MotorCurve:
    expo: float = 0.65
    spin_min: float = 0.15
    spin_max: float = 0.95
    spin_arm: float = 0.10
    pwm_min: float = 1000.0
    pwm_max: float = 2000.0

    @classmethod
    def from_params(cls, params) -> MotorCurve:
        return cls(
            expo=params["MOT_THST_EXPO"],
            spin_min=params["MOT_SPIN_MIN"],
            spin_max=params["MOT_SPIN_MAX"],
            spin_arm=params["MOT_SPIN_ARM"],
            pwm_min=params["MOT_PWM_MIN"],
            pwm_max=params["MOT_PWM_MAX"],
        )

    def thrust_from_ratio(self, ratio: float) -> float:
        r = min(max(ratio, 0.0), 1.0)
        return (1.0 - self.expo) * r + self.expo * r * r

    def ratio_from_thrust(self, thrust: float) -> float:
        """ArduPilot's apply_thrust_curve_and_volt_scaling (battery scaling 1)."""
        t = min(max(thrust, 0.0), 1.0)
        e = self.expo
        if e <= 0.0:
            return t
        return ((e - 1.0) + math.sqrt((1.0 - e) ** 2 + 4.0 * e * t)) / (2.0 * e)

    def pwm_from_thrust(self, thrust: float) -> float:
        """PWM for a thrust fraction while the motors run (thrust 0 = MOT_SPIN_MIN)."""
        actuator = self.spin_min + (self.spin_max - self.spin_min) * self.ratio_from_thrust(thrust)
        return self.pwm_min + (self.pwm_max - self.pwm_min) * actuator

    def pwm_at_actuator(self, actuator: float) -> float:
        return self.pwm_min + (self.pwm_max - self.pwm_min) * actuator

    def thrust_from_pwm(self, pwm: float) -> float:
        """Thrust fraction a physics should produce for a PWM (inverse of pwm_from_thrust)."""
        span = self.pwm_max - self.pwm_min
        if span <= 0 or pwm <= self.pwm_min:
            return 0.0
        actuator = (pwm - self.pwm_min) / span
        ratio = (actuator - self.spin_min) / (self.spin_max - self.spin_min)
        return self.thrust_from_ratio(ratio)
