"""The simulated airframe is its own physics: rotor-by-rotor ground effect by another law, rotor
drag, unequal motors; and where none of those act it is Newton's rigid body, as the
controller's model is."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from landerd.config import VehicleConfig
from landerd.controller.model import QuadModel, ground_effect_ratio, model_params
from landerd.sim.airframe import Airframe, AirframeTruth
from landerd.sim.scenario import builtin
from landerd.sim.world import World
from landerd.types import GRAVITY

VEHICLE = VehicleConfig()
HOVER = [VEHICLE.mass * GRAVITY / 4] * 4


_ground = None  # flat ground, no deck


def _state(z: float = 5.0, **kw: float) -> list[float]:
    names = ["px", "py", "pz", "vx", "vy", "vz", "roll", "pitch", "yaw", "wx", "wy", "wz"]
    x = dict.fromkeys(names, 0.0) | {"pz": z} | kw
    return [x[n] for n in names]


def test_far_from_the_ground_and_without_extras_it_is_the_rigid_body_of_the_model() -> None:
    air = Airframe(VEHICLE, AirframeTruth())
    # the truth's air drag comes in a_ext (the world's), the model's is vehicle.drag: off here
    model = QuadModel(dataclasses.replace(VEHICLE, drag=(0.0, 0.0, 0.0)))
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = _state(
            z=2000.0,
            vx=rng.normal(),
            vy=rng.normal(),
            vz=rng.normal(),
            roll=rng.uniform(-0.5, 0.5),
            pitch=rng.uniform(-0.5, 0.5),
            yaw=rng.uniform(-3, 3),
            wx=rng.normal(),
            wy=rng.normal(),
            wz=rng.normal(),
        )
        u = rng.uniform(2.0, 6.0, 4).tolist()
        a_ext = rng.normal(size=3).tolist()
        got = air.f(x, u, a_ext, [0.0, 0.0, 0.0], _ground)
        want = model.f_num(np.array(x), np.array(u), model_params(np.array(a_ext), 0.0, 1.0))
        # at 2 km either ground effect is 1 + 1e-9
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-7)


def test_the_ground_effect_law_is_not_the_controllers() -> None:
    air = Airframe(VEHICLE, AirframeTruth(ground_effect_body=0.5))
    heights = [0.08, 0.1, 0.15, 0.2, 0.3, 0.5, 1.0, 3.0]
    truth = [air.ground_effect(h) for h in heights]
    model = [float(ground_effect_ratio(VEHICLE, h, np)) for h in heights]
    assert all(a > b for a, b in itertools.pairwise(truth))  # falls with height
    assert truth[-1] == pytest.approx(1.0, abs=2e-3)
    # near touchdown the airframe lifts clearly more than the controller believes
    assert truth[0] > model[0] + 0.1 and truth[1] > model[1] + 0.1
    # the body term adds lift
    bare = Airframe(VEHICLE, AirframeTruth(ground_effect_body=0.0))
    assert air.ground_effect(0.1) > bare.ground_effect(0.1) > model[2] - 1.0


def test_a_rotor_over_the_deck_edge_is_out_of_its_ground_effect() -> None:
    air = Airframe(VEHICLE, AirframeTruth(ground_effect_body=0.5))
    deck_top = 0.5

    deck_below_x_positive = (50.0, 0.0, 50.0, 50.0, deck_top)  # its edge at x = 0
    deck_everywhere = (0.0, 0.0, 50.0, 50.0, deck_top)

    x = _state(z=deck_top + 0.1)  # rotors 10 cm over the deck top
    over = air.f(x, HOVER, [0.0] * 3, [0.0] * 3, deck_everywhere)
    edge = air.f(x, HOVER, [0.0] * 3, [0.0] * 3, deck_below_x_positive)
    off = air.f(x, HOVER, [0.0] * 3, [0.0] * 3, _ground)
    assert over[5] > edge[5] > off[5]  # vertical acceleration: full, partial, (almost) none
    # the front rotors (x > 0, over the deck) lift more: the nose is pushed up (pitch < 0 in FLU)
    assert edge[10] < 0.0 and over[10] == pytest.approx(0.0, abs=1e-12)


def test_a_tilted_drone_near_the_ground_lifts_its_low_side() -> None:
    air = Airframe(VEHICLE, AirframeTruth(ground_effect_body=0.5))
    x = _state(z=0.15, roll=0.2)  # right side (y < 0) down
    heights = air.rotor_heights(x, _ground)
    assert heights[0] < heights[2]  # front-right below front-left
    xdot = air.f(x, HOVER, [0.0] * 3, [0.0] * 3, _ground)
    assert xdot[9] < 0.0  # the low right side lifts more: rolls back toward level


def test_rotor_drag_opposes_the_air_relative_velocity_in_proportion_to_thrust() -> None:
    drag = Airframe(VEHICLE, AirframeTruth(rotor_drag=0.02))
    none = Airframe(VEHICLE, AirframeTruth(rotor_drag=0.0))
    x = _state(z=500.0, vx=2.0, yaw=0.7)
    wind = [0.5, 0.0, 0.0]
    a = [
        d - n
        for d, n in zip(
            drag.f(x, HOVER, [0.0] * 3, wind, _ground),
            none.f(x, HOVER, [0.0] * 3, wind, _ground),
            strict=True,
        )
    ]
    expected = -0.02 * sum(HOVER) * (2.0 - 0.5) / VEHICLE.mass
    assert a[3] == pytest.approx(expected, rel=1e-6) and abs(a[4]) < 1e-12
    twice = Airframe(VEHICLE, AirframeTruth(rotor_drag=0.02))
    a2 = (
        twice.f(x, [2 * h for h in HOVER], [0.0] * 3, wind, _ground)[3]
        - none.f(x, [2 * h for h in HOVER], [0.0] * 3, wind, _ground)[3]
    )
    assert a2 == pytest.approx(2 * expected, rel=1e-6)


def test_unequal_motors_torque_the_body() -> None:
    weak_front_right = Airframe(VEHICLE, AirframeTruth(motor_scales=(0.9, 1.0, 1.0, 1.0)))
    xdot = weak_front_right.f(_state(), HOVER, [0.0] * 3, [0.0] * 3, _ground)
    assert xdot[9] > 0.0  # the right side drops: roll right (positive about x, FLU)
    assert xdot[10] > 0.0  # the front drops: pitch down (positive about y, FLU)
    assert xdot[5] < 0.0  # and the drone sinks


def test_the_world_flies_the_airframe_and_the_nominal_plant_flies_the_model() -> None:
    sc = builtin("static")
    world = World(sc)
    assert world.airframe is not None
    assert world.airframe.truth.ground_effect_body == sc.truth.ground_effect_body
    nominal = World(sc.without_disturbances(), model=QuadModel(VEHICLE))
    assert nominal.airframe is None
    # resting on the ground (rotors at gear height) at 80 % of hover thrust: the truth lifts
    # off, the controller's formula at the same height says it stays down
    rest = _state(z=VEHICLE.gear_height)
    low = [0.8 * h for h in HOVER]
    assert world.airframe.vertical_accel(rest, low, _ground) > 0.0
    model_ratio = float(ground_effect_ratio(VEHICLE, VEHICLE.gear_height, np))
    assert 0.8 * sum(HOVER) * model_ratio / VEHICLE.mass - GRAVITY < 0.0


def test_scenario_keys_reach_the_airframe() -> None:
    sc = builtin("static")
    truth = dataclasses.replace(
        sc.truth, motor_scales=(1.0, 0.95, 1.0, 1.05), rotor_drag=0.03, ground_effect_body=1.2
    )
    world = World(dataclasses.replace(sc, truth=truth))
    assert world.airframe.truth.motor_scales == (1.0, 0.95, 1.0, 1.05)
    assert world.airframe.truth.rotor_drag == 0.03
    assert math.isclose(
        world.airframe.ground_effect(0.1),
        Airframe(VEHICLE, AirframeTruth(ground_effect_body=1.2)).ground_effect(0.1),
    )
