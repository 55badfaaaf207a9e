"""Per-phase references: bounded closing speed, descent below the deck top, weights, surface."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from landerd.config import ControllerConfig, MissionConfig, VehicleConfig
from landerd.mission.machine import Mission, Phase
from landerd.mission.reference import carrot, phase_reference, reachable

C = MissionConfig()
V = VehicleConfig()
K = ControllerConfig()
TIMES = 10.0 + K.dt * np.arange(K.horizon_steps + 1)


def _mission(phase: Phase, vehicle: VehicleConfig = V) -> Mission:
    m = Mission(C, vehicle)
    m.phase = phase
    return m


def test_carrot_closes_at_bounded_speed_and_reaches_the_target() -> None:
    taus = TIMES - TIMES[0]
    targets = np.tile([5.0, 0.0, 1.0], (len(taus), 1))
    pos, vel = carrot(np.array([0.0, 0.0, 1.0]), targets, np.zeros(3), taus, 1.0, 0.5, 0.3)
    assert np.allclose(pos[:, 0], 1.0 * (taus + 0.3))
    assert np.allclose(vel[:, 0], 1.0) and np.allclose(pos[:, 2], 1.0)
    near, vnear = carrot(np.array([4.9, 0.0, 1.0]), targets, np.zeros(3), taus, 1.0, 0.5, 0.3)
    assert np.allclose(near, targets) and np.allclose(vnear, 0.0)


def test_track_follows_the_predicted_platform_with_its_velocity() -> None:
    m = _mission(Phase.TRACK)
    pred = np.column_stack([1.0 + TIMES - 10.0, np.zeros(11), np.full(11, 0.3)])
    x = np.zeros(12)
    x[0:3] = [1.0, 0.0, 1.3]
    ref = phase_reference(m, x, TIMES, pred, np.array([1.0, 0.0, 0.0]), K)
    assert np.allclose(ref.x_ref[:, 0], pred[:, 0]) and np.allclose(ref.x_ref[:, 2], 1.3)
    assert np.allclose(ref.x_ref[:, 3], 1.0)
    assert np.allclose(ref.lambdas, C.track_lambdas)
    assert np.allclose(ref.surface_z, 0.3)  # over the deck: ground effect from the deck top
    assert np.allclose(ref.platform, pred)


def test_descent_is_rate_bounded_aims_below_the_deck_top_with_raised_lambdas() -> None:
    m = _mission(Phase.DESCEND)
    m.descent_start = (9.0, 1.65)  # began 1 s ago, 0.35 m higher
    pred = np.tile([0.0, 0.0, 0.3], (11, 1))
    x = np.zeros(12)
    x[2] = 1.3
    ref = phase_reference(m, x, TIMES, pred, np.zeros(3), K)
    # a ramp anchored at the start of the descent, not a carrot the drone would chase
    assert np.allclose(ref.x_ref[:, 2], 1.65 - C.descent_rate * (TIMES - 9.0))
    assert np.allclose(ref.x_ref[:, 5], -C.descent_rate)
    # a drone lagging the ramp is not pulled faster than the rate allows
    x[2] = 1.6
    lag = phase_reference(m, x, TIMES, pred, np.zeros(3), K)
    assert np.all(
        1.6 - lag.x_ref[:, 2] <= C.descent_rate * (TIMES - 10.0 + C.reference_lead) + 1e-9
    )
    raised = np.asarray(C.descend_lambdas)[:2] > np.asarray(C.track_lambdas)[:2]
    assert np.all(raised)
    assert np.allclose(ref.lambdas, C.descend_lambdas)
    x[2] = 0.3 + V.gear_height + 0.01  # nearly down
    ref = phase_reference(m, x, TIMES, pred, np.zeros(3), K)
    assert ref.x_ref[-1, 2] < 0.3  # below the deck top: ground effect cannot hold it above


def test_hold_without_platform_has_no_platform_cost_and_ground_below() -> None:
    m = _mission(Phase.HOLD)
    m.hold_point = np.array([0.0, 0.0, 1.5])
    m.yaw_ref = np.pi - 0.05
    x = np.zeros(12)
    x[2] = 1.5
    x[8] = -np.pi + 0.05  # the same heading, across the wrap
    ref = phase_reference(m, x, TIMES, None, None, K)
    assert np.allclose(ref.lambdas, 0.0) and np.allclose(ref.surface_z, C.ground_z)
    assert np.allclose(ref.x_ref[:, 0:3], [0.0, 0.0, 1.5])
    assert np.allclose(ref.x_ref[:, 8], -np.pi - 0.05)


def test_descent_waits_above_the_deck_while_off_centre() -> None:
    m = _mission(Phase.DESCEND)
    m.phase_since = TIMES[0]  # descending since now: the precise touchdown_radius holds
    m.descent_start = (5.0, 1.3)  # long ago: the ramp alone would be at the deck
    pred = np.tile([0.0, 0.0, 0.3], (11, 1))
    x = np.zeros(12)
    off = 0.5 * (C.touchdown_radius + C.touchdown_radius_late)
    x[0] = off  # off centre
    x[2] = 0.3 + V.gear_height + 0.3
    gate = 0.3 + V.gear_height + C.descent_gate_height
    ref = phase_reference(m, x, TIMES, pred, np.zeros(3), K)
    assert ref.x_ref[-1, 2] == pytest.approx(gate)
    x[2] = gate - 0.05  # already below the gate: back up to it
    ref = phase_reference(m, x, TIMES, pred, np.zeros(3), K)
    assert ref.x_ref[-1, 2] == pytest.approx(gate)
    x[0] = 0.5 * C.touchdown_radius  # centred: down to below the deck top
    ref = phase_reference(m, x, TIMES, pred, np.zeros(3), K)
    assert ref.x_ref[-1, 2] < 0.3
    # after touchdown_patience the late radius opens the gate to the same offset
    m.phase_since = TIMES[0] - C.touchdown_patience
    assert off < m.touchdown_radius(TIMES[0])
    ref = phase_reference(m, x, TIMES, pred, np.zeros(3), K)
    assert ref.x_ref[-1, 2] < 0.3


def test_tilt_reference_gives_the_decks_acceleration() -> None:
    """A deck accelerating (a turn) needs a tilt; the reference carries it (R = Rz Ry Rx)."""
    m = _mission(Phase.TRACK, dataclasses.replace(V, drag=(0.0, 0.0, 0.0)))
    tau = TIMES - TIMES[0]
    x = np.zeros(12)
    x[2] = 1.3
    for a, axis in ((1.0, 0), (1.0, 1)):
        pred = np.tile([0.0, 0.0, 0.3], (11, 1))
        pred[:, axis] += 0.5 * a * tau**2
        ref = phase_reference(m, x, TIMES, pred, np.zeros(3), K)
        tilt = np.arctan2(a, 9.80665)
        if axis == 0:  # forward: pitch up the nose-down way (+pitch tilts thrust to +x)
            assert np.allclose(ref.x_ref[:, 7], tilt, atol=1e-6) and np.allclose(ref.x_ref[:, 6], 0)
        else:  # left: roll negative tilts thrust to +y
            assert np.allclose(ref.x_ref[:, 6], -tilt, atol=1e-6) and np.allclose(
                ref.x_ref[:, 7], 0
            )
        # the tilted thrust really points along the acceleration
        from landerd.types import rotation_matrix

        bz = rotation_matrix(*ref.x_ref[5, 6:9])[:, 2]
        assert bz[axis] > 0 and abs(bz[1 - axis]) < 1e-9
    hold = _mission(Phase.HOLD)
    ref = phase_reference(hold, x, TIMES, pred, np.zeros(3), K)
    assert np.allclose(ref.x_ref[:, 6:8], 0.0)  # only while following the deck


def test_the_plan_floor_keeps_flight_phases_up_and_lets_the_landing_down() -> None:
    """Outside the descent and the take-off the plan stays plan_floor_height above the surface
    (rising to it at the climb rate from a vehicle already lower); the descent may plan down
    to just under its own aim, the take-off to just under the resting height."""
    pred = np.column_stack([np.full(11, 1.0), np.zeros(11), np.full(11, 0.3)])
    resting = 0.3 + V.gear_height
    for phase in (Phase.HOLD, Phase.APPROACH, Phase.TRACK, Phase.ABORT):
        x = np.zeros(12)
        x[0:3] = [1.0, 0.0, 1.3]
        ref = phase_reference(_mission(phase), x, TIMES, pred, np.zeros(3), K)
        assert np.allclose(ref.floor_z, ref.surface_z + C.plan_floor_height), phase
        x[2] = ref.surface_z[0] + 0.1  # low: the floor rises from here at the climb rate
        low = phase_reference(_mission(phase), x, TIMES, pred, np.zeros(3), K)
        rise = np.minimum(
            low.surface_z + C.plan_floor_height, x[2] + C.takeoff_climb_rate * (TIMES - TIMES[0])
        )
        assert np.allclose(low.floor_z, rise), phase
    x = np.zeros(12)
    x[0:3] = [1.0, 0.0, 0.6]
    m = _mission(Phase.DESCEND)
    m.descent_start = (TIMES[0], 1.3)
    ref = phase_reference(m, x, TIMES, pred, np.zeros(3), K)
    assert np.all(ref.floor_z < resting - C.descent_undershoot)
    assert np.all(ref.floor_z > resting - C.descent_undershoot - 0.1)
    x[0:3] = [0.0, 0.0, V.gear_height]
    ref = phase_reference(_mission(Phase.TAKEOFF), x, TIMES, None, None, K)
    assert np.all(ref.floor_z < V.gear_height) and np.all(ref.floor_z > V.gear_height - 0.1)


def test_tilt_reference_holds_the_decks_speed_against_drag_and_the_wind() -> None:
    """A deck at a steady 2 m/s: with drag k the tilt that keeps up is atan(k v / g), and an
    estimated push d of the air takes atan(-d / g) more (without them the tilt cost held the
    drone behind any moving deck once the model had drag)."""
    k = 0.3
    m = _mission(Phase.TRACK, dataclasses.replace(V, drag=(k, k, 0.0)))
    tau = TIMES - TIMES[0]
    x = np.zeros(12)
    x[2] = 1.3
    pred = np.column_stack([2.0 * tau, np.zeros(11), np.full(11, 0.3)])
    ref = phase_reference(m, x, TIMES, pred, np.array([2.0, 0.0, 0.0]), K)
    assert np.allclose(ref.x_ref[:, 7], np.arctan2(k * 2.0, 9.80665), atol=1e-6)
    wind = np.array([-0.2, 0.1, 0.0])  # pushes toward -x, +y
    ref = phase_reference(m, x, TIMES, pred, np.array([2.0, 0.0, 0.0]), K, disturbance=wind)
    assert np.allclose(ref.x_ref[:, 7], np.arctan2(k * 2.0 + 0.2, 9.80665), atol=1e-6)
    assert np.allclose(ref.x_ref[:, 6], np.arctan2(0.1, 9.80665), atol=1e-6)  # lean to -y


@pytest.mark.parametrize("phase", [Phase.APPROACH, Phase.TRACK, Phase.DESCEND])
def test_a_deck_passing_a_pole_does_not_pull_the_plan_into_its_barrier(phase: Phase) -> None:
    """A cart pushed at 2 m/s 22 cm past a pole's surface (envelope runs 55, and 735 in
    APPROACH, where the carrot is the deck's motion since now added to a route): every stage's
    reference and J_pos target stay at least the route's clearance beyond the barrier
    (radius + safety_margin + cbf_buffer), nothing of the reference velocity points into it,
    and the stages away from the pole are the deck's own."""
    pole = np.array([[2.0, 0.32, 0.1]])  # surface 0.22 m from the deck's straight path
    keep = 0.1 + K.safety_margin + K.cbf_buffer + C.route_clearance
    pred = np.column_stack([0.5 + 2.0 * (TIMES - 10.0), np.zeros(11), np.full(11, 0.3)])
    x = np.zeros(12)
    x[0:3] = [0.5, 0.0, 0.6 if phase is Phase.DESCEND else 1.3]
    x[3] = 2.0
    m = _mission(phase)
    m.descent_start = (TIMES[0], 0.6)
    ref = phase_reference(m, x, TIMES, pred, np.array([2.0, 0.0, 0.0]), K, pole)
    for xy in (ref.x_ref[:, 0:2], ref.platform[:, 0:2]):
        dist = np.hypot(xy[:, 0] - 2.0, xy[:, 1] - 0.32)
        assert np.all(dist >= keep - 1e-9), dist
    off = ref.x_ref[:, 0:2] - pole[0, 0:2]
    dist = np.hypot(off[:, 0], off[:, 1])
    radial = off / dist[:, None]
    near = dist < keep + 1e-6
    assert near.sum() >= 3  # the deck's path does cross the keep-out
    assert np.all(np.einsum("ij,ij->i", ref.x_ref[near, 3:5], radial[near]) >= -1e-9)
    far = np.hypot(pred[:, 0] - 2.0, pred[:, 1] - 0.32) > keep
    assert np.allclose(ref.platform[far], pred[far])


