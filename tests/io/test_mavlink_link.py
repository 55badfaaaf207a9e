"""MavlinkLink against a pymavlink autopilot peer over real loopback sockets."""

from __future__ import annotations

import asyncio
import dataclasses
import math
import os
import socket
import time
from collections.abc import Awaitable, Callable
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from landerd.config import LinkConfig
from landerd.io import autopilot_readiness as readiness
from landerd.io import mavlink as mv
from landerd.io import mavlink_codec as codec
from landerd.io.mavlink_transport import TransportError, parse_url
from landerd.types import Action, Pose, Setpoint
from tests.io.mavlink_peer import COPTER_DEFAULTS, AutopilotPeer

READY_PARAMS = dict(
    COPTER_DEFAULTS,
    GUID_OPTIONS=(8.0, mavlink2.MAV_PARAM_TYPE_INT32),
    ATC_ANGLE_BOOST=(0.0, mavlink2.MAV_PARAM_TYPE_INT8),
    GUID_TIMEOUT=(0.5, mavlink2.MAV_PARAM_TYPE_REAL32),
)
FAST = LinkConfig(
    url="udpin:127.0.0.1:0",
    link_timeout=0.5,
    command_timeout=0.3,
    param_timeout=0.3,
    heartbeat_hz=10.0,
)


def run(coro: Awaitable[None], timeout: float = 20.0) -> None:
    asyncio.run(asyncio.wait_for(coro, timeout))


async def linked(
    config: LinkConfig = FAST, params=READY_PARAMS, peer_key: bytes | None = None, **kw
) -> tuple[mv.MavlinkLink, AutopilotPeer]:
    link = mv.MavlinkLink(config, **kw)
    await link.open()
    assert link.local_address is not None
    peer = AutopilotPeer(
        f"udpout:127.0.0.1:{link.local_address[1]}", params=dict(params), signing_key=peer_key
    )
    peer.start()
    link.report_health(True)
    return link, peer


async def until(cond: Callable[[], bool], timeout: float = 3.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        await asyncio.sleep(0.01)
    return cond()


async def close(link: mv.MavlinkLink, peer: AutopilotPeer) -> None:
    await peer.stop()
    await link.close()


def test_url_parsing() -> None:
    ep = parse_url("serial:/dev/ttyS0:921600")
    assert (ep.kind, ep.device, ep.baud) == ("serial", "/dev/ttyS0", 921600)
    assert parse_url("serial:/dev/ttyUSB0").baud == 115200
    ep = parse_url("tcp:127.0.0.1:5760")
    assert (ep.kind, ep.host, ep.port) == ("tcp", "127.0.0.1", 5760)
    assert parse_url("udp:0.0.0.0:14550").kind == "udpin"
    assert parse_url("udpout:10.0.0.2:14550").kind == "udpout"
    for bad in ("", "udpin", "udpin:127.0.0.1", "tcp:host:x", "serial:/dev/x:123", "ftp:a:1"):
        with pytest.raises(TransportError):
            parse_url(bad)
    with pytest.raises(TransportError, match="port 0"):
        parse_url("udpout:127.0.0.1:0")


def test_heartbeat_at_1hz_only_while_the_loop_is_healthy() -> None:
    async def body() -> None:
        cfg = dataclasses.replace(FAST, heartbeat_hz=1.0, health_timeout=0.5)
        link, peer = await linked(cfg)
        t_end = time.monotonic() + 3.3
        while time.monotonic() < t_end:
            link.report_health(True)
            await asyncio.sleep(0.05)
        beats = peer.of_type("HEARTBEAT")
        assert 3 <= len(beats) <= 4  # the one sent before the peer spoke may be dropped
        times = np.array([t for t, _ in beats])
        assert np.diff(times) == pytest.approx(np.ones(len(times) - 1), abs=0.15)
        _, hb = beats[-1]
        assert (hb.type, hb.autopilot, hb.system_status) == (
            mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
            mavlink2.MAV_AUTOPILOT_INVALID,
            mavlink2.MAV_STATE_ACTIVE,
        )
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 191)
        assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2
        # The control loop stops reporting: heartbeats stop after health_timeout.
        count = len(peer.of_type("HEARTBEAT"))
        await asyncio.sleep(1.6)
        assert len(peer.of_type("HEARTBEAT")) <= count + 1
        # An explicit unhealthy report stops them at once.
        link.report_health(True)
        await asyncio.sleep(1.1)
        count = len(peer.of_type("HEARTBEAT"))
        assert count >= 1
        link.report_health(False)
        await asyncio.sleep(1.5)
        assert len(peer.of_type("HEARTBEAT")) == count
        await close(link, peer)

    run(body())


