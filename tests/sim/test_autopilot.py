"""The ArduCopter stand-in: one test per ArduPilot behaviour landerd relies on.

Each behaviour is what a real ArduCopter 4.7-dev SITL did (../shared/reference/ardupilot-sitl);
the numbers compared with the recordings live in test_fidelity.py. Simulated time, real
MAVLink bytes (tests/sim/standin_gcs.py).
"""

from __future__ import annotations

import math
import socket

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from landerd.sim.autopilot_modes import MODES
from landerd.sim.mavlink_server import VehicleServer
from landerd.types import LandedState
from tests.sim.standin_gcs import Gcs, standin

ACCEPTED, DENIED, FAILED, UNSUPPORTED = 0, 2, 4, 3
ATTITUDE, LPN, EXT_SYS, SYS_STATUS, EKF, SERVO = 30, 32, 245, 1, 193, 36


def airborne(g: Gcs, altitude: float = 3.0) -> None:
    """GUIDED, armed, climbed by climb-rate setpoints, holding (thrust 0.5)."""
    g.ready_for_guided()
    assert g.set_mode("GUIDED") == ACCEPTED
    assert g.arm() == ACCEPTED
    g.stream(128, thrust=0.75)
    g.run(15, until=lambda: g.v.world.truth[2] > altitude)
    g.stream(128, thrust=0.5)
    g.run(2.0)
    assert not g.v.land_complete


def test_heartbeat_identifies_an_arducopter_quadrotor():
    _v, g = standin()
    g.run(1.5)
    hb = g.messages("HEARTBEAT")
    assert len(hb) == 2  # 1 Hz
    msg = hb[0][1]
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 1)
    assert (msg.type, msg.autopilot) == (
        mavlink.MAV_TYPE_QUADROTOR,
        mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
    )
    assert msg.custom_mode == MODES["STABILIZE"] and msg.base_mode & 1
    assert msg.system_status == mavlink.MAV_STATE_BOOT and msg.mavlink_version == 3
    g.run(3.0)
    assert g.messages("HEARTBEAT")[-1][1].system_status == mavlink.MAV_STATE_STANDBY


def test_modes_change_by_do_set_mode_and_every_command_is_acked():
    v, g = standin()
    assert g.set_mode("GUIDED") == ACCEPTED  # allowed while disarmed, before the EKF
    g.run(1.0)
    assert g.messages("HEARTBEAT")[-1][1].custom_mode == 4
    assert g.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 99).result == FAILED
    assert g.command(mavlink.MAV_CMD_DO_SET_MODE, 1, MODES["GUIDED_NOGPS"]).result == ACCEPTED
    assert v.mode == "GUIDED_NOGPS"
    assert g.command(mavlink.MAV_CMD_DO_FLIGHTTERMINATION, 1).result == UNSUPPORTED
    assert g.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, ATTITUDE, 20000).result == ACCEPTED
    acks = g.messages("COMMAND_ACK")
    assert len(acks) == 5
    assert all(m.target_system == 1 and m.target_component == 191 for _, m in acks)


def test_parameters_read_list_and_set_with_echo():
    v, g = standin(params={"GUID_OPTIONS": 0, "VISO_TYPE": 0})
    expected = {
        "GUID_OPTIONS": 0.0,
        "GUID_TIMEOUT": 3.0,
        "ATC_ANGLE_BOOST": 1.0,
        "WPNAV_SPEED_UP": 250.0,
        "WPNAV_SPEED_DN": 150.0,
        "LAND_SPEED": 50.0,
    }
    for name, value in expected.items():
        assert g.param_read(name) == value
    assert g.param_read("MOT_THST_HOVER") == pytest.approx(v.world.hover_throttle, abs=1e-6)
    assert g.param_read("NO_SUCH_PARAM") is None  # ArduPilot stays silent
    n = len(g.log)
    g.send(mavlink.MAVLink_param_request_list_message(1, 1))
    values = [m for _, m in g.log[n:] if m.get_type() == "PARAM_VALUE"]
    assert len(values) == values[0].param_count == len(v.params)
    assert sorted(m.param_index for m in values) == list(range(len(values)))
    n = len(g.log)
    g.param_set("GUID_OPTIONS", 8)
    echo = [m for _, m in g.log[n:] if m.get_type() == "PARAM_VALUE"]
    assert len(echo) == 1 and echo[0].param_id == "GUID_OPTIONS" and echo[0].param_value == 8
    assert echo[0].param_type == mavlink.MAV_PARAM_TYPE_INT32
    n = len(g.log)
    g.param_set("NO_SUCH_PARAM", 1)
    assert not [m for _, m in g.log[n:] if m.get_type() == "PARAM_VALUE"]


