"""The runner flies through the ArduCopter stand-in: a failsafe hand-over is ArduPilot's LAND."""

from __future__ import annotations

import dataclasses

import numpy as np

from landerd.sim.runner import run_landing
from landerd.sim.scenario import Dropout, builtin
from landerd.sim.world import World
from landerd.types import StepResult


def test_pose_lost_for_good_hands_the_vehicle_to_ardupilot_land() -> None:
    sc = builtin("static")
    sc = dataclasses.replace(
        sc,
        time_limit=40.0,
        mocap=dataclasses.replace(
            sc.mocap, dropouts=(Dropout(object="drone", start=6.0, end=99.0),)
        ),
    )
    track: list[tuple[float, str, float, float]] = []

    def on_step(world: World, step: StepResult) -> None:
        track.append((world.t, step.phase, float(world.truth[2]), float(world.truth[5])))

    result = run_landing(sc, seed=3, on_step=on_step)
    phases = [p for _, p in result.phases]
    assert "FAILSAFE" in phases
    assert result.failsafes >= 1
    assert result.outcome in ("missed", "landed")  # came down where it was: ArduPilot's LAND
    t_fs = next(t for t, p in result.phases if p == "FAILSAFE")
    descent = [vz for t, _p, z, vz in track if t > t_fs + 1.5 and z > 0.6]
    assert descent, "no descent after the hand-over"
    assert -0.6 < float(np.median(descent)) < -0.4  # LAND_SPEED 50 cm/s, flown by the stand-in
