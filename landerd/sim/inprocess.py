"""The ArduCopter stand-in flown in the same process, on the simulated clock.

The landing bench must meet ArduPilot as the daemon does: body-rate input integrated into an
attitude target, acceleration limits, thrust-as-thrust, GUID_TIMEOUT, LAND and its land
detector. So the bench does not model any of that itself: it hands the daemon's own MAVLink
frames (built by the codecs of ``landerd.io.mavlink``) to :class:`ArduCopterStandIn` as parsed
messages, and reads the stand-in's telemetry back through the same codecs. No sockets, no wall
clock: ``advance(dt)`` steps the stand-in, which steps the world.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from landerd.io.mavlink import (
    COPTER_MODES,
    decode_attitude,
    encode_odometry,
    encode_setpoint,
    heartbeat_state,
)
from landerd.sim.autopilot import ArduCopterStandIn, BootTimes
from landerd.sim.autopilot_params import load_parm_file
from landerd.sim.sim_world_cmd import SITL_PARAMS
from landerd.types import Action, LandedState, Pose, Setpoint, Telemetry

FORCE_DISARM = 21196
# A vehicle that has been powered on for a while: the EKF takes ODOMETRY at once.
_BOOTED = BootTimes(ekf_init=0.0, attitude=0.0, gps_fix=0.0, extnav_settle=0.5)
_STREAMS = {  # what the daemon's link asks for (Hz)
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 50.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
}


class InProcessAutopilot:
    """Drive an :class:`ArduCopterStandIn` with the daemon's frames, in simulated time."""

    def __init__(
        self,
        world: Any,
        params: dict[str, float] | None = None,
        odometry_rate: float = 40.0,
        hover_throttle: float | None = None,
    ) -> None:
        table = load_parm_file(SITL_PARAMS)
        table.update(params or {})
        self.vehicle = ArduCopterStandIn(world, table, hover_throttle=hover_throttle, boot=_BOOTED)
        self.world = world
        self._tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
        self._rx_vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self._odometry_period = 1.0 / odometry_rate
        self._next_odometry = -math.inf
        self._origin_sent = False
        self.mode = "UNKNOWN"
        self.armed = False
        self.landed = LandedState.UNDEFINED
        self._euler: np.ndarray | None = None
        self._rates: np.ndarray | None = None
        self._attitude_t: float | None = None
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
        if not self._origin_sent:
            self._send(
                mavlink.MAVLink_set_gps_global_origin_message(1, -353632621, 1491652374, 584090, 0)
            )
            self._origin_sent = True
        if now < self._next_odometry:
            return
        self._next_odometry = now + self._odometry_period
        self._send(encode_odometry(pose, velocity, int(now * 1e6)))

    def send_setpoint(self, setpoint: Setpoint) -> None:
        self._send(encode_setpoint(setpoint, int(self.vehicle.time * 1000)))

    def carry_out(self, action: Action) -> None:
        """An action of the control step, as the daemon's link sends it."""
        if action is Action.ARM:
            self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        elif action is Action.DISARM:
            self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        elif action is Action.FORCE_DISARM:
            self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE_DISARM)
        elif action is Action.SET_MODE_GUIDED:
            self._set_mode("GUIDED")
        elif action is Action.SET_MODE_LAND:
            self._set_mode("LAND")
        elif action is Action.SET_MODE_HOLD:
            self._set_mode("BRAKE")

    # ------------------------------------------------------------ time and telemetry

    def advance(self, duration: float) -> None:
        """Step the vehicle (and the world) by ``duration`` s and read what it said."""
        self.vehicle.step(duration)
        self._read()

    def telemetry(self) -> Telemetry:
        return Telemetry(
            t=self.vehicle.time,
            armed=self.armed,
            mode=self.mode,
            landed=self.landed,
            euler=None if self._euler is None else self._euler.copy(),
            body_rates=None if self._rates is None else self._rates.copy(),
            attitude_t=self._attitude_t,
        )

    # -------------------------------------------------------------------- plumbing

    def _set_mode(self, name: str) -> None:
        self._command(mavlink.MAV_CMD_DO_SET_MODE, 1, COPTER_MODES[name])

    def _command(self, command: int, *params: float) -> None:
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        self._send(mavlink.MAVLink_command_long_message(1, 1, command, 0, *p))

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
                self._attitude_t = self.vehicle.time
            elif kind == "EXTENDED_SYS_STATE":
                self.landed = LandedState(int(msg.landed_state))
