"""Fly a real ArduCopter SITL on the simulated world through the JSON physics (a script).

Run inside a network namespace with only loopback (SITL binds 0.0.0.0), e.g.::

    unshare -rn sh -c 'ip link set lo up && python tests/sim/ardupilot_json_flight.py ARDUCOPTER DIR'

It serves the world on UDP 9002, starts ``arducopter --model JSON:127.0.0.1`` with
landerd/sim/sitl_params.parm, connects on TCP 5760 as landerd does (sysid 1, compid 191),
sends the origin and the world's pose as ODOMETRY (external navigation), arms in GUIDED, takes
off to 1 m, lands, and prints one JSON line with what happened.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil

from landerd.io.mavlink import enu_to_ned, flu_to_frd, quaternion_ned_from_enu_euler
from landerd.sim.json_physics import JsonPhysics, JsonPhysicsServer
from landerd.sim.scenario import builtin
from landerd.sim.world import World
from landerd.types import rotation_matrix

PARAMS = Path(__file__).resolve().parents[2] / "landerd" / "sim" / "sitl_params.parm"


def main(binary: str, workdir: str) -> int:
    # the physics thread answers SITL's lockstep while this thread reads MAVLink and another
    # sends ODOMETRY: a 5 ms GIL switch interval held SITL's IMU samples back unevenly
    sys.setswitchinterval(0.0005)
    physics = JsonPhysics(lambda: World(builtin("static"), seed=1), frame="x")
    server = JsonPhysicsServer(physics, port=9002)
    stop = threading.Event()
    threading.Thread(target=server.serve, args=(stop.is_set,), daemon=True).start()
    sitl_log = open(Path(workdir) / "sitl.txt", "w")  # noqa: SIM115 - closed in finally
    sitl = subprocess.Popen(
        [binary, "-w", "--model", "JSON:127.0.0.1", "--speedup", "1", "--defaults", str(PARAMS),
         "-I0", "--sim-address=127.0.0.1"],
        cwd=workdir, stdout=sitl_log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    result: dict = {"armed": False, "max_alt": 0.0, "landed_disarmed": False, "texts": []}
    try:
        link = None
        for _ in range(100):
            try:
                link = mavutil.mavlink_connection("tcp:127.0.0.1:5760", source_system=1,
                                                  source_component=191, autoreconnect=False)  # fmt: skip
                break
            except OSError:
                time.sleep(0.2)
        assert link is not None, "SITL never listened on 5760"
        link.wait_heartbeat(timeout=60)
        mav = link.mav

        def odometry_loop() -> None:
            next_origin = 0.0
            while not stop.is_set():
                w = physics.world
                x = w.truth
                n, e, d = enu_to_ned(x[0:3] - physics._home)
                q = quaternion_ned_from_enu_euler(x[6:9])
                v_body = flu_to_frd(rotation_matrix(*x[6:9]).T @ x[3:6])
                cov = [float("nan")] + [0.0] * 20
                mav.odometry_send(int(time.time() * 1e6), 20, 12, n, e, d, q, *v_body,
                                  *flu_to_frd(x[9:12]), cov, cov, 0, 2, 100)  # fmt: skip
                if time.monotonic() > next_origin and not result.get("origin"):
                    next_origin = time.monotonic() + 2.0
                    mav.set_gps_global_origin_send(1, -353632621, 1491652374, 584090, 0)
                time.sleep(1 / 30)

        threading.Thread(target=odometry_loop, daemon=True).start()
        for msg_id, hz in ((30, 20), (32, 20), (245, 5), (193, 2)):
            mav.command_long_send(1, 1, 511, 0, msg_id, 1e6 / hz, 0, 0, 0, 0, 0)

        def pump(seconds: float, until=None):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                m = link.recv_match(blocking=True, timeout=0.2)
                if m is None:
                    continue
                kind = m.get_type()
                if kind == "STATUSTEXT":
                    result["texts"].append(m.text)
                elif kind == "GPS_GLOBAL_ORIGIN":
                    result["origin"] = True
                elif kind == "LOCAL_POSITION_NED":
                    result["max_alt"] = max(result["max_alt"], -m.z)
                elif kind == "HEARTBEAT" and m.get_srcComponent() == 1:
                    result["armed"] = result["armed"] or bool(m.base_mode & 128)
                    result["armed_now"] = bool(m.base_mode & 128)
                if until is not None and until(m):
                    return m
            return None

        ekf = pump(
            120, lambda m: m.get_type() == "EKF_STATUS_REPORT" and (m.flags & 0x033F) == 0x033F
        )
        assert ekf is not None, "EKF never used external navigation"
        mav.command_long_send(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0)  # GUIDED
        for _ in range(40):  # SITL's IMU consistency checks can hold arming ~20 s
            mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            ack = pump(2.0, lambda m: m.get_type() == "COMMAND_ACK" and m.command == 400)
            if ack is not None and ack.result == 0:
                break
        else:
            raise AssertionError(f"arming was refused for 80 s: {result['texts'][-6:]}")
        mav.command_long_send(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, 1.0)  # NAV_TAKEOFF 1 m
        pump(20, lambda m: result["max_alt"] > 0.9)
        pump(3)
        mav.command_long_send(1, 1, 176, 0, 1, 9, 0, 0, 0, 0, 0)  # LAND
        pump(
            40,
            lambda m: (
                m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1 and not m.base_mode & 128
            ),
        )
        result["landed_disarmed"] = result.get("armed_now") is False
        result["physics"] = physics.counters
        result["world_outcome"] = physics.world.outcome
    finally:
        stop.set()
        sitl.terminate()
        try:
            sitl.wait(10)
        except subprocess.TimeoutExpired:
            sitl.kill()
        server.close()
        sitl_log.close()
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
