"""The MAVLink vocabulary and pure codecs (the simulator's autopilot uses these too).

ArduCopter modes, SET_ATTITUDE_TARGET / ODOMETRY / ATTITUDE / LOCAL_POSITION_NED both ways, and
the signing key file. Codecs build or read pymavlink message objects of the MAVLink 2
ardupilotmega dialect, convert frames only through ``frames.py`` and do no I/O.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from landerd.io.frames import (
    enu_to_ned,
    euler_enu_from_ned_quaternion,
    euler_enu_to_ned,
    euler_ned_to_enu,
    flu_to_frd,
    frd_to_flu,
    ned_to_enu,
    quaternion_ned_from_enu_euler,
)
from landerd.types import Pose, Setpoint, matrix_from_quaternion

# ArduCopter custom_mode numbers (ArduCopter/mode.h, Mode::Number).
COPTER_MODES: dict[str, int] = {
    "STABILIZE": 0,
    "ACRO": 1,
    "ALT_HOLD": 2,
    "AUTO": 3,
    "GUIDED": 4,
    "LOITER": 5,
    "RTL": 6,
    "CIRCLE": 7,
    "LAND": 9,
    "DRIFT": 11,
    "SPORT": 13,
    "FLIP": 14,
    "AUTOTUNE": 15,
    "POSHOLD": 16,
    "BRAKE": 17,
    "THROW": 18,
    "AVOID_ADSB": 19,
    "GUIDED_NOGPS": 20,
    "SMART_RTL": 21,
    "FLOWHOLD": 22,
    "FOLLOW": 23,
    "ZIGZAG": 24,
    "SYSTEMID": 25,
    "AUTOROTATE": 26,
    "AUTO_RTL": 27,
    "TURTLE": 28,
}
COPTER_MODE_NAMES: dict[int, str] = {v: k for k, v in COPTER_MODES.items()}

# SET_ATTITUDE_TARGET type_mask: only ATTITUDE_IGNORE (bit 7) set = body rates + thrust used.
# ArduCopter wants the three rate-ignore bits all clear (or all set) and THROTTLE_IGNORE clear;
# recording A shows 129 and 192 dropping it into its own position hold.
TYPE_MASK_BODY_RATES = 0x80
FORCE_DISARM_MAGIC = 21196  # COMPONENT_ARM_DISARM param2: disarm even in flight
IDENTITY_QUATERNION = (1.0, 0.0, 0.0, 0.0)
_NAN21 = [math.nan] + [0.0] * 20  # covariance "unknown" (first element NaN), as recording C sent

MAV_RESULT_NAMES: dict[int, str] = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
}


_HIGHRES_ACCEL = 0x07  # HIGHRES_IMU.fields_updated: xacc, yacc, zacc
_HIGHRES_ACCEL_GYRO = 0x3F  # and the three gyro axes


def mode_name(custom_mode: int) -> str:
    """ArduCopter mode name for a HEARTBEAT custom_mode (``MODE_<n>`` when unknown)."""
    return COPTER_MODE_NAMES.get(int(custom_mode), f"MODE_{int(custom_mode)}")


def heartbeat_state(msg: Any) -> tuple[str, bool]:
    """(mode name, armed) from an autopilot HEARTBEAT."""
    armed = bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
    if not msg.base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return "UNKNOWN", armed
    return mode_name(msg.custom_mode), armed


def encode_setpoint(
    setpoint: Setpoint, time_boot_ms: int, target_system: int = 1, target_component: int = 1
) -> Any:
    """SET_ATTITUDE_TARGET: FLU body rates -> FRD, thrust = thrust_norm clipped to [0, 1]."""
    p, q, r = flu_to_frd(setpoint.body_rates)
    thrust = min(1.0, max(0.0, float(setpoint.thrust_norm)))
    return mavlink2.MAVLink_set_attitude_target_message(
        int(time_boot_ms) & 0xFFFFFFFF,
        target_system,
        target_component,
        TYPE_MASK_BODY_RATES,
        IDENTITY_QUATERNION,
        float(p),
        float(q),
        float(r),
        thrust,
    )


def decode_setpoint(msg: Any) -> tuple[np.ndarray, float, int]:
    """(body rates FLU, thrust, type_mask) of a SET_ATTITUDE_TARGET (the autopilot's side)."""
    rates = frd_to_flu([msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate])
    return rates, float(msg.thrust), int(msg.type_mask)


def encode_odometry(
    pose: Pose,
    velocity_world: np.ndarray | None,
    time_usec: int,
    reset_counter: int = 0,
) -> Any:
    """ODOMETRY for ArduPilot external navigation (frame LOCAL_FRD 20, child BODY_FRD 12).

    Position NED from the world origin, attitude FRD-in-NED, velocity in the body frame (as
    ArduPilot's handle_odometry rotates it by q). This is the layout recording C armed and flew
    with. ``velocity_world=None`` sends NaN velocity: ArduPilot 4.7 passes the velocity to the
    EKF without a NaN check, so give the estimate whenever there is one. Rates go as NaN
    (unknown; ArduPilot ignores them), covariances as "unknown" (first element NaN) so that
    VISO_POS_M_NSE / VISO_VEL_M_NSE apply.
    """
    n, e, d = enu_to_ned(pose.position)
    q = quaternion_ned_from_enu_euler(pose.euler)
    if velocity_world is None:
        vel_body = np.full(3, math.nan)
    else:
        r_ned = matrix_from_quaternion(q)
        vel_body = r_ned.T @ enu_to_ned(velocity_world)
    return mavlink2.MAVLink_odometry_message(
        int(time_usec),
        mavlink2.MAV_FRAME_LOCAL_FRD,
        mavlink2.MAV_FRAME_BODY_FRD,
        float(n),
        float(e),
        float(d),
        [float(c) for c in q],
        float(vel_body[0]),
        float(vel_body[1]),
        float(vel_body[2]),
        math.nan,
        math.nan,
        math.nan,
        _NAN21,
        _NAN21,
        int(reset_counter) & 0xFF,
        mavlink2.MAV_ESTIMATOR_TYPE_VISION,
        100,
    )


def decode_odometry(msg: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(position world, euler world, velocity world or None) of an ODOMETRY (20/12)."""
    position = ned_to_enu([msg.x, msg.y, msg.z])
    euler = euler_enu_from_ned_quaternion(np.asarray(msg.q, dtype=float))
    vel_body = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
    if not np.all(np.isfinite(vel_body)):
        return position, euler, None
    vel_ned = matrix_from_quaternion(np.asarray(msg.q, dtype=float)) @ vel_body
    return position, euler, ned_to_enu(vel_ned)


def encode_attitude(time_boot_ms: int, euler_world: np.ndarray, rates_flu: np.ndarray) -> Any:
    """ATTITUDE (FRD in NED) from world euler and FLU body rates (the autopilot's side)."""
    roll, pitch, yaw = euler_enu_to_ned(euler_world)
    p, q, r = flu_to_frd(rates_flu)
    return mavlink2.MAVLink_attitude_message(
        int(time_boot_ms) & 0xFFFFFFFF, roll, pitch, yaw, float(p), float(q), float(r)
    )


def decode_attitude(msg: Any) -> tuple[np.ndarray, np.ndarray]:
    """(euler world/FLU, body rates FLU) of an ATTITUDE."""
    euler = euler_ned_to_enu([msg.roll, msg.pitch, msg.yaw])
    rates = frd_to_flu([msg.rollspeed, msg.pitchspeed, msg.yawspeed])
    return euler, rates


def encode_highres_imu(time_usec: int, specific_force_flu: np.ndarray, gyro_flu: np.ndarray) -> Any:
    """HIGHRES_IMU (body FRD, m/s^2 and rad/s, as ArduPilot's ins.get_accel / get_gyro: at rest
    zacc = -g) from FLU specific force and rates (the autopilot's side); accel and gyro only."""
    ax, ay, az = flu_to_frd(specific_force_flu)
    gx, gy, gz = flu_to_frd(gyro_flu)
    return mavlink2.MAVLink_highres_imu_message(
        int(time_usec), float(ax), float(ay), float(az), float(gx), float(gy), float(gz),
        0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, _HIGHRES_ACCEL_GYRO,
    )  # fmt: skip


def decode_highres_imu(msg: Any) -> np.ndarray | None:
    """The specific force (body FLU, m/s^2) of a HIGHRES_IMU; None if its accelerometer fields
    are not marked updated or not finite."""
    if int(msg.fields_updated) & _HIGHRES_ACCEL != _HIGHRES_ACCEL:
        return None
    force = frd_to_flu([msg.xacc, msg.yacc, msg.zacc])
    return force if np.all(np.isfinite(force)) else None


def encode_local_position(
    time_boot_ms: int, position_world: np.ndarray, velocity_world: np.ndarray
) -> Any:
    """LOCAL_POSITION_NED from world position and velocity (the autopilot's side)."""
    n, e, d = enu_to_ned(position_world)
    vn, ve, vd = enu_to_ned(velocity_world)
    return mavlink2.MAVLink_local_position_ned_message(
        int(time_boot_ms) & 0xFFFFFFFF, n, e, d, vn, ve, vd
    )


def decode_local_position(msg: Any) -> tuple[np.ndarray, np.ndarray]:
    """(position world, velocity world) of a LOCAL_POSITION_NED."""
    return ned_to_enu([msg.x, msg.y, msg.z]), ned_to_enu([msg.vx, msg.vy, msg.vz])


def load_signing_key(path: str | Path) -> bytes:
    """A MAVLink 2 signing key file: exactly 32 raw bytes, or 64 hex digits (whitespace ok).

    Make one with ``python -c "import os;print(os.urandom(32).hex())" > key``; the autopilot
    must hold the same key (MAVProxy ``signing key``, Mission Planner, or SETUP_SIGNING).
    """
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the signing key: {exc.strerror}") from None
    if len(raw) == 32:
        return raw
    text = raw.decode("ascii", errors="replace").strip()
    try:
        key = bytes.fromhex("".join(text.split()))
    except ValueError:
        key = b""
    if len(key) != 32:
        raise ValueError(f"{path}: a signing key is 32 raw bytes or 64 hex digits")
    return key