def test_the_reachable_reference_starts_at_the_drone_and_closes_within_its_acceleration() -> None:
    """A carrot running off at 3 m/s from a drone at rest: the reference starts at the
    drone's own position and velocity, changes its velocity by at most accel_max per second,
    and, given the time, closes on a carrot that stops (a point 1 m away, 4 s)."""
    taus = 0.1 * np.arange(11)
    pos = np.column_stack([0.3 + 3.0 * taus, np.zeros(11)])
    vel = np.tile([3.0, 0.0], (11, 1))
    p, v = np.array([0.0, 0.0]), np.array([0.0, 0.5])
    rp, rv = reachable(p, v, pos, vel, taus, 2.5, 3.0)
    assert np.allclose(rp[0], p) and np.allclose(rv[0], v)
    accel = np.linalg.norm(np.diff(rv, axis=0), axis=1) / 0.1
    assert np.all(accel <= 2.5 + 1e-9) and accel.max() > 2.4  # capped, and the cap is used
    assert np.allclose(np.diff(rp, axis=0), 0.1 * rv[:-1] + 0.005 * np.diff(rv, axis=0) / 0.1)
    long = 0.1 * np.arange(41)
    still = np.tile([1.0, 0.0], (41, 1))
    rp, rv = reachable(p, np.zeros(2), still, np.zeros((41, 2)), long, 2.5, 3.0)
    assert np.linalg.norm(rp[-1] - [1.0, 0.0]) < 0.02 and np.linalg.norm(rv[-1]) < 0.1