def test_setpoint_is_frd_rates_with_type_mask_0x80() -> None:
    async def body() -> None:
        link, peer = await linked()
        assert (await link.wait_ready(5)).ok
        now = time.monotonic()
        assert link.send_setpoint(Setpoint(now, np.array([0.1, 0.2, 0.3]), 12.0, 0.45), now)
        assert link.send_setpoint(Setpoint(now, np.zeros(3), 30.0, 1.3), now)  # clipped
        stale = Setpoint(now - 1.0, np.zeros(3), 10.0, 0.4)
        assert not link.send_setpoint(stale, now)  # older than the GUID_TIMEOUT mirror (0.5 s)
        assert not link.send_setpoint(Setpoint(now, np.array([math.nan, 0, 0]), 1.0, 0.4), now)
        assert await until(lambda: len(peer.of_type("SET_ATTITUDE_TARGET")) >= 2)
        await asyncio.sleep(0.1)
        msgs = [m for _, m in peer.of_type("SET_ATTITUDE_TARGET")]
        assert len(msgs) == 2
        first, second = msgs
        assert first.type_mask == 0x80 and second.type_mask == 0x80
        assert (first.target_system, first.target_component) == (1, 1)
        assert list(first.q) == [1.0, 0.0, 0.0, 0.0]
        # FLU (roll, pitch, yaw) rates -> FRD: roll kept, pitch and yaw negated.
        assert [first.body_roll_rate, first.body_pitch_rate, first.body_yaw_rate] == (
            pytest.approx([0.1, -0.2, -0.3], abs=1e-6)
        )
        assert first.thrust == pytest.approx(0.45) and second.thrust == 1.0
        c = link.status.counters
        assert c["setpoint_stale"] == 1 and c["setpoint_invalid"] == 1
        await close(link, peer)

    run(body())


def test_odometry_frames_signs_and_rate() -> None:
    async def body() -> None:
        link, peer = await linked(odometry_rate_hz=40.0)
        await link.wait_ready(5)
        t_start = time.monotonic()
        # 100 Hz mocap, 1 s: facing world +x (east), moving east at 1 m/s, 3 m up.
        offered = 0
        while (now := time.monotonic()) - t_start < 1.0:
            pose = Pose(now, np.array([1.0 + (now - t_start), 2.0, 3.0]), np.zeros(3))
            link.send_odometry(pose, np.array([1.0, 0.0, 0.0]), now)
            offered += 1
            await asyncio.sleep(0.01)
        await asyncio.sleep(0.1)
        odo = [m for _, m in peer.of_type("ODOMETRY")]
        # 40 Hz, or every pose when a loaded machine offered fewer than 40.
        assert len(odo) == pytest.approx(min(40, offered), rel=0.1)
        assert offered > 60  # the input really was faster than the limit
        m = odo[0]
        assert (m.frame_id, m.child_frame_id) == (20, 12)  # MAV_FRAME_LOCAL_FRD, BODY_FRD
        assert (m.x, m.y, m.z) == pytest.approx((2.0, 1.0, -3.0), abs=0.02)  # NED: n = y, e = x
        # Heading east = NED yaw +90 deg: q = (cos 45, 0, 0, sin 45).
        assert list(m.q) == pytest.approx([math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)], abs=1e-6)
        assert (m.vx, m.vy, m.vz) == pytest.approx((1.0, 0.0, 0.0), abs=1e-6)  # body forward
        assert all(math.isnan(v) for v in (m.rollspeed, m.pitchspeed, m.yawspeed))
        # time_usec is the pose time: increasing, 25 ms apart at 40 Hz on average.
        stamps = np.array([o.time_usec for o in odo], dtype=float) / 1e6
        assert np.all(np.diff(stamps) > 0)
        assert np.mean(np.diff(stamps)) == pytest.approx(1.0 / len(odo), rel=0.12)
        assert np.min(np.diff(stamps)) > 0.012  # never closer than half a period: no burst
        # A pose no newer than the last one sent is not forwarded.
        assert not link.send_odometry(Pose(0.0, np.zeros(3), np.zeros(3)), None, time.monotonic())
        await close(link, peer)

    run(body())


