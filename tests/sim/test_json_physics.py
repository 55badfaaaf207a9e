"""The JSON physics server, with ArduPilot's side played from recorded packets.

The packets are the exact bytes a real ArduCopter 4.7-dev SITL sent to its physics (recording B
of ../shared/reference/ardupilot-sitl, copied to tests/sim/data/ardupilot_sitl).
"""

from __future__ import annotations

import csv
import dataclasses
import gzip
import json
import socket
from pathlib import Path

import numpy as np
import pytest

from landerd.sim.ardupilot_motors import MotorCurve
from landerd.sim.json_physics import (
    JsonPhysics,
    JsonPhysicsServer,
    MotorMap,
    PacketError,
    decode_servo_packet,
    decode_state,
    encode_servo_packet,
)
from landerd.sim.scenario import builtin
from landerd.sim.world import World
from landerd.types import GRAVITY

DATA = Path(__file__).parent / "data" / "ardupilot_sitl"


def _packets(name: str) -> list[dict]:
    with gzip.open(DATA / name, "rt") as f:
        return [json.loads(line) for line in f]


def _world(start_z: float = 0.0, perfect: bool = True) -> World:
    sc = builtin("static")
    sc = sc.without_disturbances() if perfect else sc
    sc = dataclasses.replace(sc, drone=dataclasses.replace(sc.drone, start=(0.0, 0.0, start_z)))
    return World(sc, seed=1)


@pytest.fixture(scope="module")
def first2000() -> list[dict]:
    return _packets("B_json_first2000.jsonl.gz")


def test_recorded_packets_decode_and_encode_back_to_the_same_bytes(first2000):
    for rec in first2000[:50]:
        raw = bytes.fromhex(rec["raw_hex"])
        pkt = decode_servo_packet(raw)
        assert (pkt.magic, pkt.frame_rate, pkt.frame_count) == (
            rec["magic"],
            rec["frame_rate"],
            rec["frame_count"],
        )
        assert list(pkt.pwm) == rec["pwm"]
        assert encode_servo_packet(pkt.frame_rate, pkt.frame_count, list(pkt.pwm)) == raw


@pytest.mark.parametrize(
    "data",
    [
        b"",
        b"\x1a\x48" * 19 + b"\x00",
        b"\x00\x00" + bytes(38),
        bytes.fromhex("1a480000") + bytes(36),
    ],
)
def test_bad_packets_are_refused(data):
    with pytest.raises(PacketError):
        decode_servo_packet(data)


def test_replies_to_the_recorded_first_2000_packets_are_framed_compact_and_in_lockstep(first2000):
    phys = JsonPhysics(_world)
    rest = None
    for rec in first2000:
        reply = phys.handle(bytes.fromhex(rec["raw_hex"]))
        assert reply is not None
        # framing and compact JSON exactly as ArduPilot's parser needs them
        assert reply.startswith(b"\n{") and reply.endswith(b"}\n") and b" " not in reply
        ours, theirs = decode_state(reply), json.loads(rec["reply"])
        assert list(ours) == list(theirs)  # same keys in the same order
        assert list(ours["imu"]) == list(theirs["imu"])
        # lockstep: one frame of 1/frame_rate per packet, as the recorded physics did
        assert ours["timestamp"] == pytest.approx(theirs["timestamp"], abs=1e-9)
        # disarmed on the ground (PWM 1000): at rest, as the recorded physics said (its height
        # reference was the start's centre, ours the ground: see the arming-ramp test)
        assert ours["velocity"] == pytest.approx(theirs["velocity"], abs=1e-9)
        assert ours["position"][:2] == pytest.approx(theirs["position"][:2], abs=1e-9)
        rest = ours["position"] if rest is None else rest
        assert ours["position"] == pytest.approx(rest, abs=1e-9)
        assert ours["imu"]["gyro"] == pytest.approx(theirs["imu"]["gyro"], abs=1e-9)
        assert ours["imu"]["accel_body"] == pytest.approx([0.0, 0.0, -GRAVITY], abs=1e-6)
        assert np.linalg.norm(ours["quaternion"]) == pytest.approx(1.0)
    assert phys.counters == {"packets": 2000, "bad": 0, "duplicates": 0, "restarts": 0, "gaps": 0}


def test_a_resent_frame_gets_the_same_reply_without_stepping():
    recs = _packets("B_json_pause.jsonl.gz")
    phys = JsonPhysics(_world)
    replies: dict[int, bytes] = {}
    for rec in recs:
        reply = phys.handle(bytes.fromhex(rec["raw_hex"]))
        fc = rec["frame_count"]
        if fc in replies:  # ArduPilot's re-sends during the recorded 2.5 s pause
            assert reply == replies[fc]
        replies[fc] = reply
    assert phys.counters["duplicates"] == 3  # frame 12000 was sent four times
    ts = [decode_state(replies[fc])["timestamp"] for fc in sorted(replies)]
    assert np.allclose(np.diff(ts), 1 / 1200)  # the clock did not move across the pause


def test_a_frame_count_that_goes_back_is_a_restart(first2000):
    phys = JsonPhysics(_world)
    for rec in first2000[:600]:
        phys.handle(bytes.fromhex(rec["raw_hex"]))
    assert phys.time == pytest.approx(600 / 1200)
    reply = phys.handle(bytes.fromhex(first2000[0]["raw_hex"]))  # SITL started again
    assert phys.counters["restarts"] == 1
    assert decode_state(reply)["timestamp"] == pytest.approx(1 / 1200)


