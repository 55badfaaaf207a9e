"""The stand-in's navigation, as ArduCopter's EKF3 behaves to a companion: the origin
(SET_GPS_GLOBAL_ORIGIN), external navigation from ODOMETRY (its frame offset becomes the
estimate's error), the simulated GPS, home, position_ok(), the EKF flags and the EKF failsafe.

A mixin of :class:`landerd.sim.autopilot.ArduCopterStandIn`, kept apart so that what the
estimate knows, and when, can be read on its own.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from landerd.io.frames import euler_enu_from_ned_quaternion, ned_to_enu
from landerd.types import wrap_angle

EXTNAV_TIMEOUT = 7.0  # s without ODOMETRY until the EKF loses horizontal position (recording C)
EKF_FAILSAFE_DELAY = 0.9  # s after that until the EKF failsafe acts (recording C: +7.99 s)

# EKF_STATUS_REPORT flags as the real EKF3 reports them
EKF_UNINITIALIZED = 0x0400
EKF_ATTITUDE_ONLY = 0x00A7  # attitude, velocities, vertical position, constant-position mode
EKF_GOOD = 0x033F
EKF_HORIZ_LOST = 0x0025


class NavigationMixin:
    """The simulated EKF: origin, external navigation or GPS, home, failsafe."""

    def _on_set_gps_global_origin(self, msg: Any, link: int | None) -> None:
        if self.time < self.boot.ekf_init or self.ekf_origin is not None:
            self._count("origin_ignored")  # real EKF3: ignored before it exists (recording C)
            return
        self._announce_boot()
        self.ekf_origin = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        self._origin_set()

    def _origin_set(self) -> None:
        self.statustext(6, "EKF3 IMU0 origin set")
        self.statustext(6, "EKF3 IMU1 origin set")
        self._send(self._gps_global_origin())
        self.statustext(6, f"Field Elevation Set: {round(self.ekf_origin[2]):d}m")
        if not self.home_set and not self.armed:
            self._set_home()  # recording A: HOME_POSITION came with the origin

    def _on_odometry(self, msg: Any, link: int | None) -> None:
        if msg.frame_id != mavlink.MAV_FRAME_LOCAL_FRD or msg.child_frame_id not in (
            mavlink.MAV_FRAME_BODY_FRD,
        ):
            self._count("odometry_frame_refused")
            return
        if not self._uses_extnav():
            self._count("odometry_unused")  # VISO_TYPE 0 or EK3 sources not 6
            return
        pos = np.array([msg.x, msg.y, msg.z], dtype=float)
        q = np.array(msg.q, dtype=float)
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(q)) and np.linalg.norm(q) > 0.5):
            self._count("odometry_bad")
            return
        x = self.world.truth
        # the EKF follows the mocap frame: any offset between mocap and truth becomes its error
        err = ned_to_enu(pos) - x[0:3]
        yaw_err = float(wrap_angle(euler_enu_from_ned_quaternion(q)[2] - x[8]))
        fresh = self.time - self._last_odometry > 1.0
        k = 1.0 if fresh else 0.1
        self._odom_offset += k * (err - self._odom_offset)
        self._odom_yaw_offset += k * float(wrap_angle(yaw_err - self._odom_yaw_offset))
        self._last_odometry = self.time
        if self.ekf_origin is not None and self._first_odometry_after_origin is None:
            self._first_odometry_after_origin = self.time

    # ------------------------------------------------------------------- navigation

    def _uses_extnav(self) -> bool:
        p = self.params
        return int(p["VISO_TYPE"]) > 0 and int(p["EK3_SRC1_POSXY"]) == 6

    def _uses_gps(self) -> bool:
        p = self.params
        return (
            int(p["EK3_SRC1_POSXY"]) == 3
            and int(p["GPS1_TYPE"]) > 0
            and int(p["SIM_GPS1_ENABLE"]) > 0
        )

    def position_ok(self) -> bool:
        """The EKF has a horizontal position (ArduCopter's position_ok())."""
        if self.time < self.boot.attitude or self.ekf_origin is None:
            return False
        if self._uses_extnav():
            first = self._first_odometry_after_origin
            if first is None or self.time - first < self.boot.extnav_settle:
                return False
            return self.time - self._last_odometry < EXTNAV_TIMEOUT
        if self._uses_gps():
            return self.time >= self.boot.gps_fix
        return False

    def _estimate(self) -> np.ndarray:
        """The EKF's 12-state (world frame): truth plus the mocap frame's offset."""
        x = self.world.truth
        if self._uses_extnav():
            x[0:3] += self._odom_offset
            x[8] = float(wrap_angle(x[8] + self._odom_yaw_offset))
        return x

    def _update_navigation(self) -> None:
        t = self.time
        if t >= self.boot.ekf_init:
            self._announce_boot()
        if self._uses_gps() and self.ekf_origin is None and t >= self.boot.gps_fix:
            self.ekf_origin = self._sim_origin
            self._origin_set()
            self.statustext(6, "EKF3 IMU0 is using GPS")
        if self._uses_extnav():
            fresh = t - self._last_odometry < EXTNAV_TIMEOUT
            if not self._extnav_in_use and self.position_ok():
                self._extnav_in_use = True
                self._horiz_lost_at = None
                self.statustext(6, "EKF3 IMU0 is using external nav data")
                if self.ekf_failsafe:
                    self.ekf_failsafe = False
                    self.statustext(6, "EKF Failsafe Cleared")
            elif self._extnav_in_use and not fresh:
                self._extnav_in_use = False
                self._horiz_lost_at = t
                self._first_odometry_after_origin = None
            if (
                self._horiz_lost_at is not None
                and not self.ekf_failsafe
                and t - self._horiz_lost_at >= EKF_FAILSAFE_DELAY
                and self.armed
                and int(self.params["FS_EKF_ACTION"]) > 0
            ):
                self.ekf_failsafe = True
                self.statustext(2, "EKF variance")
                self.statustext(2, "EKF Failsafe: changed to LAND Mode")
                self._enter_mode("LAND")
        if self.position_ok() and not self.home_set and not self.armed:
            self._set_home()
        self._update_prearm()

    def _announce_boot(self) -> None:
        if not self._announced_boot:
            self._announced_boot = True
            self.statustext(6, "EKF3 IMU0 initialised")
            self.statustext(6, "EKF3 IMU1 initialised")
            self.statustext(6, "AHRS: EKF3 active")

    def _set_home(self) -> None:
        self.home_set = True
        self._send(self._home_position())

    def ekf_flags(self) -> int:
        if self.time < self.boot.ekf_init:
            return EKF_UNINITIALIZED
        if self.time < self.boot.attitude:
            return 0
        if self.position_ok():
            return EKF_GOOD
        if self._horiz_lost_at is not None:
            return EKF_HORIZ_LOST
        return EKF_ATTITUDE_ONLY
