"""A scripted flight of the world through the in-process ArduCopter stand-in, for pinning.

Every physics path the campaign's speed work touches runs here: gusts and drag, rotor lag, the
rate loop with its gyro filter, RK4 with ground effect over the ground and over a passing deck,
every platform path, obstacle clearance, mocap noise and latency, the stand-in's
attitude-target loop (rate input and angle input), its z controller and telemetry. The recording in
``data/pinned_flight.json`` was made before the hot paths were rewritten;
``test_pinned_flight.py`` requires today's code to fly it again to the last bit.

Regenerate (only for a deliberate change of what the physics computes):
``PYTHONPATH=. python -m tests.sim.pinned_flight --write``
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from landerd.sim.autopilot_arming import BootTimes
from landerd.sim.inprocess import InProcessAutopilot
from landerd.sim.scenario import Obstacle, Wind, builtin
from landerd.sim.world import World
from landerd.types import Action, Setpoint

RECORDING = Path(__file__).resolve().parent / "data" / "pinned_flight.json"


def fly() -> dict[str, Any]:
    """Two flights (truth, platform, telemetry and mocap every 50 ms) and every platform path."""
    sc = builtin("random")
    weave = dataclasses.replace(
        sc,
        wind=Wind(mean=(0.6, -0.4, 0.0), gust_std=0.6),
        obstacles=(Obstacle(position=(0.8, 0.6), radius=0.2),),
        truth=dataclasses.replace(sc.truth, gyro_filter_hz=20.0, inertia_scale=1.2),
        mocap=dataclasses.replace(sc.mocap, latency=0.025),
    )
    # a deck on a line passes below the hovering drone (ground effect of the deck), then LAND
    sc = builtin("moving")
    deck = dataclasses.replace(
        sc,
        platform=dataclasses.replace(
            sc.platform,
            motion=dataclasses.replace(sc.platform.motion, start=(-6.0, 0.0), velocity=(0.8, 0.0)),
        ),
        wind=Wind(mean=(0.3, 0.2, 0.0), gust_std=0.2),
    )
    paths = {}
    for name in ("static", "moving", "circle", "waypoints", "random"):
        world = World(builtin(name), seed=77)
        track = []
        for _ in range(100):
            world.step(0.1)
            track.append([world.t, *world.platform.position.tolist()])
        paths[name] = track
    return {
        "rows": _flight(weave, 4242, _weave, land_at=200),
        "deck": _flight(deck, 99, _hover, land_at=210),
        "paths": paths,
    }


def _weave(k: int, t: float, x: np.ndarray) -> tuple[np.ndarray, float]:
    s = t - 4.0
    tilt_wanted = np.array([0.08 * math.sin(0.8 * s), 0.06, 0.0])
    rates = 2.0 * (tilt_wanted - x[6:9]) + np.array([0.0, 0.0, 0.1])
    return rates, 0.48 + 0.2 * (1.5 - x[2]) - 0.1 * x[5]


def _hover(k: int, t: float, x: np.ndarray) -> tuple[np.ndarray, float]:
    tilt_wanted = np.array([0.1 * (x[1] + 0.5 * x[4]), -0.1 * (x[0] + 0.5 * x[3]), 0.0])
    rates = 2.0 * (tilt_wanted - x[6:9])
    return rates, 0.47 + 0.2 * (0.75 - x[2]) - 0.15 * x[5]


def _flight(
    sc: Any, seed: int, script: Any, land_at: int, ticks: int = 240
) -> list[dict[str, Any]]:
    world = World(sc, seed=seed)
    # booted long ago: the script arms at 1.2 s (the pre-arm sequence is pinned elsewhere)
    ap = InProcessAutopilot(world, boot=BootTimes.long_ago())
    rows: list[dict[str, Any]] = []
    pose = None
    step = 0.05
    for k in range(ticks):
        t = world.t
        for sample in world.mocap():
            if sample.object == "drone":
                pose = sample.pose
        if pose is not None:
            ap.forward_pose(pose, np.zeros(3))
        if k == 24:
            ap.carry_out(Action.SET_MODE_GUIDED)
            ap.carry_out(Action.ARM)
        if 80 <= k < land_at:  # after the arming delay: flown by hand (body rates, thrust)
            rates, thrust = script(k, t, world.truth)
            ap.send_setpoint(Setpoint(t, rates, 0.0, min(max(thrust, 0.0), 1.0)))
        if k == land_at:
            ap.carry_out(Action.SET_MODE_LAND)  # angle input and the z controller
        ap.advance(step)
        tel = ap.telemetry()
        rows.append(
            {
                "t": world.t,
                "truth": world.truth.tolist(),
                "platform": world.platform.position.tolist(),
                "rotors": world.rotor_thrusts.tolist(),
                "euler": None if tel.euler is None else tel.euler.tolist(),
                "rates": None if tel.body_rates is None else tel.body_rates.tolist(),
                "mode": tel.mode,
                "mocap": None if pose is None else [*pose.position.tolist(), *pose.euler.tolist()],
                "min_clearance": world.min_clearance,
                "contact": world.contact,
            }
        )
    return rows


if __name__ == "__main__":
    if sys.argv[1:] == ["--write"]:
        RECORDING.write_text(json.dumps(fly()))  # json keeps every float's exact repr
        print(f"wrote {RECORDING}")
