"""The runner flies through the ArduCopter stand-in: a failsafe hand-over is ArduPilot's LAND;
an airborne start is a vehicle found flying; every run says why it ended."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from landerd.config import ConfigError
from landerd.sim.runner import judge, run_landing
from landerd.sim.scenario import Dropout, Scenario, builtin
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
        if world.scenario_t is not None:  # the scenario's clock: RunResult's times
            track.append((world.scenario_t, step.phase, world.truth[2], world.truth[5]))

    result = run_landing(sc, seed=3, on_step=on_step)
    phases = [p for _, p in result.phases]
    assert "FAILSAFE" in phases
    assert result.failsafes >= 1
    assert result.outcome == "failsafe"  # ArduPilot's LAND brought it down where it was
    assert result.touchdowns and result.touchdowns[-1].where == "ground"
    t_fs = next(t for t, p in result.phases if p == "FAILSAFE")
    descent = [vz for t, _p, z, vz in track if t > t_fs + 1.5 and z > 0.6]
    assert descent, "no descent after the hand-over"
    assert -0.6 < float(np.median(descent)) < -0.4  # LAND_SPEED 50 cm/s, flown by the stand-in


def _airborne(sc: Scenario, start: tuple[float, float, float], **changes: object) -> Scenario:
    drone = dataclasses.replace(sc.drone, start=start)
    return dataclasses.replace(sc, drone=drone, **changes)  # type: ignore[arg-type]


def test_an_airborne_start_is_a_vehicle_found_flying_and_it_lands() -> None:
    sc = _airborne(builtin("static"), (0.0, 0.0, 1.5))
    result = run_landing(sc, seed=5)
    assert result.phases[0] == (0.0, "IDLE") and result.phases[1][1] == "HOLD"
    assert result.phases[1][0] < 0.5  # adopted at once, no takeoff
    assert "TAKEOFF" not in [p for _, p in result.phases]
    assert result.arm_attempts == 0 and result.ready_t is None
    assert result.outcome == "landed", result
    # every contact on the deck (the airframe's ground effect may bounce it once, by mm)
    assert result.touchdowns and {td.where for td in result.touchdowns} == {"deck"}
    assert result.fpe is not None and result.fpe < 0.05


def test_deck_contact_alone_is_not_a_landing() -> None:
    """Found hovering over the deck, the drone's pose lost for good: ArduPilot's LAND puts it
    on the deck, but the mission never landed it (FAILSAFE): the outcome says so."""
    sc = builtin("static")
    drop = Dropout(object="drone", start=5.0, end=99.0)
    sc = _airborne(
        sc, (3.0, 0.0, 1.2), mocap=dataclasses.replace(sc.mocap, dropouts=(drop,)), time_limit=20.0
    )
    result = run_landing(sc, seed=5)
    assert "FAILSAFE" in [p for _, p in result.phases]
    assert result.touchdowns and result.touchdowns[-1].where == "deck"
    assert result.outcome == "failsafe" and not result.landed and result.fpe is not None


def test_judge_needs_the_deck_the_mission_and_the_motors() -> None:
    plat = dataclasses.replace(builtin("static").platform)
    sc = _airborne(builtin("static"), (3.0, 0.0, 0.6), platform=plat)
    world = World(sc, seed=1)
    world.step(1.0)  # falls onto the deck, motors off
    assert world.landed and not world.armed
    assert judge(world, "LANDED", "disarmed on the deck", False) == "landed"
    assert judge(world, "IDLE", "autopilot landed and disarmed", True) == "failsafe"
    assert judge(world, "TOUCHDOWN", "on the deck", False) == "timed out in TOUCHDOWN"
    world.arm()
    assert judge(world, "LANDED", "disarmed on the deck", False) == "timed out in LANDED"
    # a real SITL's JSON physics always runs: the autopilot's word on the motors decides
    assert judge(world, "LANDED", "disarmed on the deck", False, motors_off=True) == "landed"
    assert judge(world, "LANDED", "disarmed on the deck", False, motors_off=False) == (
        "timed out in LANDED"
    )
    assert judge(
        World(builtin("static")), "IDLE", "arm refused: Arm: Throttle too high", False
    ) == ("arm refused: Arm: Throttle too high")


def test_an_airborne_start_inside_an_obstacle_is_an_error_naming_the_key() -> None:
    sc = builtin("static_obstacle")
    obstacle = sc.obstacles[0]
    sc = _airborne(sc, (obstacle.position[0], obstacle.position[1], 1.0))
    with pytest.raises(ConfigError, match=r"drone\.start"):
        run_landing(sc, seed=1)


def test_a_long_hold_before_the_first_land_is_not_a_retry() -> None:
    # the operator waits in HOLD longer than retry_after before 'land': one 'land', accepted
    sc = builtin("static")
    sc = dataclasses.replace(sc, operator=dataclasses.replace(sc.operator, land=12.0))
    refused: list[str] = []

    def on_step(world: World, step: StepResult) -> None:
        refused.extend(e.message for e in step.events if e.kind == "command_refused")

    result = run_landing(sc, seed=2, on_step=on_step)
    assert result.outcome == "landed" and result.land_retries == 0
    assert refused == []
