"""Drone estimator: filtered velocity, latency compensation, gating, rates, disturbance."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from landerd.config import EstimatorConfig
from landerd.estimator.drone import DroneEstimator, body_rates_to_euler, euler_rates_to_body
from landerd.types import GRAVITY, Pose, Telemetry

CFG = EstimatorConfig()
RATE = 100.0


def _feed(est, truth_fn, t0, t1, noise=0.001, seed=0, latency=0.0, stamp_arrival=False):
    """Poses of truth_fn(t) -> (p, euler) measured at t, delivered at t + latency."""
    rng = np.random.default_rng(seed)
    for i in range(round(t0 * RATE), round(t1 * RATE)):
        t = i / RATE
        p, e = truth_fn(t)
        pose_t = t + latency if stamp_arrival else t
        est.add_pose(Pose(pose_t, p + noise * rng.standard_normal(3), e), t + latency)


def test_velocity_is_filtered_not_differenced() -> None:
    est = DroneEstimator(CFG)
    est.set_thrust(GRAVITY + 1.0, airborne=True)  # level: 1 m/s^2 up

    def truth(t):
        return np.array([0.5 * t, 0.0, 1.0 + 0.5 * t * t]), np.zeros(3)

    _feed(est, truth, 0.0, 2.0)
    errs = []
    for k in range(100):
        t = 2.0 + k / RATE
        _feed(est, truth, t, t + 1 / RATE, seed=100 + k)
        errs.append(est.state_at(t)[3:6] - [0.5, 0.0, t])
    errs = np.array(errs)
    assert np.all(np.abs(errs.mean(axis=0)) < 0.01)  # unbiased, though accelerating in z
    # a raw difference of 1 mm-noise poses at 100 Hz is ~0.14 m/s noisy: the filter is 4x better
    assert np.all(errs.std(axis=0) < 0.035)


def test_latency_compensated_to_now() -> None:
    latency = 0.04

    def truth(t):
        return np.array([1.0 * t, 0.0, 1.0]), np.zeros(3)

    for stamp_arrival in (False, True):
        cfg = dataclasses.replace(CFG, pose_latency=latency if stamp_arrival else 0.0)
        est = DroneEstimator(cfg)
        est.set_thrust(GRAVITY, airborne=True)
        _feed(est, truth, 0.0, 2.0, latency=latency, stamp_arrival=stamp_arrival)
        now = 1.99 + latency
        x = est.state_at(now)
        assert abs(x[0] - now) < 0.005  # the newest pose alone is 4 cm behind
        assert abs(est.age(now) - latency) < 1e-9


def test_outlier_rejected_counted_and_harmless() -> None:
    est = DroneEstimator(CFG)
    est.set_thrust(GRAVITY, airborne=True)

    def truth(t):
        return np.array([0.0, 0.0, 1.0]), np.zeros(3)

    _feed(est, truth, 0.0, 1.0)
    ev = est.add_pose(Pose(1.0, np.array([0.0, 0.6, 1.0]), np.zeros(3)), 1.0)
    assert ev is not None and ev.kind == "pose_outlier" and "innovation" in ev.message
    ev = est.add_pose(Pose(1.01, np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 2.5])), 1.01)
    assert ev is not None and "attitude" in ev.message
    assert est.health.counts["outlier"] == 2
    assert est.add_pose(Pose(0.5, np.zeros(3), np.zeros(3)), 1.02).kind == "pose_stale"
    assert est.add_pose(Pose(5.0, np.zeros(3), np.zeros(3)), 1.02).kind == "pose_future"
    assert est.add_pose(Pose(1.02, np.array([np.inf, 0, 0]), np.zeros(3)), 1.02).kind == (
        "pose_invalid"
    )
    _feed(est, truth, 1.02, 1.5)
    x = est.state_at(1.49)
    assert np.linalg.norm(x[0:3] - [0, 0, 1]) < 0.003 and np.linalg.norm(x[3:6]) < 0.08
    assert est.health.innovation < 0.01


def test_after_a_gap_the_gate_widens_and_the_track_resumes() -> None:
    est = DroneEstimator(CFG)
    est.set_thrust(GRAVITY, airborne=True)
    _feed(est, lambda t: (np.array([0.0, 0.0, 1.0]), np.zeros(3)), 0.0, 1.0)
    # 0.5 s without poses, the vehicle drifted 0.5 m: a quadrotor can do that, so accept
    ev = est.add_pose(Pose(1.5, np.array([0.5, 0.0, 1.0]), np.zeros(3)), 1.5)
    assert ev is not None and ev.kind == "pose_reacquired" and est.health.counts["outlier"] == 0
    assert abs(est.age(1.6) - 0.1) < 1e-9


def test_body_rates_from_autopilot_when_fresh_else_from_poses() -> None:
    est = DroneEstimator(CFG)
    est.set_thrust(GRAVITY, airborne=True)
    yaw_rate = 0.5
    _feed(est, lambda t: (np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, yaw_rate * t])), 0.0, 2.0)
    x = est.state_at(1.99)
    assert abs(x[11] - yaw_rate) < 0.05 and abs(x[8] - yaw_rate * 1.99) < 0.01
    est.add_telemetry(Telemetry(t=1.99, body_rates=np.array([0.1, -0.2, 0.7]), attitude_t=1.99))
    assert np.allclose(est.state_at(2.0)[9:12], [0.1, -0.2, 0.7])
    # stale telemetry is not used
    assert abs(est.state_at(2.5)[11] - yaw_rate) < 0.05


def test_euler_rate_conversions_are_inverse() -> None:
    e = np.array([0.2, -0.3, 1.0])
    w = np.array([0.4, -0.1, 0.9])
    assert np.allclose(euler_rates_to_body(e, body_rates_to_euler(e, w)), w)


def test_disturbance_learned_in_air_frozen_on_ground() -> None:
    """Thrust 5 % weak: the residual is -0.05 g along z, learned within seconds."""
    est = DroneEstimator(dataclasses.replace(CFG, disturbance_model="acceleration"))
    est.set_thrust(GRAVITY, airborne=False)
    _feed(est, lambda t: (np.array([0.0, 0.0, 0.08]), np.zeros(3)), 0.0, 1.0)
    assert np.allclose(est.disturbance, 0.0)  # on the ground the reaction force is not learned
    est.set_thrust(GRAVITY, airborne=True)
    a_true = -0.05 * GRAVITY

    def truth(t):
        s = t - 1.0
        return np.array([0.0, 0.0, 1.0 + 0.5 * a_true * s * s]), np.zeros(3)

    _feed(est, truth, 1.0, 4.0)
    assert abs(est.disturbance[2] - a_true) < 0.05
    assert np.all(np.abs(est.disturbance[:2]) < 0.05)
    learned = est.disturbance.copy()
    est.set_thrust(None, airborne=False)
    _feed(est, lambda t: (np.array([0.0, 0.0, 0.08]), np.zeros(3)), 4.0, 5.0)
    assert np.allclose(est.disturbance, learned)


def test_thrust_scale_model() -> None:
    """The default: the z residual becomes the thrust scale (the OCP's u_hover follows it)."""
    est = DroneEstimator(CFG)
    est.set_thrust(GRAVITY, airborne=True)  # commanding nominal hover, getting 95 % of it
    a_true = -0.05 * GRAVITY
    _feed(est, lambda t: (np.array([0.0, 0.0, 1.0 + 0.5 * a_true * t * t]), np.zeros(3)), 0.0, 3.0)
    assert abs(est.thrust_scale - 0.95) < 0.01
    assert est.disturbance[2] == 0.0


def test_a_thrust_scheduled_later_acts_only_from_then() -> None:
    """The setpoint reaches the motors after the solve and the link: the residual against the
    thrust that really acted is zero, so nothing is learned as a disturbance."""
    est = DroneEstimator(dataclasses.replace(CFG, disturbance_model="acceleration"))
    est.set_thrust(GRAVITY, airborne=True)
    z, v = 1.0, 0.0
    rng = np.random.default_rng(2)
    delay, tick = 0.04, 0.1
    for k in range(40):  # thrust alternates +-1 m/s^2 each tick, applied `delay` late
        t_tick = k * tick
        new = GRAVITY + (1.0 if k % 2 else -1.0)
        old = est.specific_thrust
        est.set_thrust(new, airborne=True, at=t_tick + delay)
        for i in range(10):
            t = t_tick + i / RATE
            a = (old if t < t_tick + delay else new) - GRAVITY
            est.add_pose(
                Pose(t, np.array([0.0, 0.0, z]) + 1e-4 * rng.standard_normal(3), np.zeros(3)), t
            )
            z, v = z + v / RATE + 0.5 * a / RATE**2, v + a / RATE
    assert np.all(np.abs(est.disturbance) < 0.05)


def test_coordinates_out_of_any_room_are_invalid() -> None:
    est = DroneEstimator(CFG)
    ev = est.add_pose(Pose(0.0, np.array([1e300, 0.0, 0.0]), np.zeros(3)), 0.0)
    assert ev is not None and ev.kind == "pose_invalid" and not est.initialised


def _rocking(latency: float, telemetry_hz: float, seconds: float = 3.0) -> np.ndarray:
    """A hover whose pitch flips +-0.12 rad every 0.1 s (a loop at its rate bounds), thrust
    g / cos(pitch) so it neither climbs nor sinks, seen by mocap ``latency`` late and by the
    autopilot's attitude at ``telemetry_hz``. Returns |v_x estimate - truth| at each 0.1 s."""
    from landerd.types import rotation_matrix

    est = DroneEstimator(dataclasses.replace(CFG, disturbance_model="acceleration"))
    dt = 1e-3
    p, v = np.array([0.0, 0.0, 1.0]), np.zeros(3)
    history: list[tuple[float, np.ndarray, np.ndarray]] = []  # (t, p, euler), every ms
    errs = []
    pending: list[tuple[float, Pose]] = []
    for i in range(round(seconds / dt) + 1):
        t = i * dt
        k = int(t / 0.1 + 1e-9)
        euler = np.array([0.0, 0.12 if k % 2 else -0.12, 0.0])
        specific = GRAVITY / np.cos(euler[1])
        if i % round(0.1 / dt) == 0:
            est.set_thrust(specific, airborne=True, at=t)
        if i % round(1.0 / (RATE * dt)) == 0:
            pending.append((t + latency, Pose(t, p.copy(), euler.copy())))
        while pending and pending[0][0] <= t + 1e-12:
            est.add_pose(pending.pop(0)[1], t)
        if i % round(1.0 / (telemetry_hz * dt)) == 0:
            est.add_telemetry(Telemetry(t=t, euler=euler.copy(), attitude_t=t))
        if t > 1.0 and i % round(0.01 / dt) == 5:  # at every phase of the flips
            errs.append(abs(est.state_at(t)[3] - v[0]))
        history.append((t, p.copy(), euler))
        a = rotation_matrix(*euler)[:, 2] * specific - np.array([0.0, 0.0, GRAVITY])
        p, v = p + v * dt + 0.5 * a * dt * dt, v + a * dt
    return np.array(errs)


def test_a_tilt_that_turns_within_the_latency_is_flown_as_it_was_measured() -> None:
    """Each piece of the prediction over the mocap latency turns the thrust by the tilt
    measured then, not by the newest: taken for the whole 43 ms, the newest put up to
    g * 0.24 rad * 0.043 s = 0.10 m/s into the velocity of a rocking vehicle, and the NMPC
    chased that error into a limit cycle (envelope run 421)."""
    # the daemon's ATTITUDE stream, 50 Hz: a flip is placed within 20 ms, so at most
    # g * 0.24 * 0.01 = 0.024 m/s is left
    assert _rocking(latency=0.043, telemetry_hz=50.0).max() < 0.03
    # the campaign runner's one attitude per 10 Hz tick places it within 100 ms: half the
    # newest-tilt error is the least it must do
    assert _rocking(latency=0.043, telemetry_hz=10.0).max() < 0.06


def test_a_stale_pose_stream_keeps_the_histories_bounded() -> None:
    """An orphaned daemon: no poses any more, yet a thrust and a tilt every tick. The filter's
    time stands still; what it keeps must not grow with the ticks, or every tick gets slower
    (one spun at 91 % CPU after 53 min and never answered SIGTERM)."""
    est = DroneEstimator(CFG)
    est.set_thrust(GRAVITY, airborne=True)
    _feed(est, lambda t: (np.array([0.0, 0.0, 1.0]), np.zeros(3)), 0.0, 1.0)
    for k in range(5000):
        t = 1.0 + 0.02 * k
        est.set_thrust(GRAVITY, airborne=True, at=t + 0.02)
        est.add_telemetry(Telemetry(t=t, euler=np.zeros(3), attitude_t=t))
    assert len(est._thrust) <= 256 and len(est._tilts) <= 256
    x = est.state_at(101.0)
    assert x is not None and np.all(np.isfinite(x))


def test_the_models_drag_is_not_learned_as_a_disturbance() -> None:
    """A level vehicle at hover thrust coasting at 1.5 m/s, slowed by drag 0.3 1/s: with the
    model's drag the estimator expects the deceleration and d stays at zero; without it, d
    learns the drag of the moment, which changes with the speed."""
    k = 0.3

    def truth(t: float) -> tuple[np.ndarray, np.ndarray]:
        v0 = 1.5
        x = v0 / k * (1.0 - np.exp(-k * t))
        return np.array([x, 0.0, 1.0]), np.zeros(3)

    learned = {}
    for drag in ((k, k, 0.0), (0.0, 0.0, 0.0)):
        est = DroneEstimator(dataclasses.replace(CFG, disturbance_model="acceleration"), drag)
        est.set_thrust(GRAVITY, airborne=True)
        _feed(est, truth, 0.0, 2.0, noise=1e-4)
        learned[drag[0]] = est.disturbance[0]
        v_true = 1.5 * np.exp(-k * 2.0)
        assert abs(est.state_at(1.99 + 0.01)[3] - v_true) < 0.02
    assert abs(learned[k]) < 0.03
    assert learned[0.0] < -0.5 * k * 1.5 * np.exp(-k * 2.0)  # it learned (most of) -k v


def test_looking_ahead_changes_nothing_the_next_pose_uses() -> None:
    """state_at() is a look-ahead: a filter asked for the state between poses must fuse the
    next pose exactly as one never asked. It once dropped the thrusts scheduled between the
    pose's time and the time asked, and a dropout's dead reckoning ran off to 12 m."""
    runs = []
    for ask in (False, True):
        est = DroneEstimator(CFG)
        est.set_thrust(GRAVITY, airborne=True)
        for k in range(200):
            t = k / RATE
            if k % 10 == 0:  # a tick: a new thrust from a little later, and a look-ahead
                est.set_thrust(GRAVITY + (0.5 if k % 20 else -0.5), airborne=True, at=t + 0.03)
                if ask:
                    est.state_at(t + 0.05)
            est.add_pose(Pose(t, np.array([0.0, 0.0, 1.0]), np.zeros(3)), t + 0.04)
        runs.append(est.state_at(2.0))
    assert np.array_equal(runs[0], runs[1])


def _pushed(est: DroneEstimator, push: float, bias: float, t1: float, imu_until: float = 1e9):
    """Level hover at 1 m; from t = 1 s a sideways push of ``push`` m/s^2 (x). Poses at 100 Hz,
    the accelerometer at 50 Hz (body x = push + bias, z = g) until ``imu_until``. Returns
    (t, disturbance x, estimated x - true x) per pose."""
    est.set_thrust(GRAVITY, airborne=True)
    rng = np.random.default_rng(4)
    out = []
    for i in range(round(t1 * RATE)):
        t = i / RATE
        s = max(0.0, t - 1.0)
        p = np.array([0.5 * push * s * s, 0.0, 1.0])
        if i % 2 == 0 and t < imu_until:
            force = np.array([(push if t >= 1.0 else 0.0) + bias, 0.0, GRAVITY])
            est.add_telemetry(Telemetry(t, euler=np.zeros(3), specific_force=force, imu_t=t))
        est.add_pose(Pose(t, p + 0.001 * rng.standard_normal(3), np.zeros(3)), t)
        out.append((t, float(est.disturbance[0]), float(est.state_at(t)[0] - p[0])))
    return np.array(out)


def test_the_accelerometer_gives_the_push_at_once_and_d_learns_its_bias() -> None:
    """estimator.imu_drag: a sideways push shows in the disturbance within a few accelerometer
    samples (position-only d needs the position to move first: under half of it after 0.15 s),
    and a biased accelerometer leaves no offset: d learns the bias, the sum is the push."""
    imu = dataclasses.replace(CFG, disturbance_model="acceleration", imu_drag=True)
    poses = dataclasses.replace(CFG, disturbance_model="acceleration", imu_drag=False)
    with_imu = _pushed(DroneEstimator(imu), push=1.0, bias=0.0, t1=1.2)
    without = _pushed(DroneEstimator(poses), push=1.0, bias=0.0, t1=1.2)
    at = np.searchsorted(with_imu[:, 0], 1.15)
    assert with_imu[at, 1] > 0.8
    assert without[at, 1] < 0.5
    biased = _pushed(DroneEstimator(imu), push=0.0, bias=0.2, t1=8.0)
    # the bias, learned away by d (its mean: each pose's 1 mm noise moves d by a few cm/s^2)
    assert abs(biased[-300:, 1].mean()) < 0.03
    assert np.abs(biased[-100:, 2]).max() < 0.005  # and no offset in the position


def test_a_stale_accelerometer_or_the_ground_takes_it_out() -> None:
    """The accelerometer's drag counts only while it is fresh (rates_max_age) and airborne."""
    imu = dataclasses.replace(CFG, disturbance_model="acceleration", imu_drag=True)
    est = DroneEstimator(imu)
    trace = _pushed(est, push=1.0, bias=0.0, t1=1.5, imu_until=1.3)
    during = trace[np.searchsorted(trace[:, 0], 1.25), 1]
    after = trace[-1, 1]  # 0.2 s after the last sample: d alone, still learning the push
    assert during > 0.9 and after < 0.9
    assert after == pytest.approx(float(est._pos.x[2][0]), abs=1e-9)
    ground = DroneEstimator(imu)
    ground.set_thrust(None, airborne=False)
    ground.add_pose(Pose(0.0, np.array([0.0, 0.0, 0.08]), np.zeros(3)), 0.0)
    force = np.array([1.0, 0.0, GRAVITY])
    ground.add_telemetry(Telemetry(0.01, euler=np.zeros(3), specific_force=force, imu_t=0.01))
    ground.state_at(0.02)
    assert np.allclose(ground.disturbance, 0.0)


def test_an_accelerometer_spike_is_clipped_to_the_disturbance_bound() -> None:
    """A bounce or a failing accelerometer (50 m/s^2 sideways) gives the NMPC at most
    disturbance_max per axis, as d alone is clipped: the accelerometer's term and the sum."""
    imu = dataclasses.replace(CFG, disturbance_model="acceleration", imu_drag=True)
    est = DroneEstimator(imu)
    est.set_thrust(GRAVITY, airborne=True)
    for i in range(50):
        t = i / RATE
        force = np.array([50.0, -50.0, GRAVITY])
        est.add_telemetry(Telemetry(t, euler=np.zeros(3), specific_force=force, imu_t=t))
        est.add_pose(Pose(t, np.array([0.0, 0.0, 1.0]), np.zeros(3)), t)
    d = est.disturbance
    m = CFG.disturbance_max
    assert np.all(np.abs(d) <= m + 1e-12)
    assert est._imu_drag[0] == pytest.approx(m) and est._imu_drag[1] == pytest.approx(-m)


def test_the_sum_of_d_and_the_accelerometer_is_clipped_as_well() -> None:
    """Poses that speed up sideways at 6 m/s^2 while the accelerometer reads 50: its term is
    clipped to disturbance_max and d learns the rest, so the two together reach past the bound;
    the NMPC still gets at most disturbance_max."""
    imu = dataclasses.replace(CFG, disturbance_model="acceleration", imu_drag=True)
    est = DroneEstimator(imu)
    est.set_thrust(GRAVITY, airborne=True)
    for i in range(150):
        t = i / RATE
        force = np.array([50.0, 0.0, GRAVITY])
        est.add_telemetry(Telemetry(t, euler=np.zeros(3), specific_force=force, imu_t=t))
        est.add_pose(Pose(t, np.array([3.0 * t * t, 0.0, 1.0]), np.zeros(3)), t)
    m = CFG.disturbance_max
    assert est._imu_drag[0] + est._pos.x[2][0] > m + 0.5  # what d and the term add up to
    assert est.disturbance[0] == pytest.approx(m)
