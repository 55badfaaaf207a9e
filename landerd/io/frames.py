"""The one place where landerd's world/FLU meets MAVLink's NED/FRD.

landerd's world is z up with x east and y north (ENU); MAVLink's local frame is NED.
Bodies: landerd FLU, MAVLink FRD. So

    n = y,  e = x,  d = -z                      (positions, velocities)
    x_frd = x_flu,  y_frd = -y_flu,  z_frd = -z_flu   (body vectors, body rates)

and for attitude R_ned_frd = T R_enu_flu F with T the ENU->NED axis swap and F = diag(1, -1, -1),
which works out to roll_frd = roll, pitch_frd = -pitch, yaw_ned = pi/2 - yaw (wrapped).
The MAVLink codecs (``mavlink_codec.py``) convert only through these functions, and the
simulator's autopilot mirrors MAVLink by calling them in reverse.
"""

from __future__ import annotations

import numpy as np

from landerd.types import (
    euler_from_matrix,
    matrix_from_quaternion,
    quaternion_from_matrix,
    rotation_matrix,
    wrap_angle,
)

_ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


def enu_to_ned(v: np.ndarray) -> np.ndarray:
    """World (ENU, z up) vector to NED."""
    v = np.asarray(v, dtype=float)
    return np.array([v[1], v[0], -v[2]])


def ned_to_enu(v: np.ndarray) -> np.ndarray:
    """NED vector to world (ENU, z up); the swap is its own inverse."""
    return enu_to_ned(v)


def flu_to_frd(v: np.ndarray) -> np.ndarray:
    """Body FLU vector (or body rates) to FRD."""
    v = np.asarray(v, dtype=float)
    return np.array([v[0], -v[1], -v[2]])


def frd_to_flu(v: np.ndarray) -> np.ndarray:
    """Body FRD vector (or body rates) to FLU; its own inverse."""
    return flu_to_frd(v)


def euler_enu_to_ned(euler: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) of FLU-in-ENU to (roll, pitch, yaw) of FRD-in-NED."""
    roll, pitch, yaw = (float(a) for a in euler)
    return np.array([roll, -pitch, float(wrap_angle(np.pi / 2 - yaw))])


def euler_ned_to_enu(euler: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) of FRD-in-NED to (roll, pitch, yaw) of FLU-in-ENU."""
    roll, pitch, yaw = (float(a) for a in euler)
    return np.array([roll, -pitch, float(wrap_angle(np.pi / 2 - yaw))])


def rotation_enu_to_ned(r_enu_flu: np.ndarray) -> np.ndarray:
    """Rotation matrix body->world from FLU/ENU to FRD/NED (the definition the Euler forms follow)."""
    return _ENU_TO_NED @ np.asarray(r_enu_flu) @ _FLU_TO_FRD


def quaternion_ned_from_enu_euler(euler: np.ndarray) -> np.ndarray:
    """MAVLink quaternion [w, x, y, z] (FRD body in NED) from a world (roll, pitch, yaw)."""
    r = rotation_enu_to_ned(rotation_matrix(*euler))
    return quaternion_from_matrix(r)


def euler_enu_from_ned_quaternion(q: np.ndarray) -> np.ndarray:
    """World (roll, pitch, yaw) from a MAVLink quaternion [w, x, y, z] (FRD body in NED)."""
    r_ned = matrix_from_quaternion(q)
    return euler_from_matrix(_ENU_TO_NED @ r_ned @ _FLU_TO_FRD)
