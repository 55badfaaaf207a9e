"""A ground station for the stand-in tests: real MAVLink 2 bytes both ways, simulated time.

It plays the recorder of ../shared/reference/ardupilot-sitl (sysid 1, compid 191): every message
is packed to bytes and parsed again on the other side, so the tests exercise the wire format.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from landerd.io.frames import enu_to_ned, flu_to_frd, quaternion_ned_from_enu_euler
from landerd.sim.autopilot import ArduCopterStandIn
from landerd.sim.scenario import builtin
from landerd.sim.world import World

EXTNAV = {
    "AHRS_EKF_TYPE": 3,
    "EK3_SRC1_POSXY": 6,
    "EK3_SRC1_VELXY": 6,
    "EK3_SRC1_POSZ": 6,
    "EK3_SRC1_VELZ": 6,
    "EK3_SRC1_YAW": 6,
    "VISO_TYPE": 1,
    "GPS1_TYPE": 0,
    "SIM_GPS1_ENABLE": 0,
}


def make_world(scenario: str = "static", seed: int = 1, **truth: float) -> World:
    sc = builtin(scenario).without_disturbances()
    if truth:
        import dataclasses

        sc = dataclasses.replace(sc, truth=dataclasses.replace(sc.truth, **truth))
    return World(sc, seed=seed)


class Gcs:
    """Drives an :class:`ArduCopterStandIn` and records what it says, with its sim time."""

    def __init__(self, vehicle: ArduCopterStandIn) -> None:
        self.v = vehicle
        self.tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
        self.vehicle_rx = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.vehicle_tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.rx = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
        self.log: list[tuple[float, Any]] = []  # (vehicle time, message)
        self.odometry_hz = 0.0
        self.odometry_offset = np.zeros(3)  # m, world frame: a mocap frame that is off
        self._next_odom = 0.0
        self.setpoint: dict[str, Any] | None = None
        self.setpoint_hz = 25.0
        self._next_sp = 0.0

    # --- sending
    def send(self, msg: Any) -> None:
        data = msg.pack(self.tx)
        for parsed in self.vehicle_rx.parse_buffer(data) or []:
            self.v.handle(parsed, 1)
        self._collect()

    def command(self, cmd: int, *params: float) -> Any:
        p = list(params) + [0.0] * (7 - len(params))
        self.send(mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p))
        acks = [m for _, m in self.log if m.get_type() == "COMMAND_ACK" and m.command == cmd]
        return acks[-1]

    def set_mode(self, name: str) -> int:
        from landerd.sim.autopilot_modes import MODES

        return self.command(mavlink.MAV_CMD_DO_SET_MODE, 1, MODES[name]).result

    def arm(self, force: bool = False) -> int:
        return self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 2989 if force else 0).result

    def disarm(self, force: bool = False) -> int:
        return self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196 if force else 0).result

    def param_set(self, name: str, value: float) -> None:
        self.send(mavlink.MAVLink_param_set_message(1, 1, name.encode(), value, 9))

    def param_read(self, name: str) -> float | None:
        n = len(self.log)
        self.send(mavlink.MAVLink_param_request_read_message(1, 1, name.encode(), -1))
        for _, m in self.log[n:]:
            if m.get_type() == "PARAM_VALUE" and m.param_id == name:
                return m.param_value
        return None

    def interval(self, msg_id: int, hz: float) -> int:
        return self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz).result

    def origin(self) -> None:
        self.send(
            mavlink.MAVLink_set_gps_global_origin_message(1, -353632621, 1491652374, 584090, 0)
        )

    def odometry(self) -> None:
        x = self.v.world.truth
        n, e, d = enu_to_ned(x[0:3] + self.odometry_offset)
        q = quaternion_ned_from_enu_euler(x[6:9])
        from landerd.types import rotation_matrix

        v_body = flu_to_frd(rotation_matrix(*x[6:9]).T @ x[3:6])
        rates = flu_to_frd(x[9:12])
        cov = [math.nan] + [0.0] * 20
        self.send(
            mavlink.MAVLink_odometry_message(
                int(self.v.time * 1e6), 20, 12, n, e, d, q, *v_body, *rates, cov, cov, 0, 2, 100
            )
        )

    def attitude_target(
        self, mask: int, rates_frd: tuple[float, float, float], thrust: float
    ) -> None:
        self.send(
            mavlink.MAVLink_set_attitude_target_message(
                int(self.v.time * 1000), 1, 1, mask, [1.0, 0.0, 0.0, 0.0], *rates_frd, thrust
            )
        )

    def stream(self, mask: int, rates_frd=(0.0, 0.0, 0.0), thrust: float = 0.5) -> None:
        """Start (or change) a 25 Hz SET_ATTITUDE_TARGET stream; sent at once on a change."""
        self.setpoint = {"mask": mask, "rates": tuple(rates_frd), "thrust": thrust}
        self.attitude_target(mask, tuple(rates_frd), thrust)
        self._next_sp = self.v.time + 1.0 / self.setpoint_hz

    def stop_stream(self) -> None:
        self.setpoint = None

    # --- time
    def run(self, duration: float, until=None) -> float:
        """Advance simulated time in 2.5 ms steps, sending the periodic streams."""
        end = self.v.time + duration
        while self.v.time < end - 1e-9:
            if self.odometry_hz and self.v.time >= self._next_odom:
                self._next_odom = self.v.time + 1.0 / self.odometry_hz
                self.odometry()
            if self.setpoint is not None and self.v.time >= self._next_sp - 1e-9:
                self._next_sp += 1.0 / self.setpoint_hz
                sp = self.setpoint
                self.attitude_target(sp["mask"], sp["rates"], sp["thrust"])
            self.v.step(max(self.v.dt, 0.0025))
            self._collect()
            if until is not None and until():
                return self.v.time
        return self.v.time

    def _collect(self) -> None:
        for _, msg in self.v.drain():
            data = msg.pack(self.vehicle_tx)
            for parsed in self.rx.parse_buffer(data) or []:
                self.log.append((self.v.time, parsed))

    # --- reading
    def messages(self, kind: str, since: float = -1.0) -> list[tuple[float, Any]]:
        return [(t, m) for t, m in self.log if m.get_type() == kind and t >= since]

    def texts(self, since: float = -1.0) -> list[str]:
        return [m.text for _, m in self.messages("STATUSTEXT", since)]

    def texts_at(self, text: str) -> float:
        """When the stand-in first said ``text`` (vehicle time)."""
        return next(t for t, m in self.messages("STATUSTEXT") if m.text == text)

    def ready_for_guided(self, timeout: float = 40.0) -> None:
        """Origin + ODOMETRY (recording C's sequence) until the EKF has a position and the
        pre-arm checks pass (ready to arm: ~23 s after boot, at once if booted long ago)."""
        self.odometry_hz = 30.0
        deadline = self.v.time + timeout
        while not (self.v.position_ok() and self.v.home_set and self.v.prearm_healthy):
            if self.v.ekf_origin is None and self.v.time >= self.v.boot.ekf_init:
                self.origin()
            self.run(0.1)
            assert self.v.time < deadline, "the stand-in never became ready to arm"


def climb_rate(world: World) -> float:
    return float(world.truth[5])


def standin(
    scenario: str = "static", params: dict | None = None, world: World | None = None, **kw
) -> tuple[ArduCopterStandIn, Gcs]:
    """A stand-in on external navigation (recording C's parameters) at 200 Hz, and its GCS."""
    world = world if world is not None else make_world(scenario)
    p = dict(EXTNAV)
    p.update(params or {})
    kw.setdefault("loop_rate", 200.0)
    v = ArduCopterStandIn(world, p, **kw)
    return v, Gcs(v)


__all__ = ["EXTNAV", "Gcs", "climb_rate", "make_world", "np", "standin"]
