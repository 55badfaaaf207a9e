"""The stand-in's flight control, each loop step: what the mode asks for (hold, angle, climb,
land), ArduCopter's attitude controller (shaped attitude target -> body rates), its z position
controller (climb -> throttle), position hold, hover learning, angle boost and spool, then the
land detector and auto-disarm.

A mixin of :class:`landerd.sim.autopilot.ArduCopterStandIn`, kept apart so that the loops can
be read without the message handling. The rotation helpers run at the loop rate on Python floats.
"""

from __future__ import annotations

import math

import numpy as np

from landerd.sim.autopilot_arming import ARMING_DELAY
from landerd.types import GRAVITY, euler_from_matrix, rotation_matrix, wrap_angle

LAND_DETECTOR_TRIGGER = 1.0  # s, LAND_DETECTOR_TRIGGER_SEC
HOVER_LEARN_TC = 10.0  # s, AP_MOTORS_THST_HOVER_TC


# --- the attitude loop's rotations on Python floats (3x3 nested lists): it runs at 400 Hz, and
# numpy costs a microsecond per call on arrays this small. The same formulas as
# types.rotation_matrix / euler_from_matrix; only the last bits may differ
# (BLAS's fused multiply-adds): tests/sim/test_pinned_flight.py holds them to 1e-9.

Mat = list[list[float]]


def _matmul(a: Mat, b: Mat) -> Mat:
    return [
        [a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j] for j in range(3)]
        for i in range(3)
    ]


def _matmul_t(a: Mat, b: Mat) -> Mat:
    """a.T @ b"""
    return [
        [a[0][i] * b[0][j] + a[1][i] * b[1][j] + a[2][i] * b[2][j] for j in range(3)]
        for i in range(3)
    ]


def _rotation(roll: float, pitch: float, yaw: float) -> Mat:
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]


def _roll_pitch(r: Mat) -> tuple[float, float]:
    pitch = math.asin(min(max(-r[2][0], -1.0), 1.0))
    return math.atan2(r[2][1], r[2][2]), pitch


def _rotvec(r: Mat) -> list[float]:
    c = min(max((r[0][0] + r[1][1] + r[2][2] - 1.0) / 2.0, -1.0), 1.0)
    angle = math.acos(c)
    v = [r[2][1] - r[1][2], r[0][2] - r[2][0], r[1][0] - r[0][1]]
    s = math.sin(angle)
    f = 0.5 if s < 1e-9 else angle / (2.0 * s)
    return [f * v[0], f * v[1], f * v[2]]


def _from_rotvec(w: list[float]) -> Mat:
    angle = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    if angle < 1e-12:
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    kx, ky, kz = w[0] / angle, w[1] / angle, w[2] / angle
    s, c = math.sin(angle), 1.0 - math.cos(angle)
    # I + s K + c K^2, K the cross-product matrix of k
    return [
        [1.0 - c * (ky * ky + kz * kz), -s * kz + c * kx * ky, s * ky + c * kx * kz],
        [s * kz + c * kx * ky, 1.0 - c * (kx * kx + kz * kz), -s * kx + c * ky * kz],
        [-s * ky + c * kx * kz, s * kx + c * ky * kz, 1.0 - c * (kx * kx + ky * ky)],
    ]


def _shape(target: float, current: float, accel_max: float, dt: float, tc: float) -> float:
    """ArduPilot-like input shaping: first order with time constant tc, acceleration-limited."""
    desired = current + (target - current) * min(1.0, dt / tc) if tc > 0 else target
    step = accel_max * dt
    return min(max(desired, current - step), current + step)


def _sqrt_rate(error: float, p: float, accel_max: float) -> float:
    """ArduPilot's sqrt controller: linear near zero, sqrt(2 a e) far from it."""
    if accel_max <= 0:
        return p * error
    linear = accel_max / (p * p)
    if abs(error) <= linear:
        return p * error
    return math.copysign(math.sqrt(2.0 * accel_max * (abs(error) - linear / 2.0)), error)