def test_gps_origin_resent_until_acknowledged() -> None:
    async def body() -> None:
        link, peer = await linked()
        peer.ignore_origins = 1  # as in recording C: the first one, before the EKF, is ignored
        assert await until(lambda: link.status.origin_acknowledged, timeout=4.0)
        origins = [m for _, m in peer.of_type("SET_GPS_GLOBAL_ORIGIN")]
        assert len(origins) == 2
        assert (origins[0].latitude, origins[0].longitude, origins[0].altitude) == (
            -353632620,
            1491652370,
            584000,
        )
        await asyncio.sleep(2.1)
        assert len(peer.of_type("SET_GPS_GLOBAL_ORIGIN")) == 2
        await close(link, peer)

    run(body())


def test_readiness_refuses_without_thrust_as_thrust_and_names_the_parameter() -> None:
    async def body() -> None:
        params = dict(READY_PARAMS, GUID_OPTIONS=(2.0, mavlink2.MAV_PARAM_TYPE_INT32))
        link, peer = await linked(params=params)
        verdict = await link.wait_ready(5)
        assert verdict is not None and not verdict.ok
        assert verdict.refusals == (
            "GUID_OPTIONS is 2: bit 3 (value 8, thrust as thrust) must be set, "
            "set GUID_OPTIONS = 10 (`landerd configure-autopilot` sets it)",
        )
        result = await link.arm()
        assert not result.ok and "GUID_OPTIONS = 10" in result.reason
        assert not (await link.set_mode("GUIDED")).ok
        arms = [
            m for _, m in peer.of_type("COMMAND_LONG") if m.command in (400, 176) and m.param2 != 9
        ]
        assert arms == []  # refused here, nothing was sent
        assert (await link.land()).ok  # handing the vehicle to ArduPilot is always allowed
        assert link.hover_throttle == pytest.approx(0.39)
        await close(link, peer)

    run(body())


def test_angle_boost_refused() -> None:
    verdict = readiness.readiness_verdict(
        {"MOT_THST_HOVER": 0.35, "GUID_OPTIONS": 8, "GUID_TIMEOUT": 0.5, "ATC_ANGLE_BOOST": 1}, 0.5
    )
    assert not verdict.ok and len(verdict.refusals) == 1
    assert (
        "ATC_ANGLE_BOOST is 1" in verdict.refusals[0]
        and "ATC_ANGLE_BOOST = 0" in verdict.refusals[0]
    )
    assert verdict.warnings == ()
    missing = readiness.readiness_verdict(
        {"GUID_OPTIONS": 8, "GUID_TIMEOUT": 0.5, "ATC_ANGLE_BOOST": 0}, 0.5
    )
    assert missing.refusals == ("MOT_THST_HOVER could not be read",)


