"""An ArduCopter stand-in: a MAVLink 2 vehicle flying the simulated world like ArduCopter 4.7.

Everything here was checked against recordings of a real ArduCopter 4.7-dev SITL
(../shared/reference/ardupilot-sitl, summarised in tests/sim/test_fidelity.py): custom modes,
COMMAND_ACK for every command, parameters, arming refusals and their STATUSTEXTs, the 2 s arming
delay, SET_ATTITUDE_TARGET (type_mask rules, climb-rate vs thrust-as-thrust, angle boost,
GUID_TIMEOUT), LAND (descent, land detector, auto-disarm), external navigation (ODOMETRY +
SET_GPS_GLOBAL_ORIGIN) and telemetry at requested rates.

:class:`ArduCopterStandIn` is the vehicle: a plain object that takes pymavlink messages in
(:meth:`handle`), advances in simulated time (:meth:`step`, which also steps the world) and
hands out the messages it sends (:meth:`drain`). Its concerns live beside it, as mixins:
what it reports in ``autopilot_telemetry.py``, power-on to armed (``BootTimes``, the pre-arm
checks) in ``autopilot_arming.py``, the simulated EKF in ``autopilot_navigation.py``, the
attitude, position and vertical loops in ``autopilot_control.py``; its mode sets are
``autopilot_modes.py``, its parameters ``autopilot_params.py``. Sockets and pacing live in
``landerd/sim/mavlink_server.py``. The world is anything with the World API
(``command_rates``, ``arm``, ``disarm``, ``step``, ``truth``, ``t``, ``imu()``).

Frames: the world is ENU/FLU; MAVLink is NED/FRD. Every conversion goes through the functions of
``landerd/io/frames.py``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from landerd.io.frames import euler_enu_from_ned_quaternion, frd_to_flu
from landerd.io.mavlink_codec import FORCE_DISARM_MAGIC
from landerd.sim.ardupilot_motors import MotorCurve
from landerd.sim.autopilot_arming import (
    ARMING_DELAY,
    FORCE_ARM_MAGIC,
    PREARM_CHECK_PERIOD,
    PREARM_REPORT_PERIOD,
    ArmingMixin,
    BootTimes,
)
from landerd.sim.autopilot_control import ControlMixin
from landerd.sim.autopilot_modes import FLYABLE_MODES, MODE_NAMES, MODES, POSITION_MODES
from landerd.sim.autopilot_navigation import NavigationMixin
from landerd.sim.autopilot_params import ParamTable
from landerd.sim.autopilot_telemetry import TelemetryMixin
from landerd.types import LandedState, euler_from_matrix, rotation_matrix

# SET_ATTITUDE_TARGET type_mask bits
_IGNORE_ROLL_RATE, _IGNORE_PITCH_RATE, _IGNORE_YAW_RATE = 1, 2, 4
_IGNORE_THROTTLE, _IGNORE_ATTITUDE = 64, 128
_RATE_BITS = _IGNORE_ROLL_RATE | _IGNORE_PITCH_RATE | _IGNORE_YAW_RATE

# streams of REQUEST_DATA_STREAM (legacy) -> messages, as ArduPilot groups them
_DATA_STREAMS: dict[int, tuple[int, ...]] = {
    1: (mavlink.MAVLINK_MSG_ID_SYS_STATUS, mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT),  # RAW_SENS
    2: (mavlink.MAVLINK_MSG_ID_SYS_STATUS, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE),  # EXT_STAT
    6: (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT),
    10: (mavlink.MAVLINK_MSG_ID_ATTITUDE,),  # EXTRA1
    11: (mavlink.MAVLINK_MSG_ID_VFR_HUD,),  # EXTRA2
    12: (mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT,),  # EXTRA3
}


class WorldLike(Protocol):
    """The simulator's World as the stand-in uses it."""

    t: float

    @property
    def truth(self) -> np.ndarray: ...

    def command_rates(self, body_rates_flu: np.ndarray, throttle: float) -> None: ...

    def arm(self) -> None: ...

    def disarm(self) -> None: ...

    def step(self, dt: float) -> None: ...

    def accelerometer(self) -> np.ndarray: ...


