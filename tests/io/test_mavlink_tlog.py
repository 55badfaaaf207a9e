"""The real ArduCopter SITL recordings through landerd's MAVLink parser: signs and frames.

Ground truth is SIM_STATE (the simulator's own truth, NED/FRD) converted by the physical
definitions (world x east, y north, z up; ENU yaw counter-clockwise from east = 90 deg minus
the compass heading), not by the functions under test.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from landerd.config import LinkConfig
from landerd.io import autopilot_readiness as readiness
from landerd.io import mavlink as mv
from landerd.io import mavlink_codec as codec
from landerd.types import LandedState, Pose, Setpoint, wrap_angle

# the project's shared/ lies beside the repository (CI runs a fresh clone with shared/ beside it)
REF = Path(__file__).resolve().parents[3] / "shared" / "reference" / "ardupilot-sitl"


@pytest.fixture(scope="module", autouse=True)
def _recordings() -> None:
    """Missing recordings are a failure: these tests can always run where CI runs."""
    assert REF.is_dir(), f"the reference recordings are not at {REF} (../shared beside the repo)"


EARTH_R = 6378137.0
ORIGIN_C = (-353632621, 1491652374, 584.09)  # recording C's SET_GPS_GLOBAL_ORIGIN


def tlog_frames(path: Path) -> Iterator[tuple[float, int, bytes]]:
    """(unix s, direction 0 = from the vehicle / 1 = sent by the recorder, raw frame)."""
    data = path.read_bytes()
    i = 0
    while i < len(data):
        (ts,) = struct.unpack(">Q", data[i : i + 8])
        i += 8
        if data[i] == 0xFD:
            size = 12 + data[i + 1] + (13 if data[i + 2] & 1 else 0)
        else:
            size = 8 + data[i + 1]
        yield ts / 1e6, ts & 3, data[i : i + size]
        i += size


def decode(frame: bytes, parser: mavlink2.MAVLink):
    return parser.parse_char(frame)


def truth_world(sim) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SIM_STATE -> world position (from ORIGIN_C), euler (roll, pitch, yaw ENU), velocity."""
    lat0, lon0, alt0 = ORIGIN_C
    north = math.radians((sim.lat_int - lat0) * 1e-7) * EARTH_R
    east = math.radians((sim.lon_int - lon0) * 1e-7) * EARTH_R * math.cos(math.radians(lat0 * 1e-7))
    up = sim.alt - alt0
    # FRD roll right = FLU roll right; FRD pitch nose up = FLU pitch negative (about y left);
    # heading clockwise from north -> ENU yaw counter-clockwise from east.
    euler = np.array([sim.roll, -sim.pitch, math.pi / 2 - sim.yaw])
    return np.array([east, north, up]), euler, np.array([sim.ve, sim.vn, -sim.vd])


def angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(np.asarray(wrap_angle(np.asarray(a) - np.asarray(b))))


@pytest.fixture(scope="module")
def recording_c() -> list[tuple[float, int, bytes, object]]:
    parser = mavlink2.MAVLink(None)
    out = []
    for t, direction, frame in tlog_frames(REF / "C_extnav.tlog"):
        out.append((t, direction, frame, decode(frame, parser)))
    return out


def test_recorded_odometry_decodes_to_the_truth_it_came_from(recording_c) -> None:
    newest_sim = None
    checked = 0
    for _t, direction, _frame, msg in recording_c:
        kind = msg.get_type()
        if kind == "SIM_STATE":
            newest_sim = msg
        elif kind == "ODOMETRY" and direction == 1 and newest_sim is not None:
            assert (msg.frame_id, msg.child_frame_id) == (20, 12)
            pos, euler, vel = codec.decode_odometry(msg)
            t_pos, t_euler, t_vel = truth_world(newest_sim)
            assert pos == pytest.approx(t_pos, abs=0.03)  # truth quantised to ~1.1 cm
            assert angle_diff(euler, t_euler).max() < 1e-3
            assert vel is not None and vel == pytest.approx(t_vel, abs=1e-3)
            # Our encoder reproduces what ArduPilot accepted, field for field.
            ours = codec.encode_odometry(Pose(0.0, pos, euler), vel, msg.time_usec)
            assert (ours.frame_id, ours.child_frame_id) == (msg.frame_id, msg.child_frame_id)
            assert [ours.x, ours.y, ours.z] == pytest.approx([msg.x, msg.y, msg.z], abs=1e-5)
            assert ours.q == pytest.approx(list(msg.q), abs=1e-5)
            assert [ours.vx, ours.vy, ours.vz] == pytest.approx([msg.vx, msg.vy, msg.vz], abs=1e-4)
            assert ours.estimator_type == msg.estimator_type and ours.quality == msg.quality
            assert math.isnan(ours.pose_covariance[0]) and math.isnan(msg.pose_covariance[0])
            checked += 1
    assert checked > 1800  # 1,876 sent