def test_arming_is_refused_without_a_position_estimate():
    v, g = standin()
    g.set_mode("GUIDED")
    g.run(1.0)
    assert g.arm() == FAILED  # EKF not aligned yet, the IMUs not yet consistent
    assert g.texts()[-4:] == [  # recording A at 5.03 s, in ArduPilot's order
        "Arm: Need Alt Estimate",
        "Arm: Accels inconsistent",
        "Arm: EKF attitude is bad",
        "Arm: AHRS: waiting for home",
    ]
    g.run(5.0)  # EKF has attitude, no origin, no ODOMETRY (recording A at 8.04 s)
    assert g.arm() == FAILED
    assert g.texts()[-2:] == ["Arm: Accels inconsistent", "Arm: AHRS: waiting for home"]
    g.origin()  # the origin sets home (recording A), but there is no position yet
    g.run(20.0)  # the IMUs are consistent by now
    assert v.home_set and g.messages("HOME_POSITION")
    assert g.arm() == FAILED and g.texts()[-1] == "Arm: Need Position Estimate"
    assert [m.severity for _, m in g.messages("STATUSTEXT") if m.text.startswith("Arm:")] == [2] * 7
    g.run(5.0)  # ArduPilot's own pre-arm report, every 30 s (recording A: at 30.4 s)
    assert [m.text for _, m in g.messages("STATUSTEXT", 29.0) if m.text.startswith("PreArm")] == [
        "PreArm: Need Position Estimate"
    ]
    g.odometry_hz = 30.0  # ODOMETRY: the EKF uses external nav
    g.run(1.0)
    assert "EKF3 IMU0 is using external nav data" in g.texts()
    assert v.ekf_flags() == 0x033F
    assert g.arm() == ACCEPTED and g.texts()[-1] == "Arming motors"
    assert v.world.armed


def test_run_prearm_checks_says_every_failing_check_and_sets_the_bit():
    v, g = standin()
    g.interval(SYS_STATUS, 2.0)
    g.run(1.0)
    n = len(g.log)
    assert g.command(mavlink.MAV_CMD_RUN_PREARM_CHECKS).result == ACCEPTED
    said = [m for _, m in g.log[n:] if m.get_type() == "STATUSTEXT"]
    assert [m.text for m in said] == [
        "PreArm: Need Alt Estimate",
        "PreArm: Accels inconsistent",
        "PreArm: EKF attitude is bad",
        "PreArm: AHRS: waiting for home",
    ]
    assert {m.severity for m in said} == {2}
    assert not v.world.armed
    g.ready_for_guided()
    g.run(1.0)
    assert g.messages("SYS_STATUS")[-1][1].onboard_control_sensors_health & 0x10000000
    n = len(g.log)
    assert g.command(mavlink.MAV_CMD_RUN_PREARM_CHECKS).result == ACCEPTED
    assert not [m for _, m in g.log[n:] if m.get_type() == "STATUSTEXT"]
    assert g.set_mode("GUIDED") == ACCEPTED and g.arm() == ACCEPTED
    assert g.command(mavlink.MAV_CMD_RUN_PREARM_CHECKS).result == 1  # TEMPORARILY_REJECTED


