"""The stand-in's telemetry: the messages it sends, built from its state (NED/FRD on the wire).

A mixin of :class:`landerd.sim.autopilot.ArduCopterStandIn`, kept apart so that the vehicle's
behaviour and the wire format of what it reports can each be read on their own. Frames go
through the functions of ``landerd/io/frames.py``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from landerd.io.frames import (
    enu_to_ned,
    euler_enu_to_ned,
    flu_to_frd,
    quaternion_ned_from_enu_euler,
)
from landerd.io.mavlink_codec import encode_highres_imu

# SYS_STATUS sensor bits (MAV_SYS_STATUS_SENSOR)
_SENSORS = 0x1 | 0x2 | 0x4 | 0x8 | 0x20 | 0x8000 | 0x200000  # gyro accel mag baro ... AHRS
_SENSOR_GPS = 0x20
_SENSOR_PREARM = 0x10000000


class TelemetryMixin:
    """Periodic streams at the requested intervals and the one-off messages."""

    def _emit_due(self) -> None:
        t = self.time
        if t >= self._next_heartbeat:
            self._next_heartbeat = t + 1.0
            self._send(self.heartbeat())
        builders = None  # built only when a stream is due (this runs at 400 Hz)
        for msg_id, interval in self._intervals.items():
            due = self._next_due.get(msg_id, t)
            if t + 1e-9 < due:
                continue
            self._next_due[msg_id] = max(due + interval, t)
            if builders is None:
                builders = self._stream_builders()
            builder = builders.get(msg_id)
            if builder is not None:
                built = builder()
                if built is not None:
                    self._send(built)

    def _stream_builders(self) -> dict[int, Callable[[], Any]]:
        m = mavlink
        return {
            m.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            m.MAVLINK_MSG_ID_ATTITUDE: self._attitude,
            m.MAVLINK_MSG_ID_HIGHRES_IMU: self._highres_imu,
            m.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self._attitude_quaternion,
            m.MAVLINK_MSG_ID_ATTITUDE_TARGET: self._attitude_target,
            m.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._local_position,
            m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._global_position,
            m.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._extended_sys_state,
            m.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            m.MAVLINK_MSG_ID_EKF_STATUS_REPORT: self._ekf_status,
            m.MAVLINK_MSG_ID_VFR_HUD: self._vfr_hud,
            m.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: self._servo_output,
            m.MAVLINK_MSG_ID_HOME_POSITION: lambda: (
                self._home_position() if self.home_set else None
            ),
        }

    def base_mode(self) -> int:
        m = mavlink
        base = (
            m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | m.MAV_MODE_FLAG_STABILIZE_ENABLED
            | m.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        )
        if self.armed:
            base |= m.MAV_MODE_FLAG_SAFETY_ARMED
        position_controller = self.mode in ("LOITER", "LAND", "POSHOLD", "BRAKE", "RTL") or (
            self.mode == "GUIDED" and self._guided != "angle"
        )
        if position_controller or self.system_status == m.MAV_STATE_BOOT:
            base |= m.MAV_MODE_FLAG_GUIDED_ENABLED  # bit 8: ArduCopter's position-control flag
        return base

    def heartbeat(self) -> Any:
        m = mavlink
        return m.MAVLink_heartbeat_message(
            m.MAV_TYPE_QUADROTOR,
            m.MAV_AUTOPILOT_ARDUPILOTMEGA,
            self.base_mode(),
            self.custom_mode(),
            self.system_status,
            3,
        )

    def _attitude(self) -> Any:
        x = self._estimate()
        roll, pitch, yaw = euler_enu_to_ned(x[6:9])
        p, q, r = flu_to_frd(x[9:12])
        return mavlink.MAVLink_attitude_message(self._time_boot_ms(), roll, pitch, yaw, p, q, r)

    def _highres_imu(self) -> Any:
        """The accelerometer as ArduPilot's INS has it (filtered, biased, noisy) and the gyro."""
        return encode_highres_imu(
            self._time_usec(), self.world.accelerometer(), self.world.truth[9:12]
        )

    def _attitude_quaternion(self) -> Any:
        x = self._estimate()
        q = quaternion_ned_from_enu_euler(x[6:9])
        p, qq, r = flu_to_frd(x[9:12])
        return mavlink.MAVLink_attitude_quaternion_message(
            self._time_boot_ms(), *q, p, qq, r, [0.0, 0.0, 0.0, 0.0]
        )

    def _attitude_target(self) -> Any:
        q = quaternion_ned_from_enu_euler(self.attitude_target_euler())
        p, qq, r = flu_to_frd(self._w_target)
        return mavlink.MAVLink_attitude_target_message(
            self._time_boot_ms(), 0, q, p, qq, r, self._throttle_in
        )

    def _local_position(self) -> Any:
        if not self.position_ok():
            return None
        x = self._estimate()
        n, e, d = enu_to_ned(x[0:3])
        vn, ve, vd = enu_to_ned(x[3:6])
        return mavlink.MAVLink_local_position_ned_message(self._time_boot_ms(), n, e, d, vn, ve, vd)

    def _global(self, ned: np.ndarray) -> tuple[int, int, int]:
        lat0, lon0, alt0 = self.ekf_origin or self._sim_origin
        lat = lat0 + math.degrees(ned[0] / 6378137.0)
        lon = lon0 + math.degrees(ned[1] / (6378137.0 * math.cos(math.radians(lat0))))
        return int(lat * 1e7), int(lon * 1e7), int((alt0 - ned[2]) * 1000)

    def _global_position(self) -> Any:
        if not self.position_ok():
            return None
        x = self._estimate()
        ned = enu_to_ned(x[0:3])
        lat, lon, alt = self._global(ned)
        v = enu_to_ned(x[3:6]) * 100.0
        hdg = int(math.degrees(euler_enu_to_ned(x[6:9])[2]) % 360.0 * 100)
        rel = int(-(ned[2] - enu_to_ned(np.array([0.0, 0.0, self._ground_z]))[2]) * 1000)
        return mavlink.MAVLink_global_position_int_message(
            self._time_boot_ms(), lat, lon, alt, rel, int(v[0]), int(v[1]), int(v[2]), hdg
        )

    def _home_position(self) -> Any:
        lat, lon, alt = self._global(np.zeros(3))
        return mavlink.MAVLink_home_position_message(
            lat, lon, alt, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, self._time_usec()
        )

    def _gps_global_origin(self) -> Any:
        lat, lon, alt = self.ekf_origin or self._sim_origin
        return mavlink.MAVLink_gps_global_origin_message(
            int(lat * 1e7), int(lon * 1e7), int(alt * 1000), self._time_usec()
        )

    def _extended_sys_state(self) -> Any:
        return mavlink.MAVLink_extended_sys_state_message(0, int(self.landed_state()))

    def _sys_status(self) -> Any:
        present = _SENSORS | (_SENSOR_GPS if self._uses_gps() else 0) | _SENSOR_PREARM
        health = _SENSORS | (_SENSOR_GPS if self.position_ok() and self._uses_gps() else 0)
        # the newest verdict of the 1 Hz checks, armed or not (recording D: the bit stayed
        # healthy through the flight; the checks do not run while armed)
        if self.prearm_healthy:
            health |= _SENSOR_PREARM
        return mavlink.MAVLink_sys_status_message(
            present, present, health, 0, 12600, -1, -1, 0, 0, 0, 0, 0, 0
        )

    def _ekf_status(self) -> Any:
        good = self.position_ok()
        pos_var = 0.005 if good else 0.0
        return mavlink.MAVLink_ekf_status_report_message(
            self.ekf_flags(), 0.003 if good else 0.0, pos_var, 0.01, 0.0, 0.0, 0.0
        )

    def _vfr_hud(self) -> Any:
        x = self._estimate()
        hdg = int(math.degrees(euler_enu_to_ned(x[6:9])[2]) % 360.0)
        speed = float(np.hypot(x[3], x[4]))
        return mavlink.MAVLink_vfr_hud_message(
            speed,
            speed,
            hdg,
            int(self._throttle_out * 100),
            float(x[2] - self._ground_z),
            float(x[5]),
        )

    def motor_pwm(self) -> int:
        """Collective motor PWM as ArduPilot outputs it (SERVO_OUTPUT_RAW)."""
        c = self.motor_curve
        if not self.armed or self.in_arming_delay():
            return int(c.pwm_min)
        if self._spool <= 0.0:
            return round(c.pwm_at_actuator(c.spin_arm))
        spin = c.spin_arm + (c.spin_min - c.spin_arm) * min(self._spool * 2.0, 1.0)
        if self._spool < 1.0:
            return round(c.pwm_at_actuator(spin))
        return round(c.pwm_from_thrust(self._throttle_out))

    def _servo_output(self) -> Any:
        pwm = self.motor_pwm()
        return mavlink.MAVLink_servo_output_raw_message(
            self._time_usec() & 0xFFFFFFFF, 0, pwm, pwm, pwm, pwm, 0, 0, 0, 0
        )

    def _autopilot_version(self) -> Any:
        m = mavlink
        caps = (
            m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | m.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            | m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | m.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | m.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        )
        version = (4 << 24) | (7 << 16) | (0 << 8) | m.FIRMWARE_VERSION_TYPE_DEV
        return m.MAVLink_autopilot_version_message(
            caps,
            version,
            0,
            0,
            0,
            list(b"90700977"),  # the git hash ArduPilot reports, as in recording A
            [0] * 8,
            [0] * 8,
            0x1209,
            0x5741,
            1,
            [0] * 18,
        )
