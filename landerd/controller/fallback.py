"""What flies when the NMPC has no answer: the previous plan shifted, then a hover controller.

Both are solver-free and cheap. The shifted plan replays the last usable solution from the
stage that corresponds to now, so a single late or failed solve changes nothing the vehicle
feels. When the plan is too old, :func:`hover_command` holds a point with a PD law on the
estimate (the disturbance estimate feeds forward, so it holds without offset as well) and turns
the wanted force into the same body-rate + thrust setpoint the NMPC sends. The PD law is a
velocity loop around a capped position loop: it never closes faster than
``fallback_speed_max``, so a far point is flown to at walking pace (the caller picks the point:
the pilot gives a point along the way around the poles). Without a position
(own pose lost) it only levels the vehicle at hover thrust, on the autopilot's attitude.
"""

from __future__ import annotations

import math

import numpy as np

from landerd.config import MissionConfig, VehicleConfig
from landerd.types import GRAVITY, Solution, wrap_angle


def shifted_solution(solution: Solution, k: int) -> Solution | None:
    """The plan ``solution`` advanced by ``k`` stages (None when it has run out)."""
    n = len(solution.u_pred)
    if k <= 0:
        return solution
    if k >= n:
        return None
    x_pred = np.concatenate([solution.x_pred[k:], np.repeat(solution.x_pred[-1:], k, axis=0)])
    u_pred = np.concatenate([solution.u_pred[k:], np.repeat(solution.u_pred[-1:], k, axis=0)])
    return Solution(
        u0=u_pred[0].copy(),
        x_pred=x_pred,
        u_pred=u_pred,
        status=solution.status,
        iterations=0,
        solve_time=0.0,
        slack_max=solution.slack_max,
        box_slack=solution.box_slack,
        solver=f"{solution.solver}+shift{k}",
    )


def hover_command(
    x: np.ndarray,
    target: np.ndarray | None,
    yaw_ref: float,
    vehicle: VehicleConfig,
    gains: MissionConfig,
    disturbance: np.ndarray | None = None,
    thrust_scale: float = 1.0,
) -> tuple[np.ndarray, float]:
    """Body rates (FLU, rad/s) and collective thrust (N) that hold ``target`` (None: level)."""
    d = np.zeros(3) if disturbance is None else np.asarray(disturbance, dtype=float)
    if target is None:
        a_des = np.zeros(3)
    else:
        # kp e - kd v = kd (v_cmd - v) with v_cmd = (kp / kd) e, capped in speed
        v_cmd = (gains.fallback_kp / gains.fallback_kd) * (np.asarray(target) - x[0:3])
        speed = float(np.linalg.norm(v_cmd))
        if speed > gains.fallback_speed_max:
            v_cmd = v_cmd * (gains.fallback_speed_max / speed)
        a_des = gains.fallback_kd * (v_cmd - x[3:6])
    a_des = a_des - d
    # limit the tilt the horizontal demand asks for
    a_h = a_des[0:2]
    lim = (GRAVITY + a_des[2]) * math.tan(gains.fallback_tilt_max)
    norm_h = float(np.linalg.norm(a_h))
    if norm_h > max(lim, 0.0):
        a_des[0:2] = a_h * max(lim, 0.0) / norm_h
    force = vehicle.mass * (a_des + np.array([0.0, 0.0, GRAVITY]))
    if force[2] < 0.1 * vehicle.mass * GRAVITY:
        force[2] = 0.1 * vehicle.mass * GRAVITY  # never ask to fall upside down
    zb = force / np.linalg.norm(force)
    roll, pitch, yaw = float(x[6]), float(x[7]), float(x[8])
    cy, sy = math.cos(yaw), math.sin(yaw)
    # desired body z in the yawed frame: [sin p cos r, -sin r, cos p cos r]
    zx = cy * zb[0] + sy * zb[1]
    zy = -sy * zb[0] + cy * zb[1]
    roll_des = math.asin(max(-1.0, min(1.0, -zy)))
    pitch_des = math.atan2(zx, zb[2])
    err = np.array([roll_des - roll, pitch_des - pitch, float(wrap_angle(yaw_ref - yaw))])
    rates = gains.fallback_attitude_gain * err
    rates[2] = gains.fallback_yaw_gain * err[2]
    # thrust along the body z the vehicle has now, ground effect ignored (it only helps)
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    bz = np.array([cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr])
    thrust = float(force @ bz) / max(thrust_scale, 0.1)
    thrust = min(max(thrust, 0.0), 4.0 * vehicle.thrust_max)
    return rates, thrust
