"""Platform tracker on synthetic tracks (1 mm noise, 100 Hz), the cv/ca choice, gating."""

from __future__ import annotations

import dataclasses

import numpy as np

from landerd.bench.tracker import MOTIONS, line_track, prediction_errors
from landerd.config import EstimatorConfig
from landerd.estimator.platform import PlatformTracker
from landerd.types import Pose

CFG = EstimatorConfig()


def test_line_1mps_predicted_1s_ahead_within_2cm() -> None:
    for seed in (3, 4):
        e = prediction_errors(CFG, line_track, seed=seed)
        assert e.mean() < 0.02 and np.percentile(e, 95) < 0.03


def test_static_platform_stays_put() -> None:
    e = prediction_errors(CFG, MOTIONS["static"], seed=4)
    assert e.mean() < 0.02


def test_circle_and_pushed_platform_are_followed() -> None:
    circle = prediction_errors(CFG, MOTIONS["circle_r2_1mps"], seed=5)
    assert circle.max() < 0.16  # 1 s ahead on a 2 m circle at 1 m/s (cv: 28 cm)
    near = prediction_errors(CFG, MOTIONS["circle_r2_1mps"], seed=5, ahead=0.3)
    assert near.max() < 0.02
    for name in ("random_walk", "heading_walk"):
        walk = prediction_errors(CFG, MOTIONS[name], seed=6, ahead=0.3)
        assert np.percentile(walk, 95) < 0.3, name


def test_the_measurement_behind_ca() -> None:
    """ca: half cv's error on a circle 1 s ahead, a fifth 0.3 s ahead; both < 2 cm on a line."""
    cv = dataclasses.replace(CFG, platform_model="cv")
    circle_ca = prediction_errors(CFG, MOTIONS["circle_r2_1mps"], seed=6).mean()
    circle_cv = prediction_errors(cv, MOTIONS["circle_r2_1mps"], seed=6).mean()
    line_ca = prediction_errors(CFG, line_track, seed=6).mean()
    line_cv = prediction_errors(cv, line_track, seed=6).mean()
    assert circle_ca < circle_cv / 2
    near_ca = prediction_errors(CFG, MOTIONS["circle_r2_1mps"], seed=6, ahead=0.3).mean()
    near_cv = prediction_errors(cv, MOTIONS["circle_r2_1mps"], seed=6, ahead=0.3).mean()
    assert near_ca < near_cv / 4
    assert line_ca < 0.02 and line_cv < 0.02


def test_velocity_and_horizon_prediction() -> None:
    tr = PlatformTracker(CFG)
    rng = np.random.default_rng(1)
    for i in range(500):
        t = i / 100
        tr.add_pose(
            Pose(
                t, np.array([1.0 * t, -0.5 * t, 0.3]) + 1e-3 * rng.standard_normal(3), np.zeros(3)
            ),
            t,
        )
    now = 4.99
    assert np.allclose(tr.velocity(now), [1.0, -0.5, 0.0], atol=0.03)
    times = now + 0.1 * np.arange(11)
    pred = tr.predict(times)
    assert pred.shape == (11, 3)
    truth = np.column_stack([times, -0.5 * times, np.full(11, 0.3)])
    assert np.max(np.linalg.norm(pred - truth, axis=1)) < 0.03


def test_outliers_rejected_and_counted_then_reset_on_a_new_stream() -> None:
    tr = PlatformTracker(CFG)
    for i in range(200):
        t = i / 100
        tr.add_pose(Pose(t, np.array([0.0, 0.0, 0.3]), np.zeros(3)), t)
    ev = tr.add_pose(Pose(2.0, np.array([3.0, 0.0, 0.3]), np.zeros(3)), 2.0)
    assert ev is not None and ev.kind == "platform_outlier" and tr.counts["outlier"] == 1
    assert np.linalg.norm(tr.position(2.0) - [0, 0, 0.3]) < 0.01
    # the old sample is stale, a sample from the future is refused
    assert tr.add_pose(Pose(1.0, np.zeros(3), np.zeros(3)), 2.0).kind == "platform_stale"
    assert tr.add_pose(Pose(9.0, np.zeros(3), np.zeros(3)), 2.0).kind == "platform_future"
    assert tr.add_pose(Pose(2.01, np.array([np.nan, 0, 0]), np.zeros(3)), 2.01).kind == (
        "platform_invalid"
    )
    # the platform really was moved (re-surveyed): after pose_reset_after in a row, a new track
    events = [
        tr.add_pose(Pose(2.01 + i / 100, np.array([3.0, 0.0, 0.3]), np.zeros(3)), 2.01 + i / 100)
        for i in range(CFG.pose_reset_after)
    ]
    kinds = [e.kind if e else None for e in events]
    assert kinds.count("platform_reset") == 1 and tr.counts["reset"] == 1
    assert np.linalg.norm(tr.position(2.3) - [3.0, 0, 0.3]) < 0.01


def test_age_and_offset() -> None:
    cfg = dataclasses.replace(CFG, platform_offset=(0.0, 0.0, 0.05))
    tr = PlatformTracker(cfg)
    assert tr.age(0.0) == float("inf")
    tr.add_pose(Pose(1.0, np.array([1.0, 1.0, 0.25]), np.zeros(3)), 1.0)
    assert abs(tr.age(1.4) - 0.4) < 1e-9
    assert np.allclose(tr.position(1.0), [1.0, 1.0, 0.30])


def test_a_burst_after_a_stall_is_recovered_from_in_a_few_poses_not_lost() -> None:
    """A daemon stalled for 0.6 s gets the platform's poses in a burst (stamped on arrival):
    the filter fuses a wild velocity and turns the true poses away. The run of rejections moves
    as a platform can, so the track restarts from it at once, moving with the deck (waiting for
    pose_reset_after rejections would hold the platform 'lost' for 2 s: an abort)."""
    tr = PlatformTracker(EstimatorConfig())
    rng = np.random.default_rng(1)
    wall = world = tick = 0.0
    rejected_after_stall = 0
    while world < 30.0:
        stalled = 25.0 <= world < 25.6
        world += 0.01
        wall += 0.0001 if stalled else 0.01
        if wall >= tick:  # the daemon fuses the newest pose once per 0.1 s tick
            p = np.array([max(0.0, world - 23.0), 2.5, 0.3]) + rng.normal(0, 0.001, 3)
            ev = tr.add_pose(Pose(t=wall, position=p, euler=np.zeros(3)), wall + 0.005)
            rejected_after_stall += ev is not None and ev.kind == "platform_outlier"
            tick += 0.1
    assert rejected_after_stall <= 2
    assert tr.counts["reset"] == 1
    assert abs(tr.velocity(wall)[0] - 1.0) < 0.05