def test_a_gap_in_frame_count_steps_the_missing_frames():
    phys = JsonPhysics(_world)
    phys.handle(encode_servo_packet(1200, 0, [1000] * 4))
    reply = phys.handle(encode_servo_packet(1200, 12, [1000] * 4))
    assert decode_state(reply)["timestamp"] == pytest.approx(13 / 1200)
    assert phys.counters["gaps"] == 1


def test_arming_ramp_up_to_spin_min_gives_no_thrust():
    """After arming the PWM ramps 1000 -> 1100 (MOT_SPIN_ARM), at takeoff on to 1150
    (MOT_SPIN_MIN): ArduPilot's zero thrust. Up to there the vehicle must sit still."""
    recs = _packets("B_json_arming.jsonl.gz")
    idle = []
    for rec in recs:
        if max(rec["pwm"][:4]) > 1150:
            break
        idle.append(rec)
    assert len(idle) > 1500 and max(max(r["pwm"][:4]) for r in idle) == 1150
    phys = JsonPhysics(_world)
    for rec in idle:
        phys.handle(bytes.fromhex(rec["raw_hex"]))
    assert phys.counters["gaps"] == 0  # the first packet (frame 54552) starts our clock
    state = decode_state(phys.reply())
    # heights as in the mocap frame (what ODOMETRY carries): the centre sits a gear height up
    gear = phys.world.truth[2] - phys.world.surface_z(0.0, 0.0)
    assert gear > 0.05
    assert state["position"] == pytest.approx([0.0, 0.0, -gear], abs=1e-9)
    assert MotorCurve().thrust_from_pwm(1151) > 0.0


def test_thrust_curve_makes_the_linearised_hover_fraction_hover():
    """PWM for ArduPilot's thrust fraction h (via MOT_THST_EXPO) hovers when h = m g / 4 T_max."""
    phys = JsonPhysics(lambda: _world(start_z=3.0))
    veh = phys.world.vehicle
    hover = veh.mass * GRAVITY / (4 * veh.thrust_max)
    curve = MotorCurve()
    pwm = round(curve.pwm_from_thrust(hover))
    assert curve.thrust_from_pwm(curve.pwm_from_thrust(0.3)) == pytest.approx(0.3)
    for fc in range(1200):
        phys.handle(encode_servo_packet(1200, fc, [pwm] * 4))
    v = decode_state(phys.reply())["velocity"]
    assert abs(v[2]) < 0.05  # PWM rounding to 1 us is ~0.2 % thrust


def _probe_rows() -> list[dict]:
    with gzip.open(DATA / "B_json_probe_100hz.csv.gz", "rt") as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def test_recorded_motor_order_probe_gives_the_commanded_torques():
    """Recording B (Quad plus): roll + raised M2 (left), pitch + M3 (front), yaw + M1/M2 (CCW).

    FRD roll + (right side down) is FLU Tx > 0, FRD pitch + (nose up) FLU Ty < 0, FRD yaw +
    (clockwise) FLU Tz < 0.
    """
    rows = _probe_rows()
    model = _world().model
    mmap = MotorMap(model, "plus")
    curve = MotorCurve()

    def wrench(r: dict) -> np.ndarray:
        return mmap.wrench(np.array([curve.thrust_from_pwm(r[f"pwm{i}"]) for i in range(1, 5)]))

    roll = max(rows, key=lambda r: r["pwm2"] - r["pwm1"])
    pitch = max(rows, key=lambda r: r["pwm3"] - r["pwm4"])
    yaw = max(rows, key=lambda r: r["pwm1"] + r["pwm2"] - r["pwm3"] - r["pwm4"])
    assert wrench(roll)[1] > 0
    assert wrench(pitch)[2] < 0
    assert wrench(yaw)[3] < 0
    # and the model's rotors reproduce each wrench exactly
    for r in (roll, pitch, yaw):
        m = np.array([curve.thrust_from_pwm(r[f"pwm{i}"]) for i in range(1, 5)])
        u = mmap.rotor_fractions(m) * model.vehicle.thrust_max
        assert model.wrench(u) == pytest.approx(wrench(r), abs=1e-9)


def test_quad_x_yaw_is_not_inverted():
    """Quad X M1/M2 are CCW: raising them must turn the model clockwise (FLU yaw rate < 0)."""
    world = _world(start_z=3.0)
    mmap = MotorMap(world.model, "x")
    veh = world.vehicle
    base = veh.mass * GRAVITY / (4 * veh.thrust_max)
    world.arm()
    for _ in range(200):
        world.command_motors(
            mmap.rotor_fractions(np.array([base + 0.02, base + 0.02, base - 0.02, base - 0.02]))
        )
        world.step(1 / 400)
    assert world.truth[11] < -0.1
    # the same motors fed one to one (what the mapping prevents) would turn it the other way
    assert MotorMap(world.model, "h").wrench(np.array([1.0, 1.0, 0.0, 0.0]))[3] > 0


def test_server_answers_the_sender_over_udp_in_lockstep(first2000):
    phys = JsonPhysics(_world)
    server = JsonPhysicsServer(phys, port=0)
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # unbound, like ArduPilot's
    client.settimeout(2.0)
    try:
        client.sendto(b"not a servo packet", ("127.0.0.1", server.port))
        server.serve_once(1.0)
        for rec in first2000[:200]:
            client.sendto(bytes.fromhex(rec["raw_hex"]), ("127.0.0.1", server.port))
            assert server.serve_once(1.0)
            reply, addr = client.recvfrom(4096)
            assert addr == ("127.0.0.1", server.port)
            assert decode_state(reply)["timestamp"] == pytest.approx(
                (rec["frame_count"] + 1) / 1200
            )
    finally:
        client.close()
        server.close()
    assert phys.counters["bad"] == 1 and phys.counters["packets"] == 200
