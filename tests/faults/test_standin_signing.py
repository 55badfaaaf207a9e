"""The stand-in with MAVLink 2 signing, over a real UDP socket: a correctly signed command is
handled, unsigned and wrongly signed ones are dropped and counted (fast, simulated time)."""

from __future__ import annotations

import socket
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from landerd.sim.autopilot import ArduCopterStandIn
from landerd.sim.mavlink_server import VehicleServer
from landerd.sim.scenario import builtin
from landerd.sim.world import World

KEY = bytes(range(32))


def _codec(key: bytes | None) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)
    return mav


def _set_mode(custom: int) -> mavlink.MAVLink_command_long_message:
    return mavlink.MAVLink_command_long_message(
        1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, custom, 0, 0, 0, 0, 0
    )


def test_only_correctly_signed_commands_are_handled() -> None:
    vehicle = ArduCopterStandIn(World(builtin("static")))
    server = VehicleServer(vehicle, ["udpin:127.0.0.1:0"], signing_key=KEY)
    port = server.udp_ports[0]
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.settimeout(1.0)
            for key in (None, bytes(reversed(KEY))):
                s.sendto(_set_mode(9).pack(_codec(key)), ("127.0.0.1", port))  # LAND
            server.advance(0.05)
            assert vehicle.mode == "STABILIZE"
            assert server.bad_signatures == 2
            s.sendto(_set_mode(5).pack(_codec(KEY)), ("127.0.0.1", port))  # LOITER, signed
            server.advance(0.05)
            assert vehicle.mode == "LOITER"
            # its replies are signed with the key: a parser holding it accepts them
            reader = _codec(KEY)
            reader.signing.allow_unsigned_callback = None
            kinds = set()
            end = time.monotonic() + 2
            while time.monotonic() < end and "COMMAND_ACK" not in kinds:
                server.advance(0.05)
                try:
                    data = s.recv(65535)
                except TimeoutError:
                    continue
                for msg in reader.parse_buffer(data) or []:
                    kinds.add(msg.get_type())
            assert "COMMAND_ACK" in kinds and "BAD_DATA" not in kinds
    finally:
        server.close()
