"""The runner's stand-ins for ArduPilot's own modes, and a short closed-loop bench."""

from __future__ import annotations

import dataclasses

import numpy as np

from landerd.sim.runner import _AutopilotModes, _carry_out
from landerd.sim.scenario import Motion, Platform, Scenario
from landerd.sim.world import World
from landerd.types import Action


def _airborne_world() -> World:
    sc = Scenario(
        drone=dataclasses.replace(Scenario().drone, start=(0.0, 0.0, 2.0)),
        platform=Platform(motion=Motion(start=(10.0, 10.0))),
    )
    w = World(sc, seed=1)
    w.arm()
    return w


def test_land_mode_descends_at_land_speed_and_disarms_on_the_ground() -> None:
    w = _airborne_world()
    ap = _AutopilotModes(w)
    assert _carry_out(Action.SET_MODE_LAND, w, ap)  # a hand-over
    assert not _carry_out(Action.SET_MODE_LAND, w, ap)  # already there
    speeds = []
    for _ in range(120):
        ap.command(0.1)
        w.step(0.1)
        if 1.0 < w.truth[2] < 1.5:
            speeds.append(w.truth[5])
    assert -0.6 < np.mean(speeds) < -0.4  # LAND_SPEED 50 cm/s
    assert w.missed  # it came down on the ground, not the deck
    assert not w.armed  # ArduPilot disarms about 2 s after touchdown
    assert abs(w.truth[0]) < 0.2 and abs(w.truth[1]) < 0.2


def test_hold_mode_keeps_altitude_and_brakes() -> None:
    w = _airborne_world()
    ap = _AutopilotModes(w)
    _carry_out(Action.SET_MODE_HOLD, w, ap)
    for _ in range(50):
        ap.command(0.1)
        w.step(0.1)
    assert abs(w.truth[5]) < 0.05 and np.linalg.norm(w.truth[3:5]) < 0.05
    assert w.truth[2] > 1.5
    _carry_out(Action.FORCE_DISARM, w, ap)
    assert not w.armed