def test_commands_with_acks_texts_retries_and_modes() -> None:
    async def body() -> None:
        link, peer = await linked()
        assert (await link.wait_ready(5)).ok
        assert (await link.set_mode("GUIDED")).ok and peer.custom_mode == 4
        peer.arm_refusal_texts = ["Arm: Accels inconsistent", "Arm: AHRS: waiting for home"]
        refused = await link.perform(Action.ARM)
        assert not refused.ok and refused.result == mavlink2.MAV_RESULT_FAILED
        assert refused.texts == ("Arm: Accels inconsistent", "Arm: AHRS: waiting for home")
        assert "FAILED" in str(refused) and "waiting for home" in str(refused)
        peer.arm_refusal_texts = []
        assert (await link.perform(Action.ARM)).ok
        assert await until(lambda: link.telemetry.armed)
        assert (await link.perform(Action.SET_MODE_HOLD)).ok and peer.custom_mode == 17  # BRAKE
        assert (await link.perform(Action.SET_MODE_LAND)).ok and peer.custom_mode == 9
        assert await until(lambda: link.telemetry.mode == "LAND")
        assert (await link.perform(Action.FORCE_DISARM)).ok
        last = [m for _, m in peer.of_type("COMMAND_LONG")][-1]
        assert (last.command, last.param1, last.param2) == (400, 0.0, 21196.0)
        modes = [(m.param1, m.param2) for _, m in peer.of_type("COMMAND_LONG") if m.command == 176]
        assert modes == [(1.0, 4.0), (1.0, 17.0), (1.0, 9.0)]
        # No ack at all: command_retries attempts with rising confirmation, then a clear reason.
        peer.silent_commands.add(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM)
        t0 = time.monotonic()
        lost = await link.disarm()
        assert time.monotonic() - t0 == pytest.approx(0.9, abs=0.2)
        assert not lost.ok and lost.result is None and "no COMMAND_ACK after 3" in lost.reason
        tries = [m for _, m in peer.of_type("COMMAND_LONG") if m.command == 400][-3:]
        assert [m.confirmation for m in tries] == [0, 1, 2]
        assert link.status.counters["command_timeouts"] == 3
        await close(link, peer)

    run(body())


def test_stream_rates_requested_at_connect() -> None:
    async def body() -> None:
        link, peer = await linked()
        await link.wait_ready(5)
        got = {
            int(m.param1): m.param2
            for _, m in peer.of_type("COMMAND_LONG")
            if m.command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
        }
        assert got == {
            mavlink2.MAVLINK_MSG_ID_ATTITUDE: 20000,
            mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU: 20000,
            mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50000,
            mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 200000,
            mavlink2.MAVLINK_MSG_ID_SYS_STATUS: 500000,
            mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 500000,
        }
        await close(link, peer)

    run(body())


def test_param_reads_retry_and_set_confirms_by_echo() -> None:
    async def body() -> None:
        link, peer = await linked()
        await link.wait_ready(5)
        peer.drop_param_requests = 2
        got = await link.read_params(["MOT_THST_HOVER", "GUID_TIMEOUT", "NOPE"])
        assert got == {"MOT_THST_HOVER": 0.39, "GUID_TIMEOUT": 0.5, "NOPE": None}
        assert await link.set_param("GUID_TIMEOUT", 0.3) == pytest.approx(0.3)
        assert peer.params["GUID_TIMEOUT"][0] == pytest.approx(0.3)
        assert await link.set_param("NOPE", 1.0) is None
        await close(link, peer)

    run(body())


