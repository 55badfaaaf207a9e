"""A pymavlink peer that plays ArduCopter's end of the link, for the link and tool tests.

It answers as recordings A/C of the real SITL show: PARAM_VALUE echoes with param_index 65535,
COMMAND_ACK for every COMMAND_LONG, GPS_GLOBAL_ORIGIN after SET_GPS_GLOBAL_ORIGIN, ARM refused
with "Arm: ..." STATUSTEXTs when told to. It is polled from the test's event loop.
"""

from __future__ import annotations

import asyncio
import os
import time
from collections.abc import Callable
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

COPTER_DEFAULTS = {  # recording A, A_builtin_params.csv (before any PARAM_SET)
    "MOT_THST_HOVER": (0.39, mavlink2.MAV_PARAM_TYPE_REAL32),
    "GUID_OPTIONS": (0.0, mavlink2.MAV_PARAM_TYPE_INT32),
    "GUID_TIMEOUT": (3.0, mavlink2.MAV_PARAM_TYPE_REAL32),
    "ATC_ANGLE_BOOST": (1.0, mavlink2.MAV_PARAM_TYPE_INT8),
    "AHRS_EKF_TYPE": (3.0, mavlink2.MAV_PARAM_TYPE_INT8),
    "EK3_SRC1_POSXY": (3.0, mavlink2.MAV_PARAM_TYPE_INT8),
    "EK3_SRC1_VELXY": (3.0, mavlink2.MAV_PARAM_TYPE_INT8),
    "EK3_SRC1_POSZ": (1.0, mavlink2.MAV_PARAM_TYPE_INT8),
    "EK3_SRC1_VELZ": (3.0, mavlink2.MAV_PARAM_TYPE_INT8),
    "EK3_SRC1_YAW": (1.0, mavlink2.MAV_PARAM_TYPE_INT8),
    "VISO_TYPE": (0.0, mavlink2.MAV_PARAM_TYPE_INT8),
    "GPS1_TYPE": (1.0, mavlink2.MAV_PARAM_TYPE_INT8),
}


class AutopilotPeer:
    """ArduCopter's side: sysid 1 / compid 1, MAVLink 2, over a real loopback socket."""

    def __init__(
        self,
        url: str,
        *,
        heartbeat_hz: float = 10.0,
        params: dict[str, tuple[float, int]] | None = None,
        signing_key: bytes | None = None,
    ) -> None:
        self.conn = mavutil.mavlink_connection(
            url, source_system=1, source_component=1, dialect="ardupilotmega"
        )
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True)
        self.heartbeat_hz = heartbeat_hz
        self.params = dict(params if params is not None else COPTER_DEFAULTS)
        self.received: list[tuple[float, Any]] = []
        self.bad: list[Any] = []
        self.custom_mode = 0
        self.armed = False
        self.heartbeats_on = True
        self.ack_results: dict[int, int] = {}  # command -> MAV_RESULT (default ACCEPTED)
        self.silent_commands: set[int] = set()  # never acked
        self.arm_refusal_texts: list[str] = []
        self.arm_failures_left = 0  # refuse this many ARMs with arm_refusal_texts, then accept
        self.drop_param_requests = 0  # ignore this many PARAM_REQUEST_READs first
        self.ignore_origins = 0  # ignore this many SET_GPS_GLOBAL_ORIGIN first
        self.on_message: Callable[[Any], None] | None = None
        self._task: asyncio.Task | None = None
        self._hb_task: asyncio.Task | None = None

    def start(self) -> None:
        loop = asyncio.get_running_loop()
        self._task = loop.create_task(self._poll())
        self._hb_task = loop.create_task(self._heartbeats())

    async def stop(self) -> None:
        for task in (self._task, self._hb_task):
            if task is not None:
                task.cancel()
        await asyncio.sleep(0)
        self.conn.close()

    def send(self, msg: Any) -> None:
        self.conn.mav.send(msg)

    def of_type(self, kind: str) -> list[tuple[float, Any]]:
        return [(t, m) for t, m in self.received if m.get_type() == kind]

    async def _heartbeats(self) -> None:
        while True:
            if self.heartbeats_on:
                base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
                    mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0
                )
                self.send(
                    mavlink2.MAVLink_heartbeat_message(
                        mavlink2.MAV_TYPE_QUADROTOR,
                        mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                        base | 80,
                        self.custom_mode,
                        mavlink2.MAV_STATE_STANDBY,
                        3,
                    )
                )
            await asyncio.sleep(1.0 / self.heartbeat_hz)

    async def _poll(self) -> None:
        while True:
            while (msg := self.conn.recv_msg()) is not None:
                if msg.get_type() == "BAD_DATA":
                    self.bad.append(msg)
                    continue
                self.received.append((time.monotonic(), msg))
                self._answer(msg)
                if self.on_message is not None:
                    self.on_message(msg)
            await asyncio.sleep(0.002)

    def _param_value(self, name: str) -> Any:
        value, ptype = self.params[name]
        return mavlink2.MAVLink_param_value_message(
            name.encode(), value, ptype, len(self.params), 65535
        )

    def _answer(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_READ":
            if self.drop_param_requests > 0:
                self.drop_param_requests -= 1
                return
            if msg.param_id in self.params:
                self.send(self._param_value(msg.param_id))
        elif kind == "PARAM_SET":
            if msg.param_id in self.params:
                _, ptype = self.params[msg.param_id]
                self.params[msg.param_id] = (msg.param_value, ptype)
                self.send(self._param_value(msg.param_id))
        elif kind == "SET_GPS_GLOBAL_ORIGIN":
            if self.ignore_origins > 0:
                self.ignore_origins -= 1
                return
            self.send(
                mavlink2.MAVLink_gps_global_origin_message(
                    msg.latitude, msg.longitude, msg.altitude
                )
            )
        elif kind == "COMMAND_LONG":
            if msg.command in self.silent_commands:
                return
            result = self.ack_results.get(msg.command, mavlink2.MAV_RESULT_ACCEPTED)
            if msg.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM and msg.param1 == 1:
                if self.arm_failures_left > 0:
                    self.arm_failures_left -= 1
                    result = mavlink2.MAV_RESULT_FAILED
                elif self.arm_refusal_texts:
                    result = mavlink2.MAV_RESULT_FAILED
                elif result == mavlink2.MAV_RESULT_ACCEPTED:
                    self.armed = True
            if msg.command == mavlink2.MAV_CMD_DO_SET_MODE and result == 0:
                self.custom_mode = int(msg.param2)
            self.send(
                mavlink2.MAVLink_command_ack_message(
                    msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
                )
            )
            if result == mavlink2.MAV_RESULT_FAILED and msg.command == 400 and msg.param1 == 1:
                for text in self.arm_refusal_texts or ["Arm: Gyros inconsistent"]:
                    self.send(mavlink2.MAVLink_statustext_message(2, text.encode()))