@pytest.mark.parametrize("phase", [Phase.APPROACH, Phase.TRACK])
def test_mission_reference_accel_shapes_the_approach_and_leaves_the_track(phase: Phase) -> None:
    """mission.reference_accel > 0: the approach's reference starts at the drone's state (the
    carrot it replaces was 3 m/s ahead of a drone at rest); TRACK keeps the carrot."""
    x = np.zeros(12)
    x[0:3] = [0.0, 0.0, 1.3]
    pred = np.column_stack([3.0 + 2.0 * (TIMES - 10.0), np.zeros(11), np.full(11, 0.3)])
    shaped = dataclasses.replace(C, reference_accel=2.0)
    m, plain = Mission(shaped, V), Mission(dataclasses.replace(C, reference_accel=0.0), V)
    m.phase = plain.phase = phase
    ref = phase_reference(m, x, TIMES, pred, np.array([2.0, 0.0, 0.0]), K)
    base = phase_reference(plain, x, TIMES, pred, np.array([2.0, 0.0, 0.0]), K)
    if phase is Phase.TRACK:
        assert np.array_equal(ref.x_ref, base.x_ref)
        return
    assert np.allclose(ref.x_ref[0, 0:2], 0.0) and np.allclose(ref.x_ref[0, 3:5], 0.0)
    assert base.x_ref[0, 3] > 2.5  # the carrot asked for the deck's speed and more at once
    assert np.all(np.abs(np.diff(ref.x_ref[:, 3])) <= 0.2 + 1e-9)
    assert np.array_equal(ref.x_ref[:, 2], base.x_ref[:, 2])  # the height is the carrot's