def test_telemetry_in_world_frame() -> None:
    async def body() -> None:
        link, peer = await linked()
        await link.wait_ready(5)
        # Heading north (NED yaw 0), rolled right 0.1, nose up 0.2; rates p, q, r FRD.
        peer.send(mavlink2.MAVLink_attitude_message(100, 0.1, 0.2, 0.0, 0.3, 0.4, 0.5))
        peer.send(mavlink2.MAVLink_local_position_ned_message(100, 1.0, 2.0, -3.0, 0.5, 0.0, -1.0))
        peer.send(mavlink2.MAVLink_extended_sys_state_message(0, 2))
        peer.send(mavlink2.MAVLink_statustext_message(4, b"EKF3 IMU0 is using external nav data"))
        assert await until(
            lambda: link.telemetry.euler is not None and link.status.position is not None
        )
        await until(lambda: link.telemetry.landed == 2 and link.status.statustexts)
        tel, st = link.telemetry, link.status
        assert tel.euler == pytest.approx([0.1, -0.2, math.pi / 2])  # north is world yaw +90 deg
        assert tel.body_rates == pytest.approx([0.3, -0.4, -0.5])
        assert st.position == pytest.approx([2.0, 1.0, 3.0])  # x east, y north, z up
        assert st.velocity == pytest.approx([0.0, 0.5, 1.0])  # climbing
        assert tel.landed == 2
        assert st.statustexts[-1][1:] == (4, "EKF3 IMU0 is using external nav data")
        assert any(e.kind == "statustext" for e in link.drain_events())
        # HIGHRES_IMU: FRD specific force (at rest z = -g) is FLU here; a message whose
        # accelerometer fields are not marked updated, or are not finite, is counted, not used
        assert tel.specific_force is None and tel.imu_t is None
        imu = mavlink2.MAVLink_highres_imu_message
        peer.send(imu(1, 0.5, 0.25, -9.8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x3F))
        assert await until(lambda: link.telemetry.specific_force is not None)
        assert link.telemetry.specific_force == pytest.approx([0.5, -0.25, 9.8])
        assert link.telemetry.imu_t is not None
        before = link.status.counters.get("invalid_value", 0)
        peer.send(imu(2, 9.0, 9.0, 9.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x38))  # gyro only
        peer.send(imu(3, math.nan, 0.0, -9.8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x3F))
        assert await until(lambda: link.status.counters.get("invalid_value", 0) == before + 2)
        assert link.telemetry.specific_force == pytest.approx([0.5, -0.25, 9.8])
        await close(link, peer)

    run(body())


def test_link_cut_requires_a_state_reread_before_commanding() -> None:
    async def body() -> None:
        link, peer = await linked()
        assert (await link.wait_ready(5)).ok
        assert link.can_command
        link.drain_events()
        peer.heartbeats_on = False
        assert await until(lambda: not link.connected, timeout=2.0)
        assert not link.can_command and link.status.state_stale
        now = time.monotonic()
        assert not link.send_setpoint(Setpoint(now, np.zeros(3), 10.0, 0.4), now)
        refused = await link.arm()
        assert not refused.ok and "no autopilot heartbeat" in refused.reason
        requests_before = len(peer.of_type("PARAM_REQUEST_READ"))
        # Back: not commandable until the streams and parameters were read again.
        peer.drop_param_requests = 10**6
        peer.heartbeats_on = True
        assert await until(lambda: link.connected)
        await asyncio.sleep(0.5)
        assert link.connected and not link.can_command
        assert not (await link.arm()).ok
        peer.drop_param_requests = 0
        assert await until(lambda: link.can_command, timeout=4.0)
        assert len(peer.of_type("PARAM_REQUEST_READ")) > requests_before
        kinds = [e.kind for e in link.drain_events()]
        assert kinds.index("link_lost") < kinds.index("link_up") < kinds.index("link_ready")
        assert (await link.arm()).ok
        await close(link, peer)

    run(body())


def test_malformed_and_foreign_messages_are_counted_not_raised() -> None:
    async def body() -> None:
        link, peer = await linked()
        await link.wait_ready(5)
        assert link.local_address is not None
        addr = ("127.0.0.1", link.local_address[1])
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        good = mavlink2.MAVLink_attitude_message(1, 0, 0, 0, 0, 0, 0).pack(
            mavlink2.MAVLink(None, 1, 1)
        )
        raw.sendto(b"\x00garbage\xff" * 5, addr)
        raw.sendto(good[:-3], addr)  # truncated
        bad_crc = bytearray(good)
        bad_crc[-1] ^= 0xFF
        raw.sendto(bytes(bad_crc), addr)
        foreign = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(
            mavlink2.MAVLink(None, 255, 190)
        )
        raw.sendto(foreign, addr)
        await asyncio.sleep(0.3)
        c = link.status.counters
        assert c["bad_data"] >= 2 and c["foreign_source"] >= 1
        assert c.get("handler_errors", 0) == 0
        assert link.can_command  # the link still works
        assert (await link.set_mode("GUIDED")).ok
        raw.close()
        await close(link, peer)

    run(body())