IDLE_LOOP_DT = 0.02  # s, the loop step while disarmed on the ground (ATTITUDE's 50 Hz)


class ArduCopterStandIn(TelemetryMixin, ArmingMixin, NavigationMixin, ControlMixin):
    """The vehicle: ArduCopter's behaviour on a world, in simulated time."""

    def __init__(
        self,
        world: WorldLike,
        params: dict[str, float] | None = None,
        *,
        hover_throttle: float | None = None,
        loop_rate: float = 400.0,
        boot: BootTimes | None = None,
        origin: tuple[float, float, float] | None = None,
        wall_time: Callable[[], float] | None = None,
    ) -> None:
        """``hover_throttle``: MOT_THST_HOVER the airframe was tuned to (a parameter file
        wins); ``origin``: (lat deg, lon deg, alt m) of the simulated GPS home."""
        self.world = world
        overrides = dict(params or {})
        if hover_throttle is None:
            hover_throttle = getattr(world, "hover_throttle", None)
        if hover_throttle is not None and "MOT_THST_HOVER" not in overrides:
            overrides["MOT_THST_HOVER"] = float(hover_throttle)
        self.params = ParamTable(overrides)
        self.dt = 1.0 / loop_rate
        self.boot = boot or BootTimes()
        self._boot_t = float(world.t)
        self._wall_time = wall_time
        self._out: list[tuple[int | None, Any]] = []
        self.counters: dict[str, int] = {}

        p = self.params
        self._sim_origin = origin or (p["SIM_OPOS_LAT"], p["SIM_OPOS_LNG"], p["SIM_OPOS_ALT"])
        self.mode = "STABILIZE"
        self.armed = False
        self.armed_at = -1e9
        self.land_complete = True
        self.system_status = mavlink.MAV_STATE_BOOT
        self._status_texts_sent: set[str] = set()

        # navigation (the simulated EKF)
        self.ekf_origin: tuple[float, float, float] | None = None  # lat, lon, alt (m)
        self.home_set = False
        self._last_odometry = -1e9
        self._first_odometry_after_origin: float | None = None
        self._odom_offset = np.zeros(3)  # EKF position error: mocap frame vs truth
        self._odom_yaw_offset = 0.0
        self._extnav_in_use = False
        self._horiz_lost_at: float | None = None
        self.ekf_failsafe = False

        # control state
        x = world.truth
        self._r_target = rotation_matrix(*x[6:9])  # attitude target, body FLU -> world ENU
        self._w_target = np.zeros(3)  # shaped body-rate target, FLU
        self._guided: str = "hold"  # "hold" | "angle" | "takeoff"
        self._angle_cmd: dict[str, Any] | None = None  # last SET_ATTITUDE_TARGET, decoded
        self._angle_cmd_t = -1e9
        self._hold_xy: np.ndarray | None = None
        self._hold_yaw = float(x[8])
        self._z_target: float | None = None
        self._vz_target = 0.0
        self._az_target = 0.0
        self._thr_i = 0.0
        self._z_active = False  # the z controller runs (else: thrust as thrust, or landed)
        self._zc_target = float(x[2])  # its position target
        self._az_meas = 0.0
        self._vz_prev = float(x[5])
        self._throttle_out = 0.0  # boosted throttle sent to the world
        self._throttle_in = 0.0  # pre-boost (ATTITUDE_TARGET.thrust)
        self._spool = 0.0  # 0 = ground idle, 1 = throttle unlimited
        self._lower_limit = False
        self._land_count = 0.0
        self._spool_down = False
        self._disarm_timer = 0.0
        self._takeoff_alt: float | None = None
        self._ground_z = float(x[2])
        self.motor_curve = MotorCurve.from_params(p)

        # telemetry
        self._intervals: dict[int, float] = {}  # msg id -> s
        self._next_due: dict[int, float] = {}
        self._next_heartbeat = self.time
        self._announced_boot = False
        self._reset_prearm()

    # ------------------------------------------------------------------------ clocks

    @property
    def time(self) -> float:
        """Simulated time since boot (time_boot_ms / 1000)."""
        return float(self.world.t) - self._boot_t

    def _time_boot_ms(self) -> int:
        return round(self.time * 1000.0) & 0xFFFFFFFF

    def _time_usec(self) -> int:
        return round(self.time * 1e6)

    def _count(self, key: str) -> None:
        self.counters[key] = self.counters.get(key, 0) + 1

    # ---------------------------------------------------------------------- outputs

    def drain(self) -> list[tuple[int | None, Any]]:
        """Messages to send: (link id, or None for every link; pymavlink message)."""
        out, self._out = self._out, []
        return out

    def _send(self, msg: Any, link: int | None = None) -> None:
        self._out.append((link, msg))

    def statustext(self, severity: int, text: str) -> None:
        self._send(mavlink.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0))

    def _ack(self, command: int, result: int, link: int | None, msg: Any) -> None:
        self._send(
            mavlink.MAVLink_command_ack_message(
                command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            ),
            link,
        )

    # ------------------------------------------------------------------------ inputs

    def handle(self, msg: Any, link: int | None = None) -> None:
        """One received MAVLink message (pymavlink object). Never raises on bad content."""
        name = msg.get_type()
        handler = getattr(self, f"_on_{name.lower()}", None)
        if handler is None:
            return
        target = getattr(msg, "target_system", 0)
        if target not in (0, 1):
            return
        try:
            handler(msg, link)
        except (ValueError, TypeError, OverflowError, ZeroDivisionError) as exc:
            self._count(f"bad_{name.lower()}")
            self._count(type(exc).__name__)

    def _on_heartbeat(self, msg: Any, link: int | None) -> None:
        return  # GCS heartbeats: FS_GCS_ENABLE is 0 by default

    def _on_command_long(self, msg: Any, link: int | None) -> None:
        args = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._ack(msg.command, self._safe_command(msg.command, args, link, msg), link, msg)

    def _on_command_int(self, msg: Any, link: int | None) -> None:
        args = [msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z]
        self._ack(msg.command, self._safe_command(msg.command, args, link, msg), link, msg)

    def _safe_command(self, command: int, a: list[float], link: int | None, msg: Any) -> int:
        """Every command gets an ack: a parameter that cannot be used (NaN...) is DENIED."""
        try:
            return self._command(command, a, link, msg)
        except (ValueError, TypeError, OverflowError):
            self._count("command_bad_params")
            return mavlink.MAV_RESULT_DENIED

    def _on_set_mode(self, msg: Any, link: int | None) -> None:
        result = self._set_mode(int(msg.custom_mode))
        self._ack(mavlink.MAVLINK_MSG_ID_SET_MODE, result, link, msg)

    def _on_param_request_read(self, msg: Any, link: int | None) -> None:
        name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
        name = name.rstrip("\x00")
        if msg.param_index >= 0:
            name = self.params.name_at(msg.param_index) or ""
        if name in self.params:
            self._send(self._param_value(name), link)
        else:
            self._count("param_unknown")

    def _on_param_request_list(self, msg: Any, link: int | None) -> None:
        for name in self.params.names:
            self._send(self._param_value(name), link)

    def _on_param_set(self, msg: Any, link: int | None) -> None:
        name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
        name = name.rstrip("\x00")
        if not self.params.set(name, msg.param_value):
            self._count("param_set_refused")
            return
        if name.startswith("MOT_"):
            self.motor_curve = MotorCurve.from_params(self.params)
        self._send(self._param_value(name))  # ArduPilot echoes a change on every link

    def _param_value(self, name: str) -> Any:
        return mavlink.MAVLink_param_value_message(
            name.encode(),
            self.params[name],
            self.params.type_of(name),
            len(self.params),
            self.params.index_of(name),
        )

    def _on_set_attitude_target(self, msg: Any, link: int | None) -> None:
        if self.mode not in ("GUIDED", "GUIDED_NOGPS"):
            self._count("attitude_target_ignored_mode")
            return
        mask = int(msg.type_mask)
        rate_bits = mask & _RATE_BITS
        if mask & _IGNORE_THROTTLE or rate_bits not in (0, _RATE_BITS):
            # ArduCopter: mode_guided.init(true): back to position/velocity hold, no message
            self._count("attitude_target_rejected")
            self._enter_hold()
            return
        use_rates = rate_bits == 0
        use_attitude = not (mask & _IGNORE_ATTITUDE)
        q = np.array(msg.q, dtype=float)
        if use_attitude and not (np.all(np.isfinite(q)) and np.linalg.norm(q) > 0.5):
            return
        rates = np.array([msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate], float)
        if not (np.all(np.isfinite(rates)) and math.isfinite(msg.thrust)):
            return
        use_thrust = bool(int(self.params["GUID_OPTIONS"]) & 8)
        thrust = min(max(float(msg.thrust), 0.0), 1.0)
        if use_thrust:
            climb = 0.0
        elif thrust >= 0.5:
            climb = (thrust - 0.5) * 2.0 * self.params["WPNAV_SPEED_UP"] / 100.0
        else:
            climb = -(0.5 - thrust) * 2.0 * self.params["WPNAV_SPEED_DN"] / 100.0
        self._angle_cmd = {
            "rates": frd_to_flu(rates) if use_rates else np.zeros(3),
            "use_rates": use_rates,
            "attitude": euler_enu_from_ned_quaternion(q) if use_attitude else None,
            "use_thrust": use_thrust,
            "thrust": thrust,
            "climb": climb,
        }
        self._angle_cmd_t = self.time
        if self._guided != "angle":
            self._guided = "angle"
            self._z_target = None

    def _on_timesync(self, msg: Any, link: int | None) -> None:
        if msg.tc1 == 0:
            now_ns = int(self.time * 1e9)
            self._send(mavlink.MAVLink_timesync_message(now_ns, msg.ts1, 0, 0), link)

    # ---------------------------------------------------------------------- commands

    def _command(self, command: int, a: list[float], link: int | None, msg: Any) -> int:
        m = mavlink
        if command == m.MAV_CMD_DO_SET_MODE:
            if not int(a[0]) & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return m.MAV_RESULT_UNSUPPORTED
            return self._set_mode(int(a[1]))
        if command == m.MAV_CMD_COMPONENT_ARM_DISARM:
            if a[0] == 1.0:
                return self._arm(force=int(a[1]) == FORCE_ARM_MAGIC)
            if a[0] == 0.0:
                return self._disarm(force=int(a[1]) == FORCE_DISARM_MAGIC)
            return m.MAV_RESULT_DENIED
        if command == m.MAV_CMD_NAV_TAKEOFF:
            return self._takeoff(float(a[6]))
        if command == m.MAV_CMD_NAV_LAND:
            return self._set_mode(MODES["LAND"])
        if command == m.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._set_mode(MODES["RTL"])
        if command == m.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(int(a[0]), float(a[1]))
        if command == m.MAV_CMD_GET_MESSAGE_INTERVAL:
            us = self._intervals.get(int(a[0]))
            self._send(m.MAVLink_message_interval_message(int(a[0]), int(us * 1e6) if us else 0))
            return m.MAV_RESULT_ACCEPTED
        if command == m.MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(int(a[0]), link)
        if command == m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send(self._autopilot_version(), link)
            return m.MAV_RESULT_ACCEPTED
        if command == m.MAV_CMD_GET_HOME_POSITION:
            if not self.home_set:
                return m.MAV_RESULT_FAILED
            self._send(self._home_position(), link)
            return m.MAV_RESULT_ACCEPTED
        if command == m.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            if int(a[0]) != 1:
                return m.MAV_RESULT_UNSUPPORTED  # only "reboot the autopilot"
            if self.armed:
                return m.MAV_RESULT_FAILED  # ArduPilot refuses to reboot while armed
            self._reboot()
            return m.MAV_RESULT_ACCEPTED
        if command == m.MAV_CMD_RUN_PREARM_CHECKS:
            return self._run_prearm_checks()
        if command == m.MAV_CMD_DO_SET_HOME:
            return m.MAV_RESULT_ACCEPTED if self.home_set else m.MAV_RESULT_FAILED
        self._count("command_unsupported")
        return m.MAV_RESULT_UNSUPPORTED

    def start_in_flight(self, powered_on_for: float = 60.0) -> None:
        """A vehicle found flying (the simulator's airborne start): powered on
        ``powered_on_for`` s ago, its EKF on external navigation with an origin and home, armed
        in GUIDED and holding where it is (position and altitude), the motors at hover."""
        self._boot_t = float(self.world.t) - powered_on_for
        now = self.time
        self._announced_boot = True
        self._imu_agree_since = {"accel": now - powered_on_for, "gyro": now - powered_on_for}
        self._next_prearm_check = math.floor(now) + PREARM_CHECK_PERIOD
        self._next_prearm_report = now + PREARM_REPORT_PERIOD
        self.prearm_healthy = True
        if self.ekf_origin is None:
            self.ekf_origin = self._sim_origin
        self.home_set = True
        self._first_odometry_after_origin = now - powered_on_for
        self._last_odometry = now
        self._extnav_in_use = self._uses_extnav()
        self._next_heartbeat = now
        self._next_due = {k: now for k in self._next_due}
        self.mode = "GUIDED"
        self.armed = True
        self.armed_at = now - powered_on_for
        self.land_complete = False
        self._spool = 1.0
        self._thr_i = 0.0
        self._z_active = False
        self._throttle_in = self._throttle_out = float(self.params["MOT_THST_HOVER"])
        self._ground_z = float(getattr(self.world, "ground_rest_z", 0.0))
        self._enter_hold()
        self._hold_xy = self._estimate()[0:2].copy()  # it hovers: no stopping distance
        self.world.arm()
        start_hovering = getattr(self.world, "start_hovering", None)
        if start_hovering is not None:
            start_hovering()
        self._update_status()

    def _reboot(self) -> None:
        """Start over as after power-up: parameters kept, navigation and streams forgotten."""
        self._boot_t = float(self.world.t)
        self.mode = "STABILIZE"
        self.system_status = mavlink.MAV_STATE_BOOT
        self.ekf_origin = None
        self.home_set = False
        self._last_odometry = -1e9
        self._first_odometry_after_origin = None
        self._extnav_in_use = False
        self._horiz_lost_at = None
        self.ekf_failsafe = False
        self._announced_boot = False
        self._reset_prearm()
        self._intervals.clear()
        self._next_due.clear()
        self._next_heartbeat = 0.0

    def _set_interval(self, msg_id: int, interval_us: float) -> int:
        if interval_us < 0:
            self._intervals.pop(msg_id, None)
        elif interval_us == 0:
            self._intervals.pop(msg_id, None)  # default rate: no stream on this port
        else:
            self._intervals[msg_id] = max(interval_us * 1e-6, self.dt)
            self._next_due[msg_id] = self.time
        return mavlink.MAV_RESULT_ACCEPTED

    def _on_request_data_stream(self, msg: Any, link: int | None) -> None:
        ids: tuple[int, ...] = ()
        if msg.req_stream_id == 0:
            ids = tuple({i for group in _DATA_STREAMS.values() for i in group})
        else:
            ids = _DATA_STREAMS.get(msg.req_stream_id, ())
        rate = float(msg.req_message_rate)
        for msg_id in ids:
            self._set_interval(msg_id, 1e6 / rate if (msg.start_stop and rate > 0) else -1)

    def _request_message(self, msg_id: int, link: int | None) -> int:
        m = mavlink
        if msg_id == m.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self._send(self._autopilot_version(), link)
        elif msg_id == m.MAVLINK_MSG_ID_HOME_POSITION and self.home_set:
            self._send(self._home_position(), link)
        elif msg_id == m.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN and self.ekf_origin is not None:
            self._send(self._gps_global_origin(), link)
        else:
            builder = self._stream_builders().get(msg_id)
            if builder is None:
                return m.MAV_RESULT_FAILED
            built = builder()
            if built is None:
                return m.MAV_RESULT_FAILED
            self._send(built, link)
        return m.MAV_RESULT_ACCEPTED

    def _set_mode(self, number: int) -> int:
        name = MODE_NAMES.get(number)
        if name is None or name not in FLYABLE_MODES:
            return mavlink.MAV_RESULT_FAILED
        if self.armed and name in POSITION_MODES and not self.position_ok():
            self.statustext(2, f"Mode change failed: {name} requires position")
            return mavlink.MAV_RESULT_FAILED
        if name != self.mode:
            self._enter_mode(name)
        return mavlink.MAV_RESULT_ACCEPTED

    def _enter_mode(self, name: str) -> None:
        self.mode = name
        self._angle_cmd = None
        self._takeoff_alt = None
        self._z_target = None
        if name in ("GUIDED", "LOITER", "POSHOLD", "BRAKE", "RTL", "ALT_HOLD"):
            self._enter_hold()
        elif name == "GUIDED_NOGPS":
            self._guided = "angle"
            self._angle_cmd = None
        self._hold_yaw = float(self._estimate()[8])

    def _enter_hold(self) -> None:
        """Position (or, without one, attitude + altitude) hold from the stopping point."""
        x = self._estimate()
        self._guided = "hold"
        self._angle_cmd = None
        self._z_target = None
        self._hold_yaw = float(x[8])
        v = x[3:5]
        speed = float(np.linalg.norm(v))
        brake = max(self.params["WPNAV_ACCEL"] / 100.0, 0.1)
        self._hold_xy = x[0:2] + v * (speed / (2.0 * brake))

    def _takeoff(self, altitude: float) -> int:
        if self.mode != "GUIDED" or not self.armed or not self.land_complete:
            return mavlink.MAV_RESULT_FAILED
        if not math.isfinite(altitude) or altitude <= 0:
            return mavlink.MAV_RESULT_FAILED
        self._guided = "takeoff"
        self._takeoff_alt = self._ground_z + altitude
        self._angle_cmd = None
        x = self._estimate()
        self._hold_xy = x[0:2].copy()
        self._hold_yaw = float(x[8])
        return mavlink.MAV_RESULT_ACCEPTED

    # ---------------------------------------------------------------------- stepping

    def step(self, duration: float) -> None:
        """Advance ``duration`` seconds of simulated time in control-loop steps."""
        end = self.world.t + duration
        while self.world.t < end - 1e-9:
            # disarmed and at rest nothing moves but the clock: the loop runs at the fastest
            # stream's rate then (the world still integrates at its own physics rate)
            idle = not self.armed and self._spool <= 0.0 and self._at_rest()
            h = min(IDLE_LOOP_DT if idle else self.dt, end - self.world.t)
            self._loop(h)
            self.world.step(h)
            self._emit_due()

    def _at_rest(self) -> bool:
        return getattr(self.world, "contact", "air") != "air"

    def _loop(self, h: float) -> None:
        self._update_navigation()
        x = self._estimate()
        self._az_meas += min(1.0, h * 2 * math.pi * 20.0) * (
            (x[5] - self._vz_prev) / h - self._az_meas
        )
        self._vz_prev = float(x[5])
        rates, throttle = self._control(x, h)
        self._update_land_detector(x, h)
        self._auto_disarm(h)
        if self.armed:
            self.world.command_rates(rates, throttle)
        self._update_status()

    def _update_status(self) -> None:
        if self.time < self.boot.standby:
            status = mavlink.MAV_STATE_BOOT
        elif self.ekf_failsafe:
            status = mavlink.MAV_STATE_CRITICAL
        elif self.armed and not self.land_complete:
            status = mavlink.MAV_STATE_ACTIVE
        else:
            status = mavlink.MAV_STATE_STANDBY
        self.system_status = status

    def custom_mode(self) -> int:
        return MODES[self.mode]

    def in_arming_delay(self) -> bool:
        return self.armed and self.time - self.armed_at < ARMING_DELAY

    def attitude_target_euler(self) -> np.ndarray:
        return np.array(euler_from_matrix(self._r_target))

    def landed_state(self) -> LandedState:
        if not self.armed or self.land_complete:
            return LandedState.ON_GROUND
        if self.mode == "LAND":
            return LandedState.LANDING
        if self._guided == "takeoff" and self._takeoff_alt is not None:
            return LandedState.TAKEOFF
        return LandedState.IN_AIR