class ControlMixin:
    """The attitude, position and vertical loops, the land detector and auto-disarm."""

    # ------------------------------------------------------------------- controllers

    def _control(self, x: np.ndarray, h: float) -> tuple[np.ndarray, float]:
        """Body-rate command (FLU) and throttle for the world's inner loop."""
        if not self.armed:
            self._reset_attitude_target(x)
            return np.zeros(3), 0.0
        if self.time - self.armed_at < ARMING_DELAY:
            self._reset_attitude_target(x)
            self._throttle_in = self._throttle_out = 0.0
            return np.zeros(3), 0.0

        mode = self.mode
        want_spin = True
        attitude: tuple[float, float] | None = None  # roll, pitch demand (angle input)
        yaw_rate: float | None = None
        body_rates: np.ndarray | None = None
        thrust_direct: float | None = None
        climb: float | None = None
        alt_hold = False

        if mode in ("GUIDED", "GUIDED_NOGPS") and self._guided == "angle":
            cmd = self._angle_cmd
            timeout = self.params["GUID_TIMEOUT"]
            if cmd is None or self.time - self._angle_cmd_t > timeout:
                # no message for GUID_TIMEOUT: level, zero yaw rate, climb rate 0 (no message)
                attitude, yaw_rate, climb = (0.0, 0.0), 0.0, 0.0
                if cmd is not None and cmd.get("timed_out") is not True:
                    cmd["timed_out"] = True
                    self._count("guid_timeout")
            else:
                if cmd["attitude"] is not None:
                    attitude = (float(cmd["attitude"][0]), float(cmd["attitude"][1]))
                    yaw_target = float(cmd["attitude"][2])
                    yaw_rate = (
                        float(cmd["rates"][2])
                        if cmd["use_rates"]
                        else self._yaw_to(yaw_target, x, h)
                    )
                else:
                    body_rates = cmd["rates"]
                if cmd["use_thrust"]:
                    thrust_direct = cmd["thrust"]
                else:
                    climb = cmd["climb"]
            if self.land_complete and (
                (thrust_direct is not None and thrust_direct <= 0.0)
                or (climb is not None and climb <= 0.0)
            ):
                want_spin = False  # zero thrust / no climb on the ground: ground idle
        elif mode in ("GUIDED", "LOITER", "POSHOLD", "BRAKE", "RTL", "ALT_HOLD"):
            # no pilot: sticks centred. ALT_HOLD levels, the others hold position; RTL is
            # not flown home (landerd never asks for it), it holds like BRAKE
            if mode == "ALT_HOLD":
                attitude, yaw_rate = (0.0, 0.0), 0.0
            else:
                attitude, yaw_rate = self._hold_xy_attitude(x, h)
            if self._guided == "takeoff" and mode == "GUIDED" and self._takeoff_alt is not None:
                climb = None
                self._z_target = self._z_target if self._z_target is not None else x[2]
                speed_up = self.params["WPNAV_SPEED_UP"] / 100.0
                remaining = self._takeoff_alt - self._z_target
                step = min(speed_up * h, max(remaining, 0.0))
                self._z_target += step
                if self._takeoff_alt - x[2] < 0.1 and not self.land_complete:
                    self._guided = "hold"
                    self._takeoff_alt = None
                alt_hold = True
            else:
                alt_hold = True
                if self.land_complete:
                    want_spin = False  # holding on the ground: no takeoff without a command
        elif mode == "LAND":
            if self.position_ok():
                attitude, yaw_rate = self._hold_xy_attitude(x, h)
            else:
                attitude, yaw_rate = (0.0, 0.0), 0.0
            height = x[2] - self._ground_z
            low = self.params["LAND_ALT_LOW"] / 100.0
            fast = self.params["LAND_SPEED_HIGH"] or self.params["WPNAV_SPEED_DN"]
            speed = self.params["LAND_SPEED"] / 100.0 if height < low else fast / 100.0
            climb = -abs(speed)
            if self.land_complete:
                want_spin = False
        else:  # STABILIZE / ACRO without a pilot: level, throttle stick at minimum
            attitude, yaw_rate = (0.0, 0.0), 0.0
            thrust_direct = 0.0
            want_spin = False

        # spool: ground idle <-> throttle unlimited over MOT_SPOOL_TIME
        spool_time = max(self.params["MOT_SPOOL_TIME"], 1e-3)
        if want_spin:
            self._spool = min(1.0, self._spool + h / spool_time)
        else:
            self._spool = max(0.0, self._spool - h / spool_time)

        rates = self._attitude_controller(x, h, attitude, yaw_rate, body_rates)

        # vertical
        lifting_off = self.land_complete and want_spin and thrust_direct is None
        if lifting_off:
            # ArduCopter: zero throttle until spooled up, then the z controller starts from
            # zero throttle (its integrator at -hover), so liftoff takes about a second more
            throttle_in = 0.0
            self._z_active = False
            if self._spool >= 1.0:
                self.land_complete = False
                self._land_count = 0.0
        elif thrust_direct is not None:
            throttle_in = thrust_direct
            self._z_target = None
            self._z_active = False
        else:
            if not self._z_active:
                # AC_PosControl::init_z_controller: continue from the current throttle
                self._z_active = True
                self._thr_i = self._throttle_in - self.params["MOT_THST_HOVER"]
                self._vz_target, self._az_target = float(x[5]), 0.0
                self._zc_target = float(x[2])
            if alt_hold:
                if self._z_target is None:
                    self._z_target = float(x[2])
                    self._vz_target = float(x[5])
                climb_cmd = _sqrt_rate(
                    self._z_target - x[2], self.params["PSC_POSZ_P"], self._accel_z_max()
                )
                climb_cmd = min(max(climb_cmd, -self._speed_dn()), self._speed_up())
            else:
                self._z_target = None
                climb_cmd = float(climb if climb is not None else 0.0)
            throttle_in = self._vertical_controller(x, h, climb_cmd)

        if self.land_complete and not want_spin:
            self._z_active = False
        self._throttle_in = min(max(throttle_in, 0.0), 1.0)
        self._lower_limit = throttle_in <= 0.0
        out = self._throttle_in * self._boost(x)
        out = min(out, 1.0) * self._spool
        self._throttle_out = out
        if self.land_complete and (
            self._spool >= 1.0 and out > 0.5 * self.params["MOT_THST_HOVER"]
        ):
            self.land_complete = False  # takeoff detected
            self._land_count = 0.0
        if not self.land_complete and self._z_target is None and thrust_direct is None:
            self._learn_hover(x, h, climb)
        if self.land_complete and self._spool <= 0.0:
            self._reset_attitude_target(x)
            rates = np.zeros(3)
        return rates, out

    def _accel_z_max(self) -> float:
        return self.params["WPNAV_ACCEL_Z"] / 100.0

    def _speed_up(self) -> float:
        return self.params["WPNAV_SPEED_UP"] / 100.0

    def _speed_dn(self) -> float:
        return self.params["WPNAV_SPEED_DN"] / 100.0

    def _boost(self, x: np.ndarray) -> float:
        if int(self.params["ATC_ANGLE_BOOST"]) == 0:
            return 1.0
        cos_tilt = math.cos(x[6]) * math.cos(x[7])
        inverted = min(max(10.0 * cos_tilt, 0.0), 1.0)
        return inverted / min(max(cos_tilt, 0.1), 1.0)

    def _vertical_controller(self, x: np.ndarray, h: float, climb_cmd: float) -> float:
        """AC_PosControl z: climb target (accel-limited) -> accel target -> throttle (PI)."""
        a_max = self._accel_z_max()
        # kinematic shaping of the climb target with the acceleration limit
        dv = climb_cmd - self._vz_target
        a_wanted = min(max(dv * 5.0, -a_max), a_max)
        self._az_target = _shape(a_wanted, self._az_target, 10.0 * a_max, h, 0.0)
        self._vz_target += self._az_target * h
        if (dv > 0) != (climb_cmd - self._vz_target > 0):
            self._vz_target, self._az_target = climb_cmd, 0.0
        # set_pos_target_z_from_climb_rate: the position target follows the shaped climb
        # rate (not while the throttle is at a limit in that direction), PSC_POSZ_P on its error
        if not (self._lower_limit and self._vz_target < 0):
            self._zc_target += self._vz_target * h
        self._zc_target = min(max(self._zc_target, x[2] - 0.1), x[2] + 0.1)  # bounded error
        vel = self._vz_target + self.params["PSC_POSZ_P"] * (self._zc_target - x[2])
        accel = self._az_target + self.params["PSC_VELZ_P"] * (vel - x[5])
        hover = self.params["MOT_THST_HOVER"]
        err = accel - self._az_meas
        # ArduPilot's accel PID works in cm/s^2 and throttle/1000: P 0.5 -> 0.05 per m/s^2
        kp = self.params["PSC_ACCZ_P"] * 0.1
        ki = self.params["PSC_ACCZ_I"] * 0.1
        if not self.land_complete or climb_cmd > 0:
            self._thr_i = min(max(self._thr_i + ki * err * h, -0.8), 0.8)
        return hover * (1.0 + accel / GRAVITY) + kp * err + self._thr_i

    def _learn_hover(self, x: np.ndarray, h: float, climb: float | None) -> None:
        if int(self.params["MOT_HOVER_LEARN"]) == 0 or (climb is not None and climb != 0.0):
            return
        if abs(x[5]) > 0.6 or abs(x[6]) > math.radians(5) or abs(x[7]) > math.radians(5):
            return
        hover = self.params["MOT_THST_HOVER"]
        hover += h / (h + HOVER_LEARN_TC) * (self._throttle_out - hover)
        self.params.set("MOT_THST_HOVER", min(max(hover, 0.125), 0.6875))

    def _hold_xy_attitude(self, x: np.ndarray, h: float) -> tuple[tuple[float, float], float]:
        """Horizontal position hold: lean angles (FLU roll, pitch) and a yaw rate."""
        if not self.position_ok() or self._hold_xy is None:
            return (0.0, 0.0), self._yaw_to(self._hold_yaw, x, h)
        p = self.params
        accel_max = p["WPNAV_ACCEL"] / 100.0 * 2.0
        v_cmd = p["PSC_POSXY_P"] * (self._hold_xy - x[0:2])
        speed = float(np.linalg.norm(v_cmd))
        v_max = p["WPNAV_SPEED"] / 100.0
        if speed > v_max:
            v_cmd *= v_max / speed
        a = p["PSC_VELXY_P"] * (v_cmd - x[3:5])
        norm = float(np.linalg.norm(a))
        if norm > accel_max:
            a *= accel_max / norm
        yaw = x[8]
        a_fwd = math.cos(yaw) * a[0] + math.sin(yaw) * a[1]
        a_left = -math.sin(yaw) * a[0] + math.cos(yaw) * a[1]
        lim = math.radians(p["ANGLE_MAX"] / 100.0)
        pitch = min(max(math.atan2(a_fwd, GRAVITY), -lim), lim)
        roll = min(max(math.atan2(-a_left * math.cos(pitch), GRAVITY), -lim), lim)
        return (roll, pitch), self._yaw_to(self._hold_yaw, x, h)

    def _yaw_to(self, yaw_target: float, x: np.ndarray, h: float) -> float:
        _, _, yaw_t = euler_from_matrix(self._r_target)
        err = float(wrap_angle(yaw_target - yaw_t))
        slew = math.radians(self.params["ATC_SLEW_YAW"] / 100.0)
        return min(
            max(_sqrt_rate(err, self.params["ATC_ANG_YAW_P"], self._accel_max(2)), -slew), slew
        )

    def _accel_max(self, axis: int) -> float:
        key = ("ATC_ACCEL_R_MAX", "ATC_ACCEL_P_MAX", "ATC_ACCEL_Y_MAX")[axis]
        return math.radians(self.params[key] / 100.0)

    def _reset_attitude_target(self, x: np.ndarray) -> None:
        self._r_target = rotation_matrix(*x[6:9])
        self._w_target = np.zeros(3)
        self._hold_yaw = float(x[8])

    def _attitude_controller(
        self,
        x: np.ndarray,
        h: float,
        attitude: tuple[float, float] | None,
        yaw_rate: float | None,
        body_rates: np.ndarray | None,
    ) -> np.ndarray:
        """AC_AttitudeControl: shaped target attitude + rate feed-forward -> body rates (FLU)."""
        tc = self.params["ATC_INPUT_TC"]
        acc = [self._accel_max(i) for i in range(3)]
        w_t = self._w_target.tolist()
        r_t: Mat = self._r_target.tolist()
        if body_rates is not None:
            desired = [float(v) for v in body_rates]
            # body-rate input: acceleration-limited (ArduPilot's input_rate_bf_roll_pitch_yaw)
        else:
            roll_d, pitch_d = attitude if attitude is not None else (0.0, 0.0)
            roll_t, pitch_t = _roll_pitch(r_t)
            roll_rate = _sqrt_rate(roll_d - roll_t, 1.0 / tc, acc[0])
            pitch_rate = _sqrt_rate(pitch_d - pitch_t, 1.0 / tc, acc[1])
            yr = 0.0 if yaw_rate is None else yaw_rate
            # Euler rates -> body rates (FLU, R = Rz Ry Rx)
            cr, sr = math.cos(roll_t), math.sin(roll_t)
            cp, sp = math.cos(pitch_t), math.sin(pitch_t)
            desired = [
                roll_rate - sp * yr,
                cr * pitch_rate + sr * cp * yr,
                -sr * pitch_rate + cr * cp * yr,
            ]
        w_t = [_shape(desired[i], w_t[i], acc[i], h, 0.0) for i in range(3)]
        r_t = _matmul(r_t, _from_rotvec([w_t[0] * h, w_t[1] * h, w_t[2] * h]))
        # attitude error in the body frame -> rate correction (ATC_ANG_*_P)
        r_now = _rotation(float(x[6]), float(x[7]), float(x[8]))
        err = _rotvec(_matmul_t(r_now, r_t))
        p = self.params
        kp = (p["ATC_ANG_RLL_P"], p["ATC_ANG_PIT_P"], p["ATC_ANG_YAW_P"])
        # keep the target within reach (ArduPilot limits the attitude error it accumulates)
        angle = math.sqrt(err[0] * err[0] + err[1] * err[1] + err[2] * err[2])
        if angle > math.radians(30):
            f = math.radians(30) / angle
            err = [f * e for e in err]
            r_t = _matmul(r_now, _from_rotvec(err))
        self._w_target = np.array(w_t)
        self._r_target = np.array(r_t)
        return np.array([w_t[i] + kp[i] * err[i] for i in range(3)])

    # ---------------------------------------------------------------- land detector

    def _update_land_detector(self, x: np.ndarray, h: float) -> None:
        if not self.armed or self.land_complete:
            self._land_count = 0.0
            return
        descent_low = abs(x[5]) < 1.0
        accel_still = abs(self._az_meas) < 1.0
        if self._lower_limit and descent_low and accel_still:
            self._land_count += h
            if self._land_count >= LAND_DETECTOR_TRIGGER:
                self.land_complete = True
                self._spool_down = True
                self._ground_z = float(x[2])
        else:
            self._land_count = 0.0

    def _auto_disarm(self, h: float) -> None:
        if not self.armed:
            return
        if self.mode == "LAND" and self.land_complete and self._spool <= 0.0:
            self._do_disarm()  # LAND: disarm once the motors are at ground idle
            return
        delay = self.params["DISARM_DELAY"]
        # ArduCopter's auto_disarm_check: landed with the RC throttle at zero (SITL's RC3 is
        # 1000) for DISARM_DELAY, counted from arming; only flying resets it
        if delay > 0 and self.land_complete:
            self._disarm_timer += h
            if self._disarm_timer >= delay:
                self._do_disarm()
        else:
            self._disarm_timer = 0.0
