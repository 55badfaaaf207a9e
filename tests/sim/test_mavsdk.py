"""Independent conformance: MAVSDK (the ``mavsdk`` package, a native MAVSDK build) as a ground
station discovers the stand-in as an ArduPilot autopilot, reads telemetry, arms and takes off.

Real sockets (UDP on loopback), the stand-in on the wall clock in a thread: MAVSDK has its own
timeouts, so simulated time cannot be used here.
"""

from __future__ import annotations

import math
import socket
import threading
import time

import pytest

mavsdk = pytest.importorskip("mavsdk", reason="the mavsdk package is not installed")

from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.autopilot import Autopilot  # noqa: E402
from mavsdk.plugins.action.action import Action  # noqa: E402
from mavsdk.plugins.telemetry.telemetry import Telemetry  # noqa: E402

from landerd.sim.autopilot import ArduCopterStandIn  # noqa: E402
from landerd.sim.autopilot_arming import BootTimes  # noqa: E402
from landerd.sim.mavlink_server import VehicleServer  # noqa: E402
from tests.sim.standin_gcs import make_world  # noqa: E402


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _wait(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.1)


def test_mavsdk_discovers_reads_telemetry_arms_and_takes_off():
    world = make_world()
    # copter.parm defaults: GPS navigation (MAVSDK sends no ODOMETRY); a quick simulated fix
    # and IMUs consistent at once (on the wall clock; the pre-arm wait is tested in simulated
    # time in test_fidelity.py)
    boot = BootTimes(
        ekf_init=2.0, attitude=3.0, gps_fix=3.0, imus_agree=0.0, imu_consistent_for=0.0
    )
    vehicle = ArduCopterStandIn(world, {}, loop_rate=200.0, boot=boot)
    port = _free_udp_port()
    server = VehicleServer(vehicle, [f"udpout:127.0.0.1:{port}"])
    stop = threading.Event()
    thread = threading.Thread(target=server.run_realtime, kwargs={"stop": stop.is_set}, daemon=True)
    thread.start()
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = sdk.first_autopilot(10.0)
        assert system is not None, "MAVSDK discovered no autopilot"
        assert system.has_autopilot()
        assert system.autopilot_type() == Autopilot.ARDUPILOT
        telemetry, action = Telemetry(system), Action(system)
        telemetry.set_rate_position(10.0)
        telemetry.set_rate_attitude_euler(10.0)
        _wait(lambda: telemetry.health().is_home_position_ok, 15.0, "home position")
        _wait(lambda: not math.isnan(telemetry.position().latitude_deg), 10.0, "a position")
        pos = telemetry.position()
        assert pos.latitude_deg == pytest.approx(-35.363262, abs=1e-4)
        assert pos.longitude_deg == pytest.approx(149.165237, abs=1e-4)
        assert abs(pos.relative_altitude_m) < 0.1
        heading = telemetry.attitude_euler().yaw_deg  # world yaw 0 faces east
        assert heading == pytest.approx(90.0, abs=2.0)
        action.set_takeoff_altitude(2.0)
        action.arm()
        _wait(telemetry.armed, 5.0, "armed")
        action.takeoff()
        _wait(lambda: telemetry.position().relative_altitude_m > 1.8, 20.0, "2 m altitude")
        assert vehicle.mode == "GUIDED" and not vehicle.land_complete
        assert world.truth[2] - world.vehicle.gear_height == pytest.approx(
            telemetry.position().relative_altitude_m, abs=0.2
        )
    finally:
        sdk.destroy()
        stop.set()
        thread.join(5.0)
        server.close()
    assert server.pack_errors == 0 and server.bad_packets == 0
