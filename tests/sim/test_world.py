"""The truth world's physics: free fall, hover, ground effect, contact, miss, collision, mocap."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from landerd.sim.scenario import Deck, Dropout, Mocap, Motion, Obstacle, Platform, Scenario, Truth
from landerd.sim.scenario import Wind as WindSpec
from landerd.sim.world import World
from landerd.types import GRAVITY

CALM = Truth(drag=(0.0, 0.0, 0.0), rotor_drag=0.0)  # no air forces but gravity and thrust


def make(
    start: tuple[float, float, float] = (0.0, 0.0, 3.0),
    truth: Truth = CALM,
    platform: Platform | None = None,
    **kw: object,
) -> World:
    sc = Scenario(
        name="t",
        drone=dataclasses.replace(Scenario().drone, start=start),
        platform=platform or Platform(motion=Motion(type="static", start=(20.0, 20.0))),
        truth=truth,
        **kw,  # type: ignore[arg-type]
    )
    return World(sc, seed=3)


def truth_hover_throttle(w: World) -> float:
    """Throttle that holds the truth airframe out of ground effect."""
    tv = w.truth_vehicle
    return tv.mass * GRAVITY / (4 * tv.thrust_max * w.scenario.truth.thrust_scale)


def test_free_fall_follows_gravity_exactly_without_drag() -> None:
    w = make(start=(0.0, 0.0, 10.0))
    assert w.contact == "air" and not w.armed
    w.step(1.0)
    x = w.truth
    assert x[2] == pytest.approx(10.0 - 0.5 * GRAVITY, abs=1e-9)
    assert x[5] == pytest.approx(-GRAVITY, abs=1e-9)
    assert np.allclose(w.imu().specific_force, 0.0, atol=1e-6)  # free fall: the IMU reads 0


def test_drag_slows_a_fall() -> None:
    w = make(start=(0.0, 0.0, 10.0), truth=Truth(drag=(0.25, 0.25, 0.3)))
    w.step(1.0)
    expected_v = -GRAVITY / 0.3 * (1 - math.exp(-0.3))  # linear drag, closed form
    assert w.truth[5] == pytest.approx(expected_v, rel=1e-6)


def test_truth_hover_throttle_holds_altitude_and_the_reported_one_sinks() -> None:
    w = make(start=(0.0, 0.0, 20.0))  # out of ground effect
    w.arm()
    w.command_rates(np.zeros(3), truth_hover_throttle(w))
    w.step(0.5)  # the motors spin up through their lag (it sinks meanwhile), then no accel
    v0 = w.truth[5]
    w.step(3.0)
    assert abs(w.truth[5] - v0) < 0.01  # what is left: ground effect at 19 m
    assert np.allclose(w.imu().specific_force, [0, 0, GRAVITY], atol=5e-3)
    # the autopilot's MOT_THST_HOVER is the nominal airframe's: heavier, weaker truth sinks
    w2 = make()
    w2.arm()
    assert w2.hover_throttle < truth_hover_throttle(w2)
    w2.command_rates(np.zeros(3), w2.hover_throttle)
    w2.step(2.0)
    assert w2.truth[5] < -0.5


def test_motor_lag_is_first_order() -> None:
    w = make(truth=dataclasses.replace(CALM, motor_tau=0.03))
    w.arm()
    w.command_motors(np.full(4, 0.5))
    w.step(0.03)
    assert w.rotor_thrusts == pytest.approx(np.full(4, 4.0 * (1 - math.exp(-1))), rel=0.02)


def _vertical_accel_at(w: World, throttle: float) -> float:
    w.arm()
    w.command_motors(np.full(4, throttle))
    w.step(0.3)  # rotors settle (lag), the drone barely moves
    v0 = w.truth[5]
    w.step(0.01)
    return (w.truth[5] - v0) / 0.01


def test_ground_effect_adds_lift_near_the_ground_and_over_the_deck() -> None:
    deck = Platform(deck=Deck(size=(1.0, 1.0), height=0.5), motion=Motion(start=(5.0, 0.0)))
    thr = 0.4
    far = _vertical_accel_at(make(start=(0.0, 0.0, 5.0), platform=deck), thr)
    near_ground = _vertical_accel_at(make(start=(0.0, 0.0, 0.16), platform=deck), thr)
    near_deck = _vertical_accel_at(make(start=(5.0, 0.0, 0.66), platform=deck), thr)
    beside_deck = _vertical_accel_at(make(start=(6.0, 0.0, 0.66), platform=deck), thr)
    assert near_ground > far + 0.3  # more lift in ground effect
    assert near_deck == pytest.approx(near_ground, abs=0.05)  # the deck is a surface too
    assert beside_deck < near_deck - 0.2


def test_rate_loop_tracks_a_roll_rate_step() -> None:
    w = make()
    w.arm()
    w.command_rates(np.zeros(3), truth_hover_throttle(w))
    w.step(0.3)
    w.command_rates(np.array([1.0, 0.0, 0.0]), truth_hover_throttle(w))
    w.step(0.3)
    assert w.truth[9] == pytest.approx(1.0, abs=0.07)  # PI: a small overshoot tail
    assert abs(w.truth[10]) < 0.02 and abs(w.truth[11]) < 0.02
    assert w.truth[6] > 0.15  # it rolled right-wing-down... left (FLU: positive roll)


def test_motor_differential_yaws_the_right_way() -> None:
    w = make()
    w.arm()
    base = truth_hover_throttle(w)
    w.command_motors(np.array([base + 0.05, base + 0.05, base - 0.05, base - 0.05]))
    w.step(0.3)
    assert w.truth[11] > 0.1  # rotors 1, 2 carry +k_t: positive yaw torque


def _descend_onto(w: World, seconds: float = 6.0) -> None:
    """Sink gently at 95 % of hover thrust, level; motors off at the first touch."""
    w.arm()
    hover = truth_hover_throttle(w)
    for _ in range(int(seconds / 0.01)):
        w.command_rates(np.zeros(3), 0.95 * hover)
        w.step(0.01)
        if w.landed or w.missed:
            break
    w.disarm()  # ground effect would otherwise hold it a hair above the surface
    w.step(0.5)


def test_landing_on_the_deck_records_fpe_and_then_rides_it() -> None:
    plat = Platform(
        deck=Deck(size=(0.8, 0.8), height=0.3),
        motion=Motion(type="line", start=(0.1, -0.05), velocity=(0.0, 0.0)),
    )
    w = make(start=(0.2, 0.0, 1.2), platform=plat)
    _descend_onto(w)
    assert w.contact == "deck" and w.landed and not w.missed and w.outcome == "landed"
    assert w.fpe == pytest.approx(math.hypot(0.1, 0.05), abs=0.01)
    assert w.truth[2] == pytest.approx(0.3 + w.vehicle.gear_height)
    assert 0.0 < w.touchdown_speed < 2.0


def test_the_drone_rides_a_moving_deck_after_disarm() -> None:
    plat = Platform(motion=Motion(type="line", start=(0.0, 0.0), velocity=(1.0, 0.5)))
    w = make(start=(0.0, 0.0, 1.0), platform=plat)
    # fall straight onto the deck from low, moving with it first? simply wait for it below
    w.arm()
    w.command_rates(np.zeros(3), 0.0)
    w.step(0.05)
    w.disarm()
    for _ in range(30):
        w.step(0.05)
        if w.landed:
            break
    assert w.landed
    offset = w.truth[:2] - w.platform.position[:2]
    w.step(2.0)
    assert w.contact == "deck"
    assert np.allclose(w.truth[:2] - w.platform.position[:2], offset, atol=1e-9)
    assert np.allclose(w.truth[3:6], w.platform.velocity)


def test_touching_the_ground_beside_the_deck_is_a_miss() -> None:
    plat = Platform(deck=Deck(size=(0.8, 0.8), height=0.3), motion=Motion(start=(1.0, 0.0)))
    w = make(start=(0.0, 0.0, 1.0), platform=plat)
    _descend_onto(w)
    assert w.missed and not w.landed and w.contact == "ground" and w.outcome == "missed"
    assert w.truth[2] == pytest.approx(w.vehicle.gear_height)
    assert w.fpe is None


def test_resting_on_the_ground_then_lifting_off_is_not_a_miss() -> None:
    w = make(start=(0.0, 0.0, 0.0))
    assert w.contact == "ground"
    w.arm()
    w.command_rates(np.zeros(3), 0.3)  # below hover: stays on the ground
    w.step(1.0)
    assert w.contact == "ground" and w.truth[2] == pytest.approx(w.vehicle.gear_height)
    w.command_rates(np.zeros(3), 1.1 * truth_hover_throttle(w))
    w.step(1.0)
    assert w.contact == "air" and w.truth[2] > 0.3 and not w.missed


def test_wind_pushes_the_drone_into_an_obstacle_collision() -> None:
    wind = WindSpec(mean=(3.0, 0.0, 0.0))
    truth = Truth(drag=(0.25, 0.25, 0.0), rotor_drag=0.0)
    obstacles = (Obstacle(position=(1.5, 0.0), radius=0.2), Obstacle(position=(0.0, 3.0)))
    w = make(truth=truth, wind=wind, obstacles=obstacles)
    w.arm()
    for _ in range(40):
        w.command_rates(np.zeros(3), truth_hover_throttle(w))
        w.step(0.1)
        if w.collided:
            break
    assert w.collided and w.outcome == "collided"
    # collision at obstacle radius + drone radius from the pole's axis
    assert 1.5 - w.truth[0] == pytest.approx(0.2 + w.vehicle.radius, abs=0.02)
    assert w.min_clearance is not None and w.min_clearance < w.vehicle.radius


def test_clearance_without_contact() -> None:
    w = make(obstacles=(Obstacle(position=(0.0, 2.0), radius=0.3),))
    w.step(0.1)
    assert not w.collided
    assert w.min_clearance == pytest.approx(1.7, abs=1e-9)
    assert make().min_clearance is None


def test_mocap_rate_latency_noise_and_dropouts() -> None:
    mocap = Mocap(
        rate=100.0,
        latency=0.02,
        position_std=0.002,
        attitude_std=0.0,
        dropouts=(Dropout(object="drone", start=0.5, end=0.8),),
    )
    w = make(start=(0.0, 0.0, 0.0), mocap=mocap)
    samples = []
    for _ in range(100):
        w.step(0.01)
        got = w.mocap()
        assert all(s.delivered <= w.t + 1e-9 for s in got)
        samples += got
    drone = [s for s in samples if s.object == "drone"]
    platform = [s for s in samples if s.object == "platform"]
    assert len(platform) == pytest.approx(98, abs=1)  # 100 Hz, the last 20 ms still in flight
    assert len(drone) == pytest.approx(len(platform) - 30, abs=1)
    assert not any(0.5 <= s.pose.t < 0.8 for s in drone)
    assert all(s.delivered - s.pose.t == pytest.approx(0.02) for s in samples)
    err = np.array([s.pose.position - [0.0, 0.0, w.vehicle.gear_height] for s in drone])
    assert 0.0015 < err.std() < 0.0025
    assert np.allclose(err.mean(axis=0), 0.0, atol=0.001)
    assert w.latest_mocap("drone") is drone[-1]


def test_same_seed_same_world() -> None:
    sc = Scenario(
        wind=WindSpec(gust_std=0.5), drone=dataclasses.replace(Scenario().drone, start=(0, 0, 2))
    )
    a, b = World(sc, seed=5), World(sc, seed=5)
    for w in (a, b):
        w.step(1.0)
    assert np.array_equal(a.truth, b.truth)
    c = World(sc, seed=6)
    c.step(1.0)
    assert not np.array_equal(a.truth, c.truth)


@pytest.mark.parametrize(
    ("motion", "t", "expected"),
    [
        (Motion(type="static", start=(1.0, 2.0)), 3.0, (1.0, 2.0)),
        (Motion(type="line", start=(1.0, 2.0), velocity=(1.0, -0.5)), 2.0, (3.0, 1.0)),
        (Motion(type="circle", center=(0.0, 0.0), radius=2.0, speed=1.0), 2 * math.pi, (-2.0, 0.0)),
        (
            Motion(type="waypoints", points=((0.0, 0.0), (2.0, 0.0), (2.0, 2.0)), speed=1.0),
            3.0,
            (2.0, 1.0),
        ),
        (
            Motion(type="waypoints", points=((0.0, 0.0), (2.0, 0.0)), speed=1.0),
            5.0,
            (2.0, 0.0),
        ),
        (
            Motion(type="line", start=(0.0, 0.0), velocity=(1.0, 0.0), start_time=1.0),
            3.0,
            (2.0, 0.0),
        ),
    ],
)
def test_platform_paths(motion: Motion, t: float, expected: tuple[float, float]) -> None:
    w = make(platform=Platform(motion=motion))
    w.step(t)
    assert w.platform.position[:2] == pytest.approx(expected, abs=1e-6)


def test_random_walk_platform_keeps_its_speed_and_turns_smoothly() -> None:
    motion = Motion(type="random", start=(0.0, 0.0), velocity=(1.0, 0.0), speed=0.7, turn_std=0.5)
    w = make(platform=Platform(motion=motion))
    headings, accels = [], []
    w.step(0.025)  # it starts at full speed
    v_prev = w.platform.velocity
    for _ in range(400):
        w.step(0.025)
        v = w.platform.velocity
        assert np.hypot(v[0], v[1]) == pytest.approx(0.7)
        headings.append(math.atan2(v[1], v[0]))
        accels.append(np.linalg.norm(v - v_prev) / 0.025)
        v_prev = v
    assert np.std(headings) > 0.3
    assert max(accels) < 1.5  # a pushed cart has inertia: no jumps in velocity
    assert 0.1 < np.mean(accels) < 0.6  # but it does turn (0.7 m/s x 0.5 rad/s typical)


def test_gyro_filter_makes_the_rate_loop_less_damped() -> None:
    def roll_rate_peak(filter_hz: float) -> float:
        w = make(truth=dataclasses.replace(CALM, gyro_filter_hz=filter_hz))
        w.arm()
        w.command_rates(np.zeros(3), truth_hover_throttle(w))
        w.step(0.3)
        w.command_rates(np.array([1.0, 0.0, 0.0]), truth_hover_throttle(w))
        peak = 0.0
        for _ in range(100):
            w.step(0.005)
            peak = max(peak, float(w.truth[9]))
        assert w.truth[9] == pytest.approx(1.0, abs=0.1)  # still tracks
        return peak

    assert roll_rate_peak(20.0) > roll_rate_peak(0.0) + 0.03  # feedback lag: more overshoot


def test_flying_into_the_side_of_the_deck_is_a_collision_not_a_landing() -> None:
    plat = Platform(deck=Deck(size=(0.8, 0.8), height=0.5), motion=Motion(start=(1.0, 0.0)))
    w = make(
        start=(0.0, 0.0, 0.3),
        platform=plat,
        truth=Truth(drag=(0.25, 0.25, 0.0)),
        wind=WindSpec(mean=(4.0, 0.0, 0.0)),
    )
    w.arm()
    for _ in range(40):
        w.command_rates(np.zeros(3), truth_hover_throttle(w))
        w.step(0.1)
        if w.collided:
            break
    assert w.collided and w.collided_with == "deck"
    assert not w.landed and w.fpe is None and w.outcome == "collided"


def test_every_touchdown_is_recorded_and_the_last_one_decides() -> None:
    """Down on the deck, up again, tilted off it, down beside it: not landed."""
    plat = Platform(deck=Deck(size=(0.8, 0.8), height=0.3), motion=Motion(start=(0.0, 0.0)))
    w = make(start=(0.0, 0.0, 1.0), platform=plat)
    _descend_onto(w)
    assert w.contact == "deck" and w.landed and w.outcome == "landed"
    first = w.touchdowns[0]
    assert first.where == "deck" and first.fpe < 0.4 and w.fpe == first.fpe
    w.arm()
    thrust = 1.15 * truth_hover_throttle(w)
    w.command_rates(np.array([0.5, 0.0, 0.0]), thrust)  # lift off, rolling
    w.step(0.6)
    w.command_rates(np.zeros(3), thrust)  # tilted: drifts sideways off the deck
    for _ in range(100):
        w.step(0.05)
        if abs(w.truth[1]) > 1.0:
            break
    assert w.contact == "air" and abs(w.truth[1]) > 1.0
    w.disarm()
    w.step(2.0)
    assert w.contact == "ground"
    wheres = [td.where for td in w.touchdowns]
    assert wheres[0] == "deck" and wheres[-1] == "ground" and "deck_edge" not in wheres
    second = w.touchdowns[-1]
    assert second.t > first.t and second.fpe > 0.4 + w.vehicle.radius and second.speed > 0.5
    assert w.missed and not w.landed and w.outcome == "missed"
    assert w.fpe is None and w.landed_at is None and w.touchdown_speed is None


def test_the_scenario_clock_can_wait_for_the_operator() -> None:
    plat = Platform(motion=Motion(type="line", start=(3.0, 0.0), velocity=(1.0, 0.0)))
    drop = Dropout(object="platform", start=0.5, end=1.0)
    w = make(start=(0.0, 0.0, 0.0), platform=plat, mocap=Mocap(dropouts=(drop,)))
    w.hold_scenario_clock()
    w.step(5.0)
    seen = {s.object for s in w.mocap()}
    assert "platform" in seen and w.platform.position[0] == pytest.approx(3.0)
    assert w.scenario_t is None
    w.start_scenario_clock()
    w.step(0.6)
    assert w.scenario_t == pytest.approx(0.6)
    assert w.platform.position[0] == pytest.approx(3.6, abs=1e-6)
    w.mocap()
    w.step(0.3)  # scenario 0.6..0.9: inside the dropout
    assert "platform" not in {s.object for s in w.mocap()}


def test_the_accelerometer_reads_the_drag_through_its_filter_bias_and_noise() -> None:
    """Hovering level in a 2 m/s wind: body x-y of the specific force is the drag k (w - v) the
    wind pushes with (thrust is along body z), after the 20 Hz filter has settled; on top,
    the calibration bias and the per-sample noise of its own stream."""
    k = 0.25
    quiet = dataclasses.replace(CALM, drag=(k, k, 0.0), accel_std=0.0, accel_bias=(0.1, 0.0, 0.0))
    w = make(start=(0.0, 0.0, 20.0), truth=quiet, wind=WindSpec(mean=(2.0, 0.0, 0.0)))
    w.arm()
    w.command_rates(np.zeros(3), truth_hover_throttle(w))
    w.step(0.1)
    drag = k * (2.0 - w.truth[3])
    f = w.accelerometer()
    assert f[0] == pytest.approx(drag + 0.1, abs=1e-3)  # the drag, and the bias on top
    assert abs(f[1]) < 1e-6
    # the low-pass: a sudden push shows only through it (20 Hz: 1 - e^-1 of it by 8 ms)
    before = w.accelerometer()[0]
    w._wind_mean = np.array([6.0, 0.0, 0.0])  # a gust of 4 m/s, at once
    w.step(1.0 / 400.0)
    jump = k * 4.0
    seen = w.accelerometer()[0] - before
    assert 0.1 * jump < seen < 0.3 * jump  # one 400 Hz substep of a 20 Hz filter: 27 %
    w.step(0.05)
    assert w.accelerometer()[0] - before == pytest.approx(jump, rel=0.05)
    # noise: its own stream, std as configured
    noisy = make(truth=dataclasses.replace(quiet, accel_std=0.2))
    samples = np.array([noisy.accelerometer() for _ in range(2000)])
    assert samples[:, 1].std() == pytest.approx(0.2, rel=0.1)
