"""MavlinkLink against the project's ArduCopter stand-in (landerd/sim) over loopback UDP.

The stand-in runs on the wall clock in a thread, as ``landerd sim-world`` runs it; the link does
what the daemon does: refuse on default parameters, fix them, forward mocap, arm, fly a setpoint.
"""

from __future__ import annotations

import asyncio
import threading
import time

import numpy as np

from landerd.config import LinkConfig
from landerd.io.mavlink import MavlinkLink
from landerd.sim.autopilot import ArduCopterStandIn
from landerd.sim.autopilot_arming import BootTimes
from landerd.sim.mavlink_server import VehicleServer
from landerd.sim.scenario import builtin
from landerd.sim.world import World
from landerd.types import ROLL, Pose, Setpoint

_QUICK_BOOT = BootTimes(
    standby=0.5, ekf_init=1.0, attitude=1.5, gps_fix=3.0, imus_agree=0.0, imu_consistent_for=0.0
)


def test_link_flies_the_stand_in() -> None:
    async def body() -> None:
        link = MavlinkLink(LinkConfig(url="udpin:127.0.0.1:0"))
        link.report_health(True)
        await link.open()
        assert link.local_address is not None
        world = World(builtin("static"), seed=0)
        server = VehicleServer(
            # a quick boot on the wall clock: IMUs consistent at once (the real pre-arm wait
            # is the stand-in's own test, tests/sim/test_fidelity.py)
            ArduCopterStandIn(world, boot=_QUICK_BOOT),
            [f"udpout:127.0.0.1:{link.local_address[1]}"],
        )
        stop = threading.Event()
        thread = threading.Thread(
            target=server.run_realtime, kwargs={"stop": stop.is_set}, daemon=True
        )
        thread.start()

        async def feed() -> None:  # the daemon's jobs: health reports and mocap forwarding
            while True:
                now = time.monotonic()
                link.report_health(True, now)
                x = world.truth.copy()
                link.send_odometry(Pose(now, x[0:3], x[6:9]), x[3:6], now)
                await asyncio.sleep(0.01)

        feeder = asyncio.get_running_loop().create_task(feed())
        try:
            verdict = await link.wait_ready(15)
            assert verdict is not None and not verdict.ok
            assert "GUID_OPTIONS" in verdict.message() and "ATC_ANGLE_BOOST" in verdict.message()
            assert not (await link.arm()).ok
            for name, value in (("GUID_OPTIONS", 8), ("ATC_ANGLE_BOOST", 0), ("GUID_TIMEOUT", 0.5)):
                assert await link.set_param(name, value) == value
            verdict = await link.recheck_readiness()
            assert verdict is not None and verdict.ok, verdict
            assert link.hover_throttle is not None and 0.1 < link.hover_throttle < 0.9
            assert (await link.set_mode("GUIDED")).ok
            armed = await link.arm_until_accepted(30)
            assert armed.ok, armed
            assert link.status.origin_acknowledged
            z0 = float(world.truth[2])
            # Thrust above MOT_THST_HOVER climbs; then a FLU roll rate rolls right-wing-down.
            end = time.monotonic() + 3.5
            while (now := time.monotonic()) < end:
                link.send_setpoint(Setpoint(now, np.zeros(3), 0.0, link.hover_throttle + 0.1), now)
                await asyncio.sleep(0.05)
            assert world.truth[2] > z0 + 0.3
            assert link.telemetry.landed == 2 and link.telemetry.mode == "GUIDED"
            roll0 = float(world.truth[ROLL])
            end = time.monotonic() + 0.4
            while (now := time.monotonic()) < end:
                sp = Setpoint(now, np.array([0.5, 0.0, 0.0]), 0.0, link.hover_throttle)
                link.send_setpoint(sp, now)
                await asyncio.sleep(0.05)
            assert world.truth[ROLL] > roll0 + 0.05
            assert link.telemetry.euler is not None and link.telemetry.euler[0] > 0.05
            assert (await link.force_disarm()).ok
            await asyncio.sleep(1.5)
            assert not link.telemetry.armed
            c = link.status.counters
            assert c.get("bad_data", 0) == 0 and c.get("handler_errors", 0) == 0
        finally:
            feeder.cancel()
            stop.set()
            thread.join(5)
            server.close()
            await link.close()

    asyncio.run(asyncio.wait_for(body(), 90))