def test_signing_accepts_the_key_and_rejects_unsigned_or_wrong_keys(tmp_path: Path) -> None:
    key = os.urandom(32)
    key_file = tmp_path / "mavlink.key"
    key_file.write_text(key.hex() + "\n")
    assert codec.load_signing_key(key_file) == key
    raw_file = tmp_path / "raw.key"
    raw_file.write_bytes(key)
    assert codec.load_signing_key(raw_file) == key
    (tmp_path / "short.key").write_text("abcd")
    with pytest.raises(ValueError, match="32 raw bytes or 64 hex"):
        codec.load_signing_key(tmp_path / "short.key")
    cfg = dataclasses.replace(FAST, signing_key_file=str(key_file))

    async def body() -> None:
        link, peer = await linked(cfg, peer_key=key)
        assert (await link.wait_ready(5)).ok
        assert peer.conn.mav.signing.goodsig_count > 0  # our frames are signed
        assert link.status.counters.get("bad_signature", 0) == 0
        await close(link, peer)
        for peer_key in (None, os.urandom(32)):
            link, peer = await linked(cfg, peer_key=peer_key)
            assert await link.wait_ready(1.0) is None
            assert not link.connected
            assert link.status.counters["bad_signature"] >= 5
            await close(link, peer)

    run(body())


def test_tcp_transport_reconnects_after_the_peer_goes_away() -> None:
    async def body() -> None:
        server = socket.socket()
        server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        server.setblocking(False)
        port = server.getsockname()[1]
        loop = asyncio.get_running_loop()
        link = mv.MavlinkLink(dataclasses.replace(FAST, url=f"tcp:127.0.0.1:{port}"))
        await link.open()
        conn, _ = await loop.sock_accept(server)
        sender = mavlink2.MAVLink(None, 1, 1)
        hb = mavlink2.MAVLink_heartbeat_message(2, 3, 81, 4, 3, 3)
        await loop.sock_sendall(conn, hb.pack(sender))
        assert await until(lambda: link.telemetry.mode == "GUIDED")
        conn.close()  # EOF: the transport must notice and dial again, not spin
        conn, _ = await asyncio.wait_for(loop.sock_accept(server), 3.0)
        assert await until(lambda: link.status.counters.get("transport_reconnects") == 1)
        hb = mavlink2.MAVLink_heartbeat_message(2, 3, 81, 9, 3, 3)
        await loop.sock_sendall(conn, hb.pack(sender))
        assert await until(lambda: link.telemetry.mode == "LAND")
        conn.close()
        server.close()
        await link.close()

    run(body())


def test_serial_transport_over_a_pty() -> None:
    async def body() -> None:
        master, slave = os.openpty()
        device = os.ttyname(slave)
        link = mv.MavlinkLink(dataclasses.replace(FAST, url=f"serial:{device}:921600"))
        await link.open()
        link.report_health(True)
        sender = mavlink2.MAVLink(None, 1, 1)
        os.write(master, mavlink2.MAVLink_heartbeat_message(2, 3, 81 | 128, 5, 4, 3).pack(sender))
        assert await until(lambda: link.telemetry.mode == "LOITER" and link.telemetry.armed)
        # Our heartbeat comes out of the port as a MAVLink 2 frame from 1/191.
        os.set_blocking(master, False)
        parser = mavlink2.MAVLink(None)
        got = []

        def read() -> bool:
            try:
                msgs = parser.parse_buffer(os.read(master, 4096)) or []
            except BlockingIOError:
                msgs = []
            got.extend(m for m in msgs if m.get_type() == "HEARTBEAT")
            return bool(got)

        assert await until(read, timeout=2.0)
        assert (got[0].get_srcSystem(), got[0].get_srcComponent(), got[0].type) == (1, 191, 18)
        await link.close()
        os.close(master)
        os.close(slave)

    run(body())