def test_telemetry_parsed_from_recording_c_matches_sim_state(recording_c) -> None:
    """Every vehicle frame of C through MavlinkLink.feed; compare with SIM_STATE as it runs."""
    link = mv.MavlinkLink(LinkConfig())
    t0 = recording_c[0][0]
    yaw_err, pos_err, max_up = [], [], -math.inf
    in_air_states = set()
    for t, direction, frame, msg in recording_c:
        if direction != 0:
            continue
        link.feed(frame, now=t)
        if msg.get_type() != "SIM_STATE" or t - t0 < 10.0:
            continue
        tel, status = link.telemetry, link.status
        t_pos, t_euler, _ = truth_world(msg)
        assert tel.euler is not None
        yaw_err.append(angle_diff(tel.euler, t_euler).max())
        fresh = status.position_t is not None and t - status.position_t < 0.1
        if status.position is not None and fresh and t - t0 < 49.0:  # before the 20 s gap
            pos_err.append(np.linalg.norm(status.position - t_pos))
            max_up = max(max_up, status.position[2])
        if tel.armed:
            in_air_states.add(tel.landed)
    assert np.percentile(yaw_err, 99) < math.radians(1.5)
    # The EKF tracked the mocap truth within cm while ODOMETRY flowed.
    assert np.percentile(pos_err, 99) < 0.05
    assert 1.7 < max_up < 2.6  # the 2 m GUIDED takeoff, positive up in the world frame
    assert LandedState.IN_AIR in in_air_states
    final = link.telemetry
    assert (final.mode, final.armed, final.landed) == ("LAND", False, LandedState.ON_GROUND)
    counters = link.status.counters
    assert counters.get("bad_data", 0) == 0 and counters.get("handler_errors", 0) == 0
    assert counters.get("foreign_source", 0) == 0
    assert counters.get("autopilot_reboots", 0) == 0  # the 0.18 s recorder stall is no reboot
    assert link.status.origin_acknowledged


def test_rate_step_signs_in_recording_a() -> None:
    """Yaw +1.0 rad/s FRD (clockwise from above) is a negative FLU yaw rate; heading rises."""
    parser = mavlink2.MAVLink(None)
    sp_parser = mavlink2.MAVLink(None)
    link = mv.MavlinkLink(LinkConfig())
    yaw_rate_cmd_t = None
    rates_after: list[np.ndarray] = []
    yaws_after: list[float] = []
    for t, direction, frame in tlog_frames(REF / "A_builtin.tlog"):
        if direction == 1:
            msg = decode(frame, sp_parser)
            if msg.get_type() == "SET_ATTITUDE_TARGET" and msg.body_yaw_rate > 0.99:
                rates_flu, thrust, mask = codec.decode_setpoint(msg)
                assert mask == codec.TYPE_MASK_BODY_RATES
                assert rates_flu == pytest.approx([0.0, 0.0, -1.0], abs=1e-6)
                # Encoding the decoded setpoint gives back the recorded fields.
                ours = codec.encode_setpoint(
                    Setpoint(0.0, rates_flu, 0.0, thrust), msg.time_boot_ms
                )
                assert ours.type_mask == msg.type_mask and ours.q == pytest.approx(list(msg.q))
                assert [ours.body_roll_rate, ours.body_pitch_rate, ours.body_yaw_rate] == (
                    pytest.approx([msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate])
                )
                assert ours.thrust == pytest.approx(msg.thrust)
                yaw_rate_cmd_t = yaw_rate_cmd_t or t
            continue
        if direction != 0:
            continue
        link.feed(frame, now=t)
        msg = decode(frame, parser)
        if yaw_rate_cmd_t is not None and msg.get_type() == "ATTITUDE":
            dt = t - yaw_rate_cmd_t
            if 0.5 < dt < 0.9:
                rates_after.append(link.telemetry.body_rates)
                yaws_after.append(link.telemetry.euler[2])
            if dt > 1.0:
                break
    assert rates_after, "yaw step not found in recording A"
    wz = np.array([r[2] for r in rates_after])
    assert np.all(wz < -0.9)  # measured ~ -1.15 (18 % overshoot)
    assert np.all(np.diff(np.unwrap(yaws_after)) < 0)  # world yaw falls as the heading rises


def test_heartbeat_modes_and_arming_in_recording_a() -> None:
    parser = mavlink2.MAVLink(None)
    states: list[tuple[str, bool]] = []
    for _t, direction, frame in tlog_frames(REF / "A_builtin.tlog"):
        msg = decode(frame, parser)
        if direction == 0 and msg.get_type() == "HEARTBEAT":
            state = codec.heartbeat_state(msg)
            if not states or states[-1] != state:
                states.append(state)
    expected = [
        ("STABILIZE", False),
        ("GUIDED", False),
        ("GUIDED", True),
        ("LOITER", True),
        ("GUIDED", True),
        ("LAND", True),
        ("LAND", False),
    ]
    it = iter(states)
    assert all(s in it for s in expected), states  # in this order


def test_recording_a_parameters_are_refused_with_names() -> None:
    rows = (REF / "A_builtin_params.csv").read_text().splitlines()[1:]
    params = {r.split(",")[1]: float(r.split(",")[2]) for r in rows}
    verdict = readiness.readiness_verdict({n: params[n] for n in readiness.READINESS_PARAMS}, 0.5)
    assert not verdict.ok
    text = verdict.message()
    assert "GUID_OPTIONS" in text and "GUID_OPTIONS = 8" in text
    assert "ATC_ANGLE_BOOST" in text and "ATC_ANGLE_BOOST = 0" in text
    assert verdict.hover_throttle == pytest.approx(0.39)
    assert any("GUID_TIMEOUT" in w for w in verdict.warnings)
