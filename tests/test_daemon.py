"""The daemon as a real process against loopback peers: a VICON sender of real-format
datagrams and a pymavlink peer playing ArduPilot's end (heartbeat, parameters, acks).

Each test stands alone: the checks that never command the vehicle share one idle daemon
(``idle``, module scope: nothing they do changes its state); every test that arms, aborts,
kills the worker or stops the daemon gets a daemon of its own (``fresh``, or ``armed``: fresh
and armed by the CLI). Refusal runs its own daemon with GUID_OPTIONS = 0.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from landerd.bench.daemon import COPTER_MODES, hovering_poses, loopback_daemon
from landerd.io.frames import quaternion_ned_from_enu_euler
from tests.landerd_cli import run_landerd

pytestmark = pytest.mark.slow

RATE = 10.0
DRONE = (0.5, -0.3, 1.2)  # world ENU, m
EULER = (0.1, 0.1, 0.3)  # roll, pitch, yaw (world/FLU), rad: tilted, so the NMPC must level it
HOVER = 0.39


def _daemon(workdir: Path):
    return loopback_daemon(
        workdir,
        overrides={"daemon.rate_hz": RATE},
        drone_euler=EULER,
        poses=hovering_poses(drone=DRONE, drone_euler=EULER),
    )


@pytest.fixture(scope="module")
def idle(tmp_path_factory: pytest.TempPathFactory):
    """Never commanded: for the checks that leave the daemon as they found it."""
    with _daemon(tmp_path_factory.mktemp("idle")) as peers:
        yield peers


@pytest.fixture
def fresh(tmp_path: Path):
    """A daemon of its own, its solver ready (as an operator waits before `arm`: without it the
    first ticks fly the fallback and a slow machine's takeoff can abort on solver failures)."""
    with _daemon(tmp_path) as peers:
        peers[0].wait_status(lambda s: s["worker"]["ready"], 60.0)
        yield peers


@pytest.fixture
def armed(fresh):
    """Armed by the operator's CLI, taking off, setpoints flowing."""
    daemon, ap, _ = fresh
    t_arm = time.monotonic()
    out = run_landerd("arm", "--socket", str(daemon.socket))
    assert out.returncode == 0, out.stderr
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and len(ap.messages("SET_ATTITUDE_TARGET", t_arm)) < 10:
        time.sleep(0.1)
    status = daemon.request("status")
    assert status["phase"].lower() == "takeoff", (status["counters"], status["pilot"])
    return fresh


def test_streams_before_any_command(idle) -> None:
    daemon, ap, _ = idle
    t0 = time.monotonic()
    time.sleep(3.2)
    beats = ap.companion_heartbeats(t0)
    assert 2 <= len(beats) <= 5  # 1 Hz while the loop is healthy
    hb = beats[-1].msg
    assert hb.type == ap.mavlink.MAV_TYPE_ONBOARD_CONTROLLER
    assert hb.autopilot == ap.mavlink.MAV_AUTOPILOT_INVALID
    odo = ap.messages("ODOMETRY", t0)
    rate = len(odo) / (odo[-1].t - odo[0].t)
    assert 30.0 <= rate <= 50.0
    m = odo[-1].msg
    assert (m.frame_id, m.child_frame_id) == (20, 12)  # MAV_FRAME_LOCAL_FRD, MAV_FRAME_BODY_FRD
    # NED = (north = y, east = x, down = -z) of the ENU mocap pose.
    assert np.allclose([m.x, m.y, m.z], [DRONE[1], DRONE[0], -DRONE[2]], atol=1e-6)
    q = np.array(m.q)
    q_expected = quaternion_ned_from_enu_euler(np.array(EULER))
    assert min(np.abs(q - q_expected).max(), np.abs(q + q_expected).max()) < 1e-6
    # The vehicle may be airborne under someone else: nothing is commanded on our own.
    assert ap.messages("SET_ATTITUDE_TARGET") == []
    assert not any(c[1] == ap.mavlink.MAV_CMD_COMPONENT_ARM_DISARM for c in ap.commands)
    status = daemon.request("status")
    assert status["ready"] and status["refused"] is None and status["worker"]["ready"]
    assert status["pilot"]["pose_age"] < 0.5  # the estimator sees the mocap stream


def test_control_socket_rejects_garbage_and_lives(idle) -> None:
    daemon, _, _ = idle
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(5)
        s.connect(str(daemon.socket))
        s.sendall(b"{not json\n" + json.dumps({"cmd": "fly-away"}).encode() + b"\n")
        f = s.makefile()
        replies = f.readline(), f.readline()
    bad_json, unknown = (json.loads(r) for r in replies)
    assert not bad_json["ok"] and "JSON" in bad_json["error"]
    assert not unknown["ok"] and "unknown command" in unknown["error"]
    assert oct(daemon.socket.stat().st_mode & 0o777) == oct(0o660)
    assert daemon.request("status")["ok"]


def test_land_before_arm_is_refused_by_the_cli(idle) -> None:
    daemon, _, _ = idle
    out = run_landerd("land", "--socket", str(daemon.socket))
    assert out.returncode == 1
    assert "refused" in out.stderr and "HOLD" in out.stderr


def test_arm_then_setpoints_at_rate_with_frames_and_signs(fresh) -> None:
    daemon, ap, _ = fresh
    t_arm = time.monotonic()
    out = run_landerd("arm", "--socket", str(daemon.socket))
    assert out.returncode == 0, out.stderr
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and len(ap.messages("SET_ATTITUDE_TARGET", t_arm)) < 30:
        time.sleep(0.1)
    cmds = [c for c in ap.commands if c[0] >= t_arm]
    assert any(
        c[1] == ap.mavlink.MAV_CMD_DO_SET_MODE and c[2][1] == COPTER_MODES["GUIDED"] for c in cmds
    )
    assert any(c[1] == ap.mavlink.MAV_CMD_COMPONENT_ARM_DISARM and c[2][0] == 1 for c in cmds)
    sat = ap.messages("SET_ATTITUDE_TARGET", t_arm)
    assert len(sat) >= 30
    periods = np.diff([r.t for r in sat])
    assert abs(np.median(periods) - 1 / RATE) < 0.01
    assert all(r.msg.type_mask == 0x80 for r in sat)
    assert all(0.0 < r.msg.thrust <= 1.0 for r in sat)
    first = sat[:8]
    # Below the hold altitude: the takeoff climbs, so thrust above hover.
    assert np.median([r.msg.thrust for r in first]) > HOVER
    # Rolled right and pitched nose-down (FLU) while the reference is level: the NMPC rolls
    # back (FRD roll rate < 0, same axis) and pitches back (FLU pitch rate < 0, FRD > 0).
    assert np.median([r.msg.body_roll_rate for r in first]) < 0
    assert np.median([r.msg.body_pitch_rate for r in first]) > 0
    status = json.loads(run_landerd("status", "--json", "--socket", str(daemon.socket)).stdout)
    assert status["phase"].lower() == "takeoff"
    assert status["loop"]["setpoints"] >= 30
    human = run_landerd("status", "--socket", str(daemon.socket))
    assert human.returncode == 0 and "takeoff" in human.stdout.lower()


def test_abort_goes_around_and_a_second_abort_is_refused(armed) -> None:
    daemon, _, _ = armed
    out = run_landerd("abort", "--socket", str(daemon.socket))
    assert out.returncode == 0, out.stderr
    assert "going around" in out.stdout
    assert daemon.request("status")["phase"].lower() == "abort"
    again = run_landerd("abort", "--socket", str(daemon.socket))
    assert again.returncode == 1 and "refused" in again.stderr and "already" in again.stderr


def test_sigkilled_worker_is_restarted_and_the_mission_aborts(armed) -> None:
    daemon, ap, _ = armed
    before = daemon.request("status")
    pid = before["worker"]["pid"]
    os.kill(pid, signal.SIGKILL)
    after = daemon.wait_status(
        lambda s: s["worker"]["restarts"] >= 1 and s["worker"]["ready"], timeout=90
    )
    assert after["worker"]["pid"] != pid
    assert after["counters"].get("worker_died", 0) == 1
    assert after["phase"].lower() in ("abort", "hold")
    # Setpoints never stopped: the pilot's fallback flew while the solver was away.
    t = time.monotonic()
    time.sleep(1.0)
    assert len(ap.messages("SET_ATTITUDE_TARGET", t)) >= 0.7 * RATE


def test_sigterm_lands_airborne_vehicle_and_leaves_a_readable_log(armed) -> None:
    daemon, ap, _ = armed
    ap.airborne = True  # EXTENDED_SYS_STATE now says IN_AIR
    time.sleep(1.0)
    status = daemon.request("status")
    assert status["link"]["landed"] == "IN_AIR"
    ticks = status["loop"]["ticks"]
    answered = status["worker"]["answered"]
    t_stop = time.monotonic()

    # ArduPilot's LAND takes the vehicle down 1.5 s after the mode change.
    def land_when_told() -> None:
        while ap.mode_name != "LAND" and time.monotonic() < t_stop + 5:
            time.sleep(0.02)
        time.sleep(1.5)
        ap.airborne = False

    lander = threading.Thread(target=land_when_told, daemon=True)
    lander.start()
    assert daemon.stop(signal.SIGTERM) == 0, daemon.output()
    t_exit = time.monotonic()
    lander.join()
    assert ap.mode_name == "LAND"
    t_land = next(t for t, mode in ap.mode_changes if mode == "LAND")
    assert not ap.messages("SET_ATTITUDE_TARGET", t_land + 0.01)  # stopped commanding first
    assert t_land >= t_stop
    # ODOMETRY kept flowing while LAND flew on it, and the daemon left once it was down.
    during = ap.messages("ODOMETRY", t_land + 0.1)
    assert len(during) >= 30 * 1.0
    assert 1.5 <= t_exit - t_land <= 4.0
    logs = daemon.flight_logs()
    assert len(logs) == 1
    counts: dict[str, int] = {}
    steps = []
    with logs[0].open("rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None  # a finished file: summary and index written
        for _, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/landerd/step":
                steps.append(json.loads(message.data))
    # One step record per tick (a few more ran between the status and the signal), on the
    # schedule: as many as rate x the time they span.
    assert ticks <= len(steps) <= ticks + 2 * RATE
    span = steps[-1]["t"] - steps[0]["t"]
    assert abs(len(steps) - (1 + span * RATE)) <= 2
    # One horizon per solved tick; nearly every tick since arm was solved (the rest: the
    # worker's restart and the odd late answer, flown by the fallback).
    flying_steps = [r for r in steps if r["phase"].lower() != "idle"]
    solved = [r for r in flying_steps if r["solution"] is not None]
    assert counts["/horizon"] == len(solved) >= answered
    assert len(solved) >= 0.5 * len(flying_steps) > 0
    assert all(r["setpoint"] is not None for r in flying_steps)  # no tick without a setpoint
    assert counts.get("/vicon/drone", 0) > 50
    assert counts.get("/mavlink/TELEMETRY", 0) >= ticks


def test_refuses_without_thrust_as_thrust(tmp_path: Path) -> None:
    with loopback_daemon(tmp_path, params={"GUID_OPTIONS": 0.0}) as (daemon, ap, _):
        status = daemon.request("status")
        assert status["refused"] and "GUID_OPTIONS" in status["refused"]
        out = run_landerd("arm", "--socket", str(daemon.socket))
        assert out.returncode == 1
        assert "GUID_OPTIONS" in out.stderr and "8" in out.stderr
        time.sleep(0.5)
        assert ap.messages("SET_ATTITUDE_TARGET") == []
        assert ap.messages("ODOMETRY")  # still feeding the autopilot's EKF
        assert daemon.stop(signal.SIGTERM) == 0


def test_cli_says_when_the_daemon_is_not_running(tmp_path: Path) -> None:
    for cmd in ("arm", "land", "abort", "status"):
        out = run_landerd(cmd, "--socket", str(tmp_path / "none.sock"))
        assert out.returncode == 2
        assert "not running" in out.stderr


def test_bad_config_is_one_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("daemon: {rate_hz: 500}\n")
    out = run_landerd("run", "--config", str(bad), "--socket", str(tmp_path / "s.sock"))
    assert out.returncode == 2
    assert "daemon.rate_hz" in out.stderr and "<= 100" in out.stderr


def test_systemd_notify_and_an_orphaned_guided_vehicle(tmp_path: Path) -> None:
    """Restarted mid-flight: READY=1 once linked with poses, WATCHDOG=1 per healthy tick, the
    vehicle found airborne in GUIDED is handed to LAND (never armed), STOPPING=1 on SIGTERM."""
    path = tmp_path / "notify.sock"
    manager = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    manager.bind(str(path))
    manager.settimeout(0.2)
    received: list[tuple[float, str]] = []
    done = threading.Event()

    def listen() -> None:  # as systemd does: read every datagram as it comes
        while not done.is_set():
            with contextlib.suppress(TimeoutError):
                received.append((time.monotonic(), manager.recv(4096).decode()))

    listener = threading.Thread(target=listen, daemon=True)
    listener.start()
    try:
        with loopback_daemon(
            tmp_path, airborne=True, mode="GUIDED", env={"NOTIFY_SOCKET": str(path)}
        ) as (daemon, ap, _):
            deadline = time.monotonic() + 5
            while ap.mode_name != "LAND" and time.monotonic() < deadline:
                time.sleep(0.05)
            assert ap.mode_name == "LAND"
            arms = [c for c in ap.commands if c[1] == ap.mavlink.MAV_CMD_COMPONENT_ARM_DISARM]
            assert not [c for c in arms if c[2][0] == 1]
            assert daemon.request("status")["counters"]["orphaned_guided"] == 1
            t0 = time.monotonic()
            time.sleep(1.0)
            t1 = time.monotonic()
            assert daemon.stop(signal.SIGTERM) == 0
        time.sleep(0.3)
    finally:
        done.set()
        listener.join(2)
        manager.close()
    states = [m for _, m in received if m != "WATCHDOG=1"]  # pings start with the loop
    assert states == ["READY=1\nSTATUS=linked, receiving poses", "STOPPING=1"]
    beats = [t for t, m in received if m == "WATCHDOG=1" and t0 <= t <= t1]
    assert len(beats) >= 0.8 * (t1 - t0) * 10  # one per healthy tick at 10 Hz


def test_a_solver_that_keeps_dying_hands_the_vehicle_to_land(tmp_path: Path) -> None:
    """The failsafe ladder: one lost solver aborts to hold; three within a minute: LAND."""
    with loopback_daemon(tmp_path) as (daemon, ap, _):
        assert daemon.request("arm")["ok"]
        daemon.wait_status(lambda s: s["loop"]["setpoints"] > 5, 30)
        ap.airborne = True
        for n in (1, 2, 3):
            pid = daemon.request("status")["worker"]["pid"]
            os.kill(pid, signal.SIGKILL)
            status = daemon.wait_status(
                lambda s, n=n: s["worker"]["restarts"] >= n and s["worker"]["ready"], 90
            )
        deadline = time.monotonic() + 5
        while ap.mode_name != "LAND" and time.monotonic() < deadline:
            time.sleep(0.05)
        assert ap.mode_name == "LAND"
        t_land = next(t for t, mode in ap.mode_changes if mode == "LAND")
        time.sleep(1.0)
        status = daemon.request("status")
        assert status["counters"]["handover_to_autopilot"] == 1
        assert status["counters"]["worker_died"] == 3
        assert not ap.messages("SET_ATTITUDE_TARGET", t_land + 0.2)  # ArduPilot has it now
        assert daemon.stop(signal.SIGTERM) == 0