def test_same_command_queues_and_foreign_acks_are_ignored() -> None:
    async def body() -> None:
        link, peer = await linked()
        assert (await link.wait_ready(5)).ok
        # GUIDED is not acked at first; a LAND asked meanwhile waits for it instead of failing.
        peer.silent_commands.add(mavlink2.MAV_CMD_DO_SET_MODE)
        guided = asyncio.create_task(link.set_mode("GUIDED"))
        await asyncio.sleep(0.1)
        # An ack addressed to another component (a GCS's command) must not answer ours.
        peer.send(mavlink2.MAVLink_command_ack_message(176, 0, 0, 0, 255, 190))
        land = asyncio.create_task(link.land())
        await asyncio.sleep(0.3)
        peer.silent_commands.clear()
        first, second = await guided, await land
        assert first.ok and second.ok and peer.custom_mode == 9
        assert link.status.counters["foreign_ack"] == 1
        modes = [m.param2 for _, m in peer.of_type("COMMAND_LONG") if m.command == 176]
        assert modes[-1] == 9.0 and set(modes[:-1]) == {4.0}
        await close(link, peer)

    run(body())


def test_udpin_answers_the_autopilot_not_another_sender() -> None:
    async def body() -> None:
        link, peer = await linked()
        assert (await link.wait_ready(5)).ok
        assert link.local_address is not None
        stray = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        stray.bind(("127.0.0.1", 0))
        stray.setblocking(False)
        gcs = mavlink2.MAVLink(None, 255, 190)
        peer.heartbeats_on = False  # the stray is now the newest sender on our port
        await asyncio.sleep(0.15)
        stray.sendto(
            mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(gcs),
            ("127.0.0.1", link.local_address[1]),
        )
        await asyncio.sleep(0.05)
        assert (await link.set_mode("LAND")).ok  # still reaches the autopilot
        with pytest.raises(BlockingIOError):
            stray.recv(1024)
        stray.close()
        await close(link, peer)

    run(body())


def test_arm_is_retried_while_prearm_checks_settle() -> None:
    async def body() -> None:
        link, peer = await linked()
        assert (await link.wait_ready(5)).ok
        peer.arm_failures_left = 2  # as recording C: FAILED + "Arm: Gyros inconsistent" first
        t0 = time.monotonic()
        result = await link.arm_until_accepted(within=5.0, interval=0.2)
        assert result.ok and time.monotonic() - t0 == pytest.approx(0.4, abs=0.25)
        assert link.status.counters["arm_retries"] == 2
        peer.armed = False
        peer.arm_failures_left = 100
        result = await link.arm_until_accepted(within=0.5, interval=0.2)
        assert not result.ok and result.texts == ("Arm: Gyros inconsistent",)
        await close(link, peer)

    run(body())


def test_autopilot_reboot_is_treated_as_a_cut() -> None:
    async def body() -> None:
        link, peer = await linked()
        assert (await link.wait_ready(5)).ok
        assert await until(lambda: link.status.origin_acknowledged)
        origins = len(peer.of_type("SET_GPS_GLOBAL_ORIGIN"))
        peer.send(mavlink2.MAVLink_attitude_message(60000, 0, 0, 0, 0, 0, 0))
        peer.send(mavlink2.MAVLink_attitude_message(1200, 0, 0, 0, 0, 0, 0))  # booted again
        assert await until(lambda: link.status.counters.get("autopilot_reboots") == 1)
        # Re-read and the origin sent again (a rebooted EKF has none), then commandable.
        assert await until(lambda: len(peer.of_type("SET_GPS_GLOBAL_ORIGIN")) > origins)
        assert await until(lambda: link.can_command and link.status.origin_acknowledged)
        assert "autopilot_rebooted" in [e.kind for e in link.drain_events()]
        await close(link, peer)

    run(body())