def test_a_single_imu_needs_no_consistency_wait_and_booted_long_ago_arms_at_once():
    from landerd.sim.autopilot_arming import BootTimes

    v, g = standin(params={"SIM_IMU_COUNT": 1})
    g.ready_for_guided()
    assert v.time < 8.0  # the EKF, not the IMUs, was what it waited for
    v, g = standin(boot=BootTimes.long_ago())
    g.ready_for_guided()
    assert v.time < 2.0
    assert g.set_mode("GUIDED") == ACCEPTED and g.arm() == ACCEPTED


def test_odometry_in_another_frame_is_not_external_navigation():
    v, g = standin()
    g.run(2.5)
    g.origin()
    for _ in range(60):
        x = v.world.truth
        g.send(
            mavlink.MAVLink_odometry_message(
                0,
                1,
                12,
                x[1],
                x[0],
                -x[2],
                [1, 0, 0, 0],
                0,
                0,
                0,
                0,
                0,
                0,
                [0.0] * 21,
                [0.0] * 21,
                0,
                2,
                100,
            )
        )
        g.run(0.033)
    assert v.counters["odometry_frame_refused"] == 60
    assert not v.position_ok()


def test_disarm_in_the_air_is_refused_unless_forced():
    v, g = standin()
    airborne(g)
    n = len(g.messages("STATUSTEXT"))
    assert g.disarm() == FAILED
    assert len(g.messages("STATUSTEXT")) == n and v.armed  # no text, still armed
    assert g.disarm(force=True) == ACCEPTED
    assert g.texts()[-1] == "Disarming motors"
    assert not v.world.armed
    z0 = v.world.truth[2]
    g.run(0.5)
    assert v.world.truth[5] < -3.0 and v.world.truth[2] < z0 - 1.0  # falling


def test_motors_stay_at_pwm_min_for_two_seconds_after_arming():
    v, g = standin()
    g.ready_for_guided()
    g.set_mode("GUIDED")
    g.interval(SERVO, 50)
    t_arm = v.time
    g.arm()
    g.stream(128, thrust=0.75)
    g.run(2.4)
    assert v.world.truth[2] == pytest.approx(v.world.vehicle.gear_height, abs=1e-6)  # still down
    g.run(0.6)
    first = next(t for t, m in g.messages("SERVO_OUTPUT_RAW", t_arm) if m.servo1_raw > 1000)
    assert first - t_arm == pytest.approx(2.0, abs=0.03)


def test_nav_takeoff_in_guided_climbs_to_the_altitude():
    v, g = standin()
    g.ready_for_guided()
    g.set_mode("GUIDED")
    g.interval(EXT_SYS, 5)
    assert g.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0).result == FAILED
    g.arm()
    assert g.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0).result == ACCEPTED
    g.run(12.0)
    assert v.world.truth[2] - v.world.vehicle.gear_height == pytest.approx(2.0, abs=0.1)
    states = [m.landed_state for _, m in g.messages("EXTENDED_SYS_STATE")]
    order = [s for i, s in enumerate(states) if i == 0 or s != states[i - 1]]
    assert order == [LandedState.ON_GROUND, LandedState.TAKEOFF, LandedState.IN_AIR]


def test_attitude_targets_are_ignored_outside_guided():
    v, g = standin()
    airborne(g)
    assert g.set_mode("LOITER") == ACCEPTED
    z0 = v.world.truth[2]
    g.stream(128, (0.0, 0.0, 0.5), 0.7)  # +1 m/s and yaw if it were used
    g.run(3.0)
    assert abs(v.world.truth[11]) < 0.02
    assert abs(v.world.truth[2] - z0) < 0.1
    assert v.counters["attitude_target_ignored_mode"] > 50


