"""The ArduCopter stand-in flown in the same process, on the simulated clock.

The landing bench must meet ArduPilot as the daemon does: body-rate input integrated into an
attitude target, acceleration limits, thrust-as-thrust, GUID_TIMEOUT, LAND and its land
detector. So the bench does not model any of that itself: it hands the daemon's own MAVLink
frames (built by the codecs of ``landerd.io.mavlink_codec``) to :class:`ArduCopterStandIn` as
parsed messages, and reads the stand-in's telemetry back through the same codecs. No sockets, no
wall clock: ``advance(dt)`` steps the stand-in, which steps the world.

The vehicle boots from power-on (``landerd.sim.autopilot_arming.BootTimes``: the EKF after ~5 s, the
IMU-consistency pre-arm checks after ~23 s), as the daemon meets it; the telemetry carries
SYS_STATUS's pre-arm bit and ArduPilot's newest "PreArm:" / "Arm:" text (``Telemetry.prearm_ok``,
``prearm_reason``) and :meth:`InProcessAutopilot.carry_out` returns the autopilot's answer to a
command (COMMAND_ACK and the texts that came with it), so the caller can hand an ARM refusal to
``Pilot.arm_result`` as the daemon does.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from landerd.io.mavlink import CommandResult
from landerd.io.mavlink_codec import (
    COPTER_MODES,
    decode_attitude,
    decode_highres_imu,
    encode_odometry,
    encode_setpoint,
    heartbeat_state,
)
from landerd.sim.autopilot import ArduCopterStandIn
from landerd.sim.autopilot_arming import BootTimes
from landerd.sim.autopilot_params import SITL_PARAMS, load_parm_file
from landerd.types import ARMING_TEXT_PREFIXES, Action, LandedState, Pose, Setpoint, Telemetry

FORCE_DISARM = 21196
_STREAMS = {  # what the daemon's link asks for (Hz; landerd.config.LinkConfig's defaults)
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 50.0,
    mavlink.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
}
_PREARM_BIT = mavlink.MAV_SYS_STATUS_PREARM_CHECK
_ORIGIN_RESEND = 2.0  # s, until GPS_GLOBAL_ORIGIN comes back (the daemon's link does the same)
_TRANSIENT = (mavlink.MAV_RESULT_FAILED, mavlink.MAV_RESULT_TEMPORARILY_REJECTED)
_COMMAND_NAMES = {
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: "ARM_DISARM",
    mavlink.MAV_CMD_DO_SET_MODE: "SET_MODE",
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: "SET_MESSAGE_INTERVAL",
}
_RESULT_NAMES = {k: v.name for k, v in mavlink.enums["MAV_RESULT"].items()}


class InProcessAutopilot:
    """Drive an :class:`ArduCopterStandIn` with the daemon's frames, in simulated time."""

    def __init__(
        self,
        world: Any,
        params: dict[str, float] | None = None,
        odometry_rate: float = 40.0,
        hover_throttle: float | None = None,
        boot: BootTimes | None = None,
    ) -> None:
        """``boot``: when the vehicle gets there after power-on (default: real ArduCopter's)."""
        table = load_parm_file(SITL_PARAMS)
        table.update(params or {})
        self.vehicle = ArduCopterStandIn(world, table, hover_throttle=hover_throttle, boot=boot)
        self.world = world
        self._tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
        self._rx_vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self._odometry_period = 1.0 / odometry_rate
        self._next_odometry = -math.inf
        self._origin_sent_t: float | None = None
        self._origin_ack = False
        self.prearm_ok: bool | None = None
        self.prearm_reason = ""
        self._acks: list[Any] = []
        self._texts: list[str] = []
        self.mode = "UNKNOWN"
        self.armed = False
        self.landed = LandedState.UNDEFINED
        self._euler: np.ndarray | None = None
        self._rates: np.ndarray | None = None
        self._attitude_t: float | None = None
        self._specific_force: np.ndarray | None = None
        self._imu_t: float | None = None
        # the link's delay to the autopilot (serial, scheduling): setpoints wait in order
        self._command_delay = float(world.scenario.truth.command_delay)
        self._in_flight: deque[tuple[float, Any]] = deque()
        for msg_id, hz in _STREAMS.items():
            self._command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)

    @property
    def hover_throttle(self) -> float:
        """MOT_THST_HOVER as the autopilot reports it (what the daemon reads at connect)."""
        return float(self.vehicle.params["MOT_THST_HOVER"])

    # ----------------------------------------------------------------- what we send

    def forward_pose(self, pose: Pose, velocity: np.ndarray | None) -> None:
        """ODOMETRY at the daemon's forwarding rate (the origin once, as the daemon does)."""
        now = self.vehicle.time
        if not self._origin_ack and (
            self._origin_sent_t is None or now - self._origin_sent_t >= _ORIGIN_RESEND
        ):
            self._send(
                mavlink.MAVLink_set_gps_global_origin_message(1, -353632621, 1491652374, 584090, 0)
            )
            self._origin_sent_t = now
        if now < self._next_odometry:
            return
        self._next_odometry = now + self._odometry_period
        self._send(encode_odometry(pose, velocity, int(now * 1e6)))

    def send_setpoint(self, setpoint: Setpoint) -> None:
        msg = encode_setpoint(setpoint, int(self.vehicle.time * 1000))
        if self._command_delay <= 0.0:
            self._send(msg)
        else:
            self._in_flight.append((float(self.world.t) + self._command_delay, msg))

    def carry_out(self, action: Action) -> CommandResult | None:
        """An action of the control step, as the daemon's link sends it; the autopilot's
        answer (None for an action that is no command)."""
        if action is Action.ARM:
            return self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if action is Action.DISARM:
            return self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        if action is Action.FORCE_DISARM:
            return self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE_DISARM)
        if action is Action.SET_MODE_GUIDED:
            return self._set_mode("GUIDED")
        if action is Action.SET_MODE_LAND:
            return self._set_mode("LAND")
        if action is Action.SET_MODE_HOLD:
            return self._set_mode("BRAKE")
        return None

    # ------------------------------------------------------------ time and telemetry

    def advance(self, duration: float) -> None:
        """Step the vehicle (and the world) by ``duration`` s and read what it said; a delayed
        setpoint reaches it at its own instant."""
        end = float(self.world.t) + duration
        while self._in_flight and self._in_flight[0][0] <= end + 1e-9:
            due, msg = self._in_flight.popleft()
            if due > self.world.t:
                self.vehicle.step(due - float(self.world.t))
            self._send(msg)
        if end > self.world.t + 1e-12:
            self.vehicle.step(end - float(self.world.t))
        self._read()

    def telemetry(self) -> Telemetry:
        # stamped on the world's clock, the caller's (as the daemon's link stamps on its own): the
        # vehicle's time since boot runs ahead of it when it was powered on before the scenario
        return Telemetry(
            t=float(self.world.t),
            armed=self.armed,
            mode=self.mode,
            landed=self.landed,
            euler=None if self._euler is None else self._euler.copy(),
            body_rates=None if self._rates is None else self._rates.copy(),
            attitude_t=self._attitude_t,
            specific_force=None if self._specific_force is None else self._specific_force.copy(),
            imu_t=self._imu_t,
            prearm_ok=self.prearm_ok,
            prearm_reason=self.prearm_reason,
        )

    # -------------------------------------------------------------------- plumbing

    def _set_mode(self, name: str) -> CommandResult:
        return self._command(mavlink.MAV_CMD_DO_SET_MODE, 1, COPTER_MODES[name])

    def _command(self, command: int, *params: float) -> CommandResult:
        """Send a COMMAND_LONG; the stand-in answers at once: its ack and the arming texts
        that came with it (what the daemon's link collects for a refused ARM)."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        self._acks, self._texts = [], []
        self._send(mavlink.MAVLink_command_long_message(1, 1, command, 0, *p))
        self._read()
        name = _COMMAND_NAMES.get(command, str(command))
        result = next((int(m.result) for m in self._acks if m.command == command), None)
        if result is None:
            return CommandResult(False, name, None, reason="no COMMAND_ACK")
        ok = result == mavlink.MAV_RESULT_ACCEPTED
        texts = () if ok else tuple(t for t in self._texts if t.startswith(ARMING_TEXT_PREFIXES))
        return CommandResult(ok, name, result, texts, "" if ok else _RESULT_NAMES.get(result, ""))

    @staticmethod
    def transient(answer: CommandResult) -> bool:
        """A refusal that may pass (FAILED / TEMPORARILY_REJECTED, as ArduPilot's pre-arm)."""
        return answer.result in _TRANSIENT

    def _send(self, msg: Any) -> None:
        # Through bytes, so the stand-in sees exactly what the wire would carry.
        for parsed in self._rx_vehicle.parse_buffer(msg.pack(self._tx)) or []:
            self.vehicle.handle(parsed)

    def _read(self) -> None:
        for _link, msg in self.vehicle.drain():
            kind = msg.get_type()
            if kind == "HEARTBEAT":
                self.mode, self.armed = heartbeat_state(msg)
            elif kind == "ATTITUDE":
                self._euler, self._rates = decode_attitude(msg)
                self._attitude_t = float(self.world.t)
            elif kind == "HIGHRES_IMU":
                force = decode_highres_imu(msg)
                if force is not None:
                    self._specific_force, self._imu_t = force, float(self.world.t)
            elif kind == "EXTENDED_SYS_STATE":
                self.landed = LandedState(int(msg.landed_state))
            elif kind == "SYS_STATUS":
                if msg.onboard_control_sensors_present & _PREARM_BIT:
                    self.prearm_ok = bool(msg.onboard_control_sensors_health & _PREARM_BIT)
            elif kind == "STATUSTEXT":
                text = msg.text
                if text.startswith(ARMING_TEXT_PREFIXES):
                    self.prearm_reason = text
                self._texts.append(text)
            elif kind == "COMMAND_ACK":
                self._acks.append(msg)
            elif kind == "GPS_GLOBAL_ORIGIN":
                self._origin_ack = True
