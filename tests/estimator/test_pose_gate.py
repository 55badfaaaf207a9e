"""The one pose gate: each reason, the bound since the last accepted pose, a new stream."""

from __future__ import annotations

import math

import numpy as np

from landerd.config import EstimatorConfig
from landerd.estimator.pose_gate import GateLimits, PoseGate

CFG = EstimatorConfig()
P = np.array([1.0, 2.0, 1.0])
E = np.zeros(3)


def test_every_reason_is_counted_and_the_good_stream_goes_on() -> None:
    gate = PoseGate(GateLimits.drone(CFG))
    assert gate.check(0.0, P, E, 0.0).kind == "accepted"  # the first pose starts the stream
    kinds = [
        gate.check(0.01, P + np.array([np.nan, 0, 0]), E, 0.01).kind,
        gate.check(0.01, P + np.array([2e4, 0, 0]), E, 0.01).kind,  # beyond any room
        gate.check(0.5, P, E, 0.01).kind,  # 0.49 s in the future
        gate.check(0.0, P, E, 0.01).kind,  # not newer than the last accepted
        gate.check(0.01, P + np.array([0.3, 0, 0]), E, 0.01).kind,  # 30 m/s
        gate.check(0.01, P, E + np.array([0, 0, 1.0]), 0.01).kind,  # 100 rad/s
    ]
    assert kinds == ["invalid", "invalid", "future", "stale", "outlier", "outlier"]
    assert gate.counts == {"outlier": 2, "stale": 1, "future": 1, "invalid": 2, "reset": 0}
    # what the airframe can do since the last accepted pose: 15 m/s x 10 ms + the 0.10 m gate
    assert gate.check(0.01, P + np.array([0.2, 0, 0]), E, 0.01).accepted
    assert gate.rejections_since(0.0) == 6 and gate.rejections_since(0.011) == 0


def test_the_bound_grows_with_the_time_since_the_last_accepted_pose() -> None:
    gate = PoseGate(GateLimits.drone(CFG))
    gate.check(0.0, P, E, 0.0)
    assert gate.check(0.1, P + np.array([2.0, 0, 0]), E, 0.1).kind == "outlier"  # 20 m/s
    # the rejected pose moved nothing: 1 s after the last accepted, 2 m is possible
    assert gate.check(1.0, P + np.array([2.0, 0, 0]), E, 1.0).accepted


def test_a_prediction_tightens_the_gate() -> None:
    gate = PoseGate(GateLimits.drone(CFG))
    gate.check(0.0, P, E, 0.0)
    ahead = gate.check(0.01, P + np.array([0.2, 0, 0]), E, 0.01, predict=lambda t: (P, E))
    assert ahead.kind == "outlier" and "innovation" in ahead.why
    assert math.isclose(ahead.jump, 0.2)


def test_a_stream_that_stays_elsewhere_is_taken_after_reset_after_in_a_row() -> None:
    gate = PoseGate(GateLimits.drone(CFG))
    gate.check(0.0, P, E, 0.0)
    moved = P + np.array(
        [5.0, 0, 0]
    )  # VICON re-calibrated: the drone's pose is 5 m away from now on
    kinds = [
        gate.check(0.01 * k, moved, E, 0.01 * k).kind for k in range(1, CFG.pose_reset_after + 1)
    ]
    assert kinds == ["outlier"] * (CFG.pose_reset_after - 1) + ["reset"]
    assert gate.counts["reset"] == 1 and gate.check(0.5, moved, E, 0.5).kind == "accepted"


def test_the_platform_gate_has_its_own_limits_and_no_attitude() -> None:
    gate = PoseGate(GateLimits.platform(CFG))
    gate.check(0.0, P, None, 0.0)
    assert (
        gate.check(0.1, P + np.array([0.65, 0, 0]), None, 0.1).kind == "outlier"
    )  # 5 m/s x 0.1 + 0.1
    assert gate.check(0.1, P + np.array([0.55, 0, 0]), None, 0.1).accepted