def test_mixed_rate_bits_or_throttle_ignore_fall_back_to_position_hold():
    v, g = standin()
    airborne(g)
    g.interval(0, 10)  # HEARTBEAT at 10 Hz to see base_mode
    for bad_mask in (129, 130, 132, 192):
        g.stream(128, (0.0, 0.0, 0.5), 0.6)
        g.run(2.0)
        assert v.world.truth[5] == pytest.approx(0.5, abs=0.08)
        assert -v.world.truth[11] == pytest.approx(0.5, abs=0.05)  # FRD +yaw is FLU -z
        assert not g.messages("HEARTBEAT", v.time - 0.15)[-1][1].base_mode & 8
        t_bad = v.time
        g.stream(bad_mask, (0.0, 0.0, 0.5), 0.6)
        g.run(1.0)
        assert abs(v.world.truth[5]) < 0.1 and abs(v.world.truth[11]) < 0.1, bad_mask  # holding
        assert g.messages("HEARTBEAT", t_bad + 0.2)[-1][1].base_mode & 8  # position controller
        assert not g.messages("STATUSTEXT", t_bad) and not g.messages("COMMAND_ACK", t_bad)
    assert v.counters["attitude_target_rejected"] >= 4 * 25


def test_climb_rate_mode_maps_thrust_to_climb_rate():
    v, g = standin()
    airborne(g, altitude=2.0)
    for thrust, climb in ((0.75, 1.25), (1.0, 2.5), (0.5, 0.0), (0.25, -0.75), (0.0, -1.5)):
        g.stream(128, thrust=thrust)
        g.run(3.5)
        assert v.world.truth[5] == pytest.approx(climb, abs=0.05), thrust


def test_thrust_as_thrust_with_and_without_angle_boost():
    v, g = standin(params={"MOT_HOVER_LEARN": 0})
    airborne(g)
    hover = g.param_read("MOT_THST_HOVER")
    g.param_set("GUID_OPTIONS", 8)
    true_hover = (
        v.world.truth_vehicle.mass
        * 9.80665
        / (4 * v.world.vehicle.thrust_max * v.world.scenario.truth.thrust_scale)
    )

    def accel(thrust: float, roll_rate: float = 0.0, boost: int = 1) -> float:
        g.param_set("ATC_ANGLE_BOOST", boost)
        g.stream(128, (roll_rate, 0.0, 0.0), thrust)
        g.run(0.35)  # tilt (roll rate 0.5 for 0.35 s: ~10 deg), then hold it
        g.stream(128, (0.0, 0.0, 0.0), thrust)
        g.run(0.3)
        vz0 = v.world.truth[5]
        g.run(0.5)
        return (v.world.truth[5] - vz0) / 0.5

    a_hover = accel(hover)
    assert a_hover == pytest.approx(9.80665 * (hover / true_hover - 1), abs=0.1)
    assert accel(hover + 0.1) > a_hover + 1.5  # no altitude loop: thrust is thrust
    g.param_set("GUID_OPTIONS", 0)
    g.stream(128, thrust=0.5)
    g.run(3.0)
    g.param_set("GUID_OPTIONS", 8)
    tilt_boost = accel(hover, roll_rate=0.5, boost=1)
    tilt = abs(v.world.truth[6])
    g.param_set("GUID_OPTIONS", 0)
    g.stream(128, (-0.5, 0, 0), 0.5)
    g.run(0.35)
    g.stream(128, thrust=0.5)
    g.run(3.0)
    g.param_set("GUID_OPTIONS", 8)
    tilt_plain = accel(hover, roll_rate=0.5, boost=0)
    assert tilt > math.radians(7)
    # boost divides by cos(tilt): the vertical thrust stays; without it the vehicle sinks
    assert tilt_boost == pytest.approx(a_hover, abs=0.25)
    assert tilt_plain == pytest.approx(
        a_hover - 9.80665 * (1 - math.cos(tilt)) * hover / true_hover, abs=0.25
    )


