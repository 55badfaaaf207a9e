"""The stand-in over real loopback sockets: UDP out (landerd's udpin), TCP like SITL's 5760,
garbage on the wire, and ``landerd sim-world`` as its own process."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from landerd.io.vicon import decode_datagram
from landerd.sim.autopilot import ArduCopterStandIn
from landerd.sim.mavlink_server import VehicleServer
from tests.sim.standin_gcs import EXTNAV, make_world


def _udp() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    return s


def _read(sock: socket.socket, parser, wait: float = 0.0) -> list:
    out, end = [], time.monotonic() + wait
    while True:
        try:
            data = sock.recv(65536)
        except (BlockingIOError, TimeoutError):
            if time.monotonic() >= end:
                return out
            time.sleep(0.01)
            continue
        out.extend(m for m in (parser.parse_buffer(data) or []) if m.get_type() != "BAD_DATA")


def test_udp_and_tcp_links_in_simulated_time():
    vehicle = ArduCopterStandIn(make_world(), dict(EXTNAV), loop_rate=200.0)
    gcs_udp = _udp()
    server = VehicleServer(
        vehicle, [f"udpout:127.0.0.1:{gcs_udp.getsockname()[1]}", "tcpin:127.0.0.1:0"]
    )
    tcp = socket.create_connection(("127.0.0.1", server.tcp_ports[0]))
    tcp.setblocking(False)
    udp_rx = mavlink.MAVLink(None)
    tcp_rx = mavlink.MAVLink(None)
    tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    try:
        server.advance(4.45)  # the EKF starts 4.4 s after boot (recording C)
        udp_msgs, tcp_msgs = _read(gcs_udp, udp_rx), _read(tcp, tcp_rx)
        for msgs in (udp_msgs, tcp_msgs):
            hb = [m for m in msgs if m.get_type() == "HEARTBEAT"]
            assert len(hb) == 5 and all(
                m.get_srcSystem() == 1 and m.get_srcComponent() == 1 for m in hb
            )
            assert "EKF3 IMU0 initialised" in [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
        # a command on TCP is answered on TCP only
        tcp.sendall(
            mavlink.MAVLink_command_long_message(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0).pack(tx)
        )
        server.advance(0.05)
        tcp_acks = [m for m in _read(tcp, tcp_rx, 0.05) if m.get_type() == "COMMAND_ACK"]
        udp_acks = [m for m in _read(gcs_udp, udp_rx) if m.get_type() == "COMMAND_ACK"]
        assert [(m.command, m.result) for m in tcp_acks] == [(176, 0)] and udp_acks == []
        # a parameter read on UDP, answered to the sender's address; garbage is counted
        port = server.udp_ports[0]
        gcs_udp.sendto(b"\xfd\x09garbage" * 4, ("127.0.0.1", port))
        gcs_udp.sendto(
            mavlink.MAVLink_param_request_read_message(1, 1, b"GUID_OPTIONS", -1).pack(tx),
            ("127.0.0.1", port),
        )
        server.advance(0.05)
        values = [m for m in _read(gcs_udp, udp_rx, 0.05) if m.get_type() == "PARAM_VALUE"]
        assert [(m.param_id, m.param_value) for m in values] == [("GUID_OPTIONS", 0.0)]
        assert vehicle.mode == "GUIDED"
    finally:
        tcp.close()
        gcs_udp.close()
        server.close()


def test_sim_world_command_serves_mavlink_and_vicon():
    gcs, vicon = _udp(), _udp()
    cmd = [
        sys.executable,
        "-m",
        "landerd.cli",
        "sim-world",
        "--scenario",
        "moving_obstacle",
        "--duration",
        "4",
        "--speedup",
        "2",
        "--mavlink",
        f"udpout:127.0.0.1:{gcs.getsockname()[1]}",
        "--vicon",
        f"127.0.0.1:{vicon.getsockname()[1]}",
    ]
    env = dict(os.environ, PYTHONPATH=os.getcwd())
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    parser = mavlink.MAVLink(None)
    msgs, frames = [], []
    try:
        deadline = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < deadline:  # read while it runs
            msgs.extend(_read(gcs, parser))
            while True:
                try:
                    frames.append(decode_datagram(vicon.recv(2048)))
                except BlockingIOError:
                    break
            time.sleep(0.005)
        out, err = proc.communicate(timeout=10)
        assert proc.returncode == 0, err
        assert "scenario moving_obstacle" in out and "stopped at t=4.0s" in out
        msgs.extend(_read(gcs, parser))
        heartbeats = [m for m in msgs if m.get_type() == "HEARTBEAT"]
        assert len(heartbeats) in (4, 5) and heartbeats[0].type == mavlink.MAV_TYPE_QUADROTOR
        assert len(frames) > 350  # 100 Hz mocap for 4 s, less the latency
        assert [name for name, _, _ in frames[-1][1]] == ["drone", "platform", "obstacle1"]
    finally:
        if proc.poll() is None:
            proc.kill()
        gcs.close()
        vicon.close()


def test_sim_world_stops_cleanly_on_sigterm():
    # as systemd or a test harness stops it: no duration, SIGTERM ends the loop, exit 0
    vicon = _udp()
    cmd = [sys.executable, "-m", "landerd.cli", "sim-world", "--mavlink", "udpout:127.0.0.1:9"]
    cmd += ["--vicon", f"127.0.0.1:{vicon.getsockname()[1]}"]
    env = dict(os.environ, PYTHONPATH=os.getcwd())
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 60
        vicon.setblocking(True)
        vicon.settimeout(60)
        vicon.recv(2048)  # serving: the first mocap frame is out
        assert time.monotonic() < deadline
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
        assert proc.returncode == 0, err
        assert "sim-world: stopped at t=" in out
    finally:
        if proc.poll() is None:
            proc.kill()
        vicon.close()


def test_sim_world_serves_a_real_ardupilot_as_json_physics():
    """`sim-world --autopilot ardupilot` as its own process, ArduPilot's side played with the
    recorded servo packets: lockstep replies to the sender, and the VICON stream flows."""
    import gzip
    import json
    from pathlib import Path

    data = Path(__file__).parent / "data" / "ardupilot_sitl" / "B_json_first2000.jsonl.gz"
    with gzip.open(data, "rt") as f:
        recs = [json.loads(line) for line in f]
    probe = _udp()
    json_port = probe.getsockname()[1]
    probe.close()
    vicon = _udp()
    cmd = [sys.executable, "-m", "landerd.cli", "sim-world", "--autopilot", "ardupilot"]
    cmd += ["--json-port", str(json_port), "--duration", "1.0", "--arducopter", ""]
    cmd += ["--vicon", f"127.0.0.1:{vicon.getsockname()[1]}", "--scenario", "static"]
    env = dict(os.environ, PYTHONPATH=os.getcwd())
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    ardupilot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # unbound, like SITL's
    ardupilot.settimeout(0.2)
    frames = 0
    try:
        replies = []
        for rec in recs[:1200]:
            for _ in range(100):  # until the server is up; then every packet is answered
                ardupilot.sendto(bytes.fromhex(rec["raw_hex"]), ("127.0.0.1", json_port))
                try:
                    replies.append(ardupilot.recv(4096))
                    break
                except TimeoutError:
                    continue
            while True:
                try:
                    vicon.recv(2048)
                    frames += 1
                except BlockingIOError:
                    break
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        assert len(replies) == 1200
        last = json.loads(replies[-1].decode())
        assert last["timestamp"] == pytest.approx(1.0, abs=1e-9)  # 1200 frames at 1200 Hz
        assert "'bad': 0" in out and "'restarts': 0" in out and "'gaps': 0" in out
        assert frames >= 90  # 100 Hz mocap for 1 s of physics
    finally:
        if proc.poll() is None:
            proc.kill()
        ardupilot.close()
        vicon.close()
