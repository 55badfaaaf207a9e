"""From power-on to armed: when the simulated autopilot gets there (:class:`BootTimes`),
ArduCopter's pre-arm checks (at 1 Hz into SYS_STATUS's bit, as "PreArm: ..." texts, on
RUN_PREARM_CHECKS) and arming / disarming.

A mixin of :class:`landerd.sim.autopilot.ArduCopterStandIn`, kept apart so that the arming
sequence, checked against recordings A, C and D, can be read on its own.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from landerd.sim.autopilot_modes import ARMABLE_MODES, POSITION_MODES

FORCE_ARM_MAGIC = 2989
ARMING_DELAY = 2.0  # s, ArduCopter's ARMING_DELAY_SEC: motors stay at PWM min after arming
PREARM_CHECK_PERIOD = 1.0  # s, ArduPilot evaluates its pre-arm checks at 1 Hz (SYS_STATUS bit)
PREARM_REPORT_PERIOD = 30.0  # s between "PreArm: ..." reports while failing (recording A)


@dataclass(frozen=True)
class BootTimes:
    """When the simulated autopilot gets there, s after power-on.

    The defaults are what a real ArduCopter 4.7-dev SITL with two IMUs showed on external
    navigation (../shared/reference/ardupilot-sitl, recordings C and D; boot_ms): STANDBY at
    2-2.9 s, "EKF3 IMU0 initialised" at 4.4 / 3.9 s, "is using external nav data" at 5.6 / 5.0 s,
    "Arm: Accels inconsistent" until ~13 s, "Arm: Gyros inconsistent" until ~23 s, the pre-arm bit
    healthy from 23.5 / 23.0 s. :meth:`long_ago` is a vehicle powered on long before: every
    timer has run out (the EKF still needs its origin and ODOMETRY).
    """

    standby: float = 2.5  # system_status BOOT -> STANDBY
    ekf_init: float = 4.4  # "EKF3 IMU0 initialised"; origin accepted from here on
    attitude: float = 5.5  # tilt and yaw aligned: EKF flags 0x00a7
    gps_fix: float = 10.0  # simulated GPS usable (only when navigating by GPS)
    extnav_settle: float = 0.5  # ODOMETRY needed this long (after the origin) before it is used
    imus_agree: float = 2.5  # the IMUs agree from here on (warmed up)
    # ArduPilot (AP_Arming::ins_accels_consistent / ins_gyros_consistent): with more than one
    # IMU each kind must agree for 10 s in a row; the gyros are only looked at once the accels
    # pass, so the two waits follow each other
    imu_consistent_for: float = 10.0

    @classmethod
    def long_ago(cls) -> BootTimes:
        return cls(standby=0.0, ekf_init=0.0, attitude=0.0, gps_fix=0.0, imus_agree=0.0,
                   imu_consistent_for=0.0)  # fmt: skip


class ArmingMixin:
    """Arming, disarming and the pre-arm checks."""

    def _arm(self, force: bool) -> int:
        if self.armed:
            return mavlink.MAV_RESULT_ACCEPTED
        failures = [] if force else self._arm_failures()
        if failures:
            for text in failures:
                self.statustext(2, f"Arm: {text}")
            return mavlink.MAV_RESULT_FAILED
        self.armed = True
        self.armed_at = self.time
        self.land_complete = True
        self._spool = 0.0
        self._thr_i = 0.0
        self._disarm_timer = 0.0
        self._ground_z = float(self._estimate()[2])
        if self.mode == "GUIDED":
            self._enter_hold()
        self.world.arm()
        self.statustext(6, "Arming motors")
        if not self.home_set and self.position_ok():
            self._set_home()
        return mavlink.MAV_RESULT_ACCEPTED

    def _arm_failures(self) -> list[str]:
        """What ARM is refused for: the mode, then the pre-arm checks."""
        if self.mode not in ARMABLE_MODES:
            return ["Mode not armable"]
        return self._prearm_failures()

    def _prearm_failures(self) -> list[str]:
        """ArduCopter's pre-arm checks now, in its order (recording A at 5.03 s: "Need Alt
        Estimate", "Accels inconsistent", "EKF attitude is bad", "AHRS: waiting for home").
        Running them moves the IMU-consistency clocks, as ArduPilot's do."""
        if int(self.params["ARMING_CHECK"]) == 0:
            return [] if (self.mode not in POSITION_MODES or self.position_ok()) else [
                "Need Position Estimate"
            ]  # fmt: skip
        failures = []
        aligned = self.time >= self.boot.attitude
        if not aligned:
            failures.append("Need Alt Estimate")
        imus = self._imu_failure()
        if imus:
            failures.append(imus)
        if not aligned:
            failures.append("EKF attitude is bad")
        if not aligned or not self.home_set:
            failures.append("AHRS: waiting for home")
        elif self.mode in POSITION_MODES and not self.position_ok():
            failures.append("Need Position Estimate")
        return failures

    def _imu_failure(self) -> str:
        """AP_Arming's IMU consistency: each kind must agree for ``imu_consistent_for`` s in a
        row (only with more than one IMU); the gyros are checked once the accels pass."""
        t = self.time
        several = int(self.params["SIM_IMU_COUNT"]) > 1
        for kind in ("accel", "gyro"):
            if t < self.boot.imus_agree:
                self._imu_agree_since[kind] = None
                return f"{kind.capitalize()}s inconsistent"
            since = self._imu_agree_since[kind]
            if since is None:
                since = self._imu_agree_since[kind] = t
            if several and t - since < self.boot.imu_consistent_for:
                return f"{kind.capitalize()}s inconsistent"
        return ""

    def _reset_prearm(self) -> None:
        self._imu_agree_since: dict[str, float | None] = {"accel": None, "gyro": None}
        self._next_prearm_check = PREARM_CHECK_PERIOD
        self._next_prearm_report = PREARM_REPORT_PERIOD  # recording A: first at 30.4 s
        self.prearm_healthy = False  # the newest 1 Hz verdict (SYS_STATUS's pre-arm bit)

    def _update_prearm(self) -> None:
        """The 1 Hz pre-arm checks while disarmed: SYS_STATUS's bit, and the first failure as
        "PreArm: ..." every 30 s while they fail."""
        t = self.time
        if self.armed or t + 1e-9 < self._next_prearm_check:
            return
        self._next_prearm_check += PREARM_CHECK_PERIOD
        failures = self._prearm_failures()
        self.prearm_healthy = not failures
        if failures and t + 1e-9 >= self._next_prearm_report:
            self._next_prearm_report = t + PREARM_REPORT_PERIOD
            self.statustext(2, f"PreArm: {failures[0]}")

    def _run_prearm_checks(self) -> int:
        """MAV_CMD_RUN_PREARM_CHECKS: every failing check said as "PreArm: ..." now."""
        if self.armed:
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        failures = self._prearm_failures()
        self.prearm_healthy = not failures
        for text in failures:
            self.statustext(2, f"PreArm: {text}")
        return mavlink.MAV_RESULT_ACCEPTED

    def _disarm(self, force: bool) -> int:
        if not self.armed:
            return mavlink.MAV_RESULT_ACCEPTED
        if not force and not self.land_complete:
            return mavlink.MAV_RESULT_FAILED  # recording A: no STATUSTEXT, stays armed
        self._do_disarm()
        return mavlink.MAV_RESULT_ACCEPTED

    def _do_disarm(self) -> None:
        self.armed = False
        self.world.disarm()
        self.statustext(6, "Disarming motors")
        self._spool = 0.0
        self._throttle_out = self._throttle_in = 0.0
        self._spool_down = False
        self.land_complete = True  # ArduCopter sets land_complete on disarm
        self._takeoff_alt = None