def test_zero_thrust_on_the_ground_idles_and_positive_thrust_takes_off():
    v, g = standin(params={"GUID_OPTIONS": 8})
    g.ready_for_guided()
    g.set_mode("GUIDED")
    g.arm()
    g.stream(128, thrust=0.0)
    g.run(5.0)
    assert v.land_complete and v.motor_pwm() == 1100  # ground idle at MOT_SPIN_ARM
    g.stream(128, thrust=0.6)
    g.run(2.0)
    assert not v.land_complete and v.world.truth[5] > 0.5


def test_guid_timeout_levels_holds_altitude_and_says_nothing():
    v, g = standin(params={"GUID_TIMEOUT": 0.5})
    airborne(g)
    g.interval(83, 50)  # ATTITUDE_TARGET
    g.stream(128, (0.2, 0.0, 0.0), 0.5)
    g.run(0.5)
    g.stop_stream()
    t_last = v.time
    z0 = v.world.truth[2]
    g.run(3.0)
    targets = g.messages("ATTITUDE_TARGET", t_last)
    left = next(t for t, m in targets if abs(m.body_roll_rate - 0.2) > 0.02) - t_last
    assert left == pytest.approx(0.5, abs=0.05)  # held until GUID_TIMEOUT, then levelled
    assert abs(v.world.truth[6]) < math.radians(1)
    assert abs(v.world.truth[2] - z0) < 0.1
    assert v.mode == "GUIDED" and not g.messages("STATUSTEXT", t_last)
    assert v.counters["guid_timeout"] == 1


def test_land_descends_at_land_speed_touches_down_and_disarms_itself():
    v, g = standin()
    airborne(g, altitude=4.0)
    g.interval(EXT_SYS, 5)
    g.stop_stream()
    assert g.set_mode("LAND") == ACCEPTED
    t_land = v.time
    g.run(3.0)
    assert v.world.truth[5] == pytest.approx(-0.5, abs=0.02)
    assert g.messages("EXTENDED_SYS_STATE", t_land + 0.3)[0][1].landed_state == LandedState.LANDING
    contact = g.run(20.0, until=lambda: v.world.contact != "air")
    disarmed = g.run(5.0, until=lambda: not v.armed)
    assert disarmed - contact == pytest.approx(2.1, abs=0.4)  # recording A: 2.09 s
    assert g.texts(contact)[-1] == "Disarming motors"
    assert g.messages("EXTENDED_SYS_STATE")[-1][1].landed_state == LandedState.ON_GROUND


def test_armed_on_the_ground_without_takeoff_disarms_after_disarm_delay():
    v, g = standin()
    g.ready_for_guided()
    g.set_mode("GUIDED")
    t_arm = v.time
    g.arm()
    t = g.run(15.0, until=lambda: not v.armed)
    assert t - t_arm == pytest.approx(10.0, abs=0.05)  # DISARM_DELAY counts from arming


def test_ekf_failsafe_lands_when_odometry_stops_for_long():
    v, g = standin()
    airborne(g)
    g.interval(EKF, 5)
    g.odometry_hz = 0.0
    t_stop = v.time
    g.run(2.0)  # recording C: a 2 s gap changes nothing
    assert v.mode == "GUIDED" and v.ekf_flags() == 0x033F
    g.run(7.0)
    assert v.mode == "LAND" and v.ekf_failsafe
    texts = g.texts(t_stop)
    assert texts[-2:] == ["EKF variance", "EKF Failsafe: changed to LAND Mode"]
    failsafe_t = next(t for t, m in g.messages("STATUSTEXT", t_stop) if m.text == "EKF variance")
    assert failsafe_t - t_stop == pytest.approx(7.99, abs=0.2)


def test_telemetry_at_requested_rates():
    v, g = standin()
    for msg_id, hz in ((ATTITUDE, 50), (LPN, 20), (EXT_SYS, 5), (SYS_STATUS, 2), (EKF, 2)):
        assert g.interval(msg_id, hz) == ACCEPTED
    g.run(2.0)
    assert not g.messages("LOCAL_POSITION_NED")  # no position estimate yet (as in recording A)
    g.ready_for_guided()
    t0 = v.time
    g.run(2.0)
    counts = {
        k: len(g.messages(k, t0))
        for k in (
            "ATTITUDE",
            "LOCAL_POSITION_NED",
            "EXTENDED_SYS_STATE",
            "SYS_STATUS",
            "EKF_STATUS_REPORT",
        )
    }
    expected = {"ATTITUDE": 100, "LOCAL_POSITION_NED": 40, "EXTENDED_SYS_STATE": 10}
    expected.update({"SYS_STATUS": 4, "EKF_STATUS_REPORT": 4})
    for name, n in expected.items():
        assert counts[name] in (n, n + 1), name  # both ends of the 2 s window count
    assert g.messages("EKF_STATUS_REPORT")[-1][1].flags == 0x033F
    assert g.messages("SYS_STATUS")[-1][1].onboard_control_sensors_health & 0x10000000  # prearm ok
    att = g.messages("ATTITUDE")[-1][1]
    assert set(np.diff([m.time_boot_ms for _, m in g.messages("ATTITUDE", t0)]).tolist()) == {20}
    assert abs(att.yaw - math.pi / 2) < 0.02  # world yaw 0 faces east: NED heading 90 deg
    assert g.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, ATTITUDE, -1).result == ACCEPTED
    g.run(1.0)
    assert not g.messages("ATTITUDE", v.time - 0.5)


def test_local_position_follows_the_mocap_frame():
    """The EKF fuses ODOMETRY: a mocap offset shows up in LOCAL_POSITION_NED, as on ArduPilot."""
    v, g = standin()
    g.ready_for_guided()
    g.interval(LPN, 20)
    g.odometry_offset = np.array([0.0, 0.5, 0.0])  # the mocap frame is 0.5 m off in y
    g.run(3.0)
    lpn = g.messages("LOCAL_POSITION_NED")[-1][1]
    assert lpn.x == pytest.approx(v.world.truth[1] + 0.5, abs=0.02)  # north = world y


def test_reboot_forgets_navigation_and_refuses_while_armed():
    v, g = standin()
    g.ready_for_guided()
    g.set_mode("GUIDED")
    assert g.arm() == ACCEPTED
    assert g.command(mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1).result == FAILED
    assert g.disarm() == ACCEPTED
    g.odometry_hz = 0.0
    g.param_set("GUID_OPTIONS", 8)
    assert g.command(mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1).result == ACCEPTED
    assert v.time == 0.0 and v.mode == "STABILIZE" and not v.home_set and v.ekf_origin is None
    assert g.param_read("GUID_OPTIONS") == 8  # parameters survive, as in EEPROM
    g.ready_for_guided()
    assert g.arm() == ACCEPTED


def test_bad_input_never_raises_and_every_command_is_still_acked():
    v, g = standin()
    nan = float("nan")
    for cmd in (176, 400, 22, 511, 512, 246):
        assert g.command(cmd, nan, nan, nan, nan, nan, nan, nan).result in (
            DENIED,
            FAILED,
            UNSUPPORTED,
        )
    g.send(mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 128, [nan] * 4, nan, nan, nan, nan))
    g.send(mavlink.MAVLink_param_set_message(1, 1, b"GUID_OPTIONS", nan, 9))
    assert g.param_read("GUID_OPTIONS") == 0.0
    assert v.counters.get("command_bad_params", 0) >= 1
    # random datagrams into the real socket server: parsed, dropped, counted, never raised
    server = VehicleServer(v, ["udpin:127.0.0.1:0"])
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        rng = np.random.default_rng(7)
        for _ in range(200):
            data = bytes(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8))
            sock.sendto(b"\xfd" + data, ("127.0.0.1", server.udp_ports[0]))
            server.advance(0.005)
    finally:
        sock.close()
        server.close()
    assert server.bad_packets > 0 and v.armed is False
