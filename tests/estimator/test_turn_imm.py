"""The straight / turn / wander / manoeuvre IMM on synthetic tracks (1 mm noise, 100 Hz) against ca."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest

from landerd.bench.tracker import MOTIONS, circle_track, line_track, prediction_errors
from landerd.config import ConfigError, EstimatorConfig, config_from_dict
from landerd.estimator.platform import PlatformTracker
from landerd.estimator.turn_imm import _WANDER, TurnIMM
from landerd.sim.scenario import builtin
from landerd.sim.world import platform_track
from landerd.types import Pose

CA = dataclasses.replace(EstimatorConfig(), platform_model="ca")
IMM = dataclasses.replace(EstimatorConfig(), platform_model="imm")


def test_circle_predicted_1s_ahead_within_3cm_where_ca_is_off_by_far_more() -> None:
    # the deck's turn is the motion: ca follows the tangent parabola and lags the turning
    # acceleration (1 m circle: ~29 cm, 2 m circle: ~8 cm 1 s ahead)
    for name, ca_worse_than in (("circle_r1_1mps", 0.20), ("circle_r2_1mps", 0.05)):
        imm = prediction_errors(IMM, MOTIONS[name], seed=5)
        ca = prediction_errors(CA, MOTIONS[name], seed=5)
        assert imm.mean() < 0.03 and np.percentile(imm, 95) < 0.05, name
        assert ca.mean() > ca_worse_than, name
        assert imm.mean() < ca.mean() / 3, name


def test_fast_circle_of_the_campaign_within_5cm() -> None:
    # 3 m circle at 2 m/s (the tuning campaign draws 0.5-2.5 m/s): 1.33 m/s^2 of turn
    def fast(t: np.ndarray) -> np.ndarray:
        return circle_track(t, radius=3.0, speed=2.0)

    imm = prediction_errors(IMM, fast, seed=2)
    ca = prediction_errors(CA, fast, seed=2)
    assert imm.mean() < 0.05
    assert ca.mean() > 3 * imm.mean()


def test_static_line_and_pushed_platform_no_worse_than_ca() -> None:
    for seed in (3, 4):
        assert prediction_errors(IMM, line_track, seed=seed).mean() < 0.02
    assert prediction_errors(IMM, MOTIONS["static"], seed=4).mean() < 0.02
    for name in ("random_walk", "heading_walk"):
        imm = prediction_errors(IMM, MOTIONS[name], seed=6).mean()
        ca = prediction_errors(CA, MOTIONS[name], seed=6).mean()
        assert imm < ca, name


def _cart_track(speed: float, seed: int, until: float) -> Callable[[np.ndarray], np.ndarray]:
    """The stand-in's pushed cart at ``speed`` (its own path and random stream, 100 Hz)."""
    scenario = builtin("random")
    motion = dataclasses.replace(scenario.platform.motion, speed=speed)
    scenario = dataclasses.replace(
        scenario, platform=dataclasses.replace(scenario.platform, motion=motion)
    )
    path = platform_track(scenario, seed, every=0.01, until=until)

    def track(t: np.ndarray) -> np.ndarray:
        return path[np.round(t * 100).astype(int)]

    return track


def test_a_pushed_cart_whose_steering_wanders_is_predicted_by_the_wander_mode() -> None:
    """The stand-in's push at 2 m/s (turn rate 0.5 rad/s std, decorrelating in 1 s), 0.5 s
    ahead: against the same tracker with its wander mode made a copy of the turn mode (what
    the tracker was before the mode), the error drops by more than 8 %. The measured drop
    on seeds 5000-5003 is 9-22 %."""
    same = dataclasses.replace(IMM, platform_wander_noise=IMM.platform_turn_noise)
    wander, copy = 0.0, 0.0
    for seed in (5000, 5002):
        track = _cart_track(2.0, seed, 16.0)
        wander += prediction_errors(IMM, track, seed=seed, ahead=0.5, duration=15.0).mean()
        copy += prediction_errors(same, track, seed=seed, ahead=0.5, duration=15.0).mean()
    assert wander < 0.92 * copy, (wander, copy)


def _wander_only(tau: float, w: float = 0.5) -> TurnIMM:
    """An IMM sure of its wander mode: at the origin, 2 m/s along x, turning left at w."""
    imm = TurnIMM(1e-3, 0.01, 1.0, 0.02, 0.5, 0.5, 0.01, wander_tau=tau)
    imm.reset(0.0, np.zeros(3), np.array([2.0, 0.0, 0.0]))
    imm.x[:, 4] = w
    imm.mu = np.array([0.0, 0.0, 1.0, 0.0])
    return imm


def _relaxing_truth(tau: float, w: float, t: float) -> np.ndarray:
    """x, y after t of 2 m/s along x turning at w relaxing with tau (fine quadrature)."""
    s = np.linspace(0.0, t, 20001)
    heading = w * tau * (1.0 - np.exp(-s / tau)) if tau > 0 else w * s
    return np.array(
        [np.trapezoid(2.0 * np.cos(heading), s), np.trapezoid(2.0 * np.sin(heading), s)]
    )


@pytest.mark.parametrize("tau", [0.0, 0.5, 1.0])
def test_the_wander_modes_turn_relaxes_to_straight_over_the_horizon(tau: float) -> None:
    """The predicted path of a wander mode turning at 0.5 rad/s is the turn relaxing with
    ``wander_tau`` (0: held), within 1 mm at 1 s; and the filter's own motion over a hundred
    10 ms steps lands where the prediction says (one model in both)."""
    imm = _wander_only(tau)
    times = np.array([0.3, 1.0])
    pred = imm.positions(times)[:, 0:2]
    for t, p in zip(times, pred, strict=True):
        assert np.linalg.norm(p - _relaxing_truth(tau, 0.5, t)) < 1e-3, (tau, t)
    x = imm.x[_WANDER].copy()
    for _ in range(100):
        x, _jac = imm._move(_WANDER, x, 0.01)
    assert np.linalg.norm(x[0:2] - pred[1]) < 1e-3
    assert x[4] == pytest.approx(0.5 * (np.exp(-1.0 / tau) if tau > 0 else 1.0), rel=1e-6)
    held, relaxed = _relaxing_truth(0.0, 0.5, 1.0), _relaxing_truth(1.0, 0.5, 1.0)
    assert np.linalg.norm(held - relaxed) > 0.1  # the two differ: the test tells them apart


def test_a_pushed_carts_deck_is_predicted_with_its_turn_relaxing() -> None:
    """The stand-in's push at 2.5 m/s (turn rate 0.5 rad/s std, decorrelating in 1 s), 1 s
    ahead, the NMPC's horizon: a relaxing wander mode (the default) against one that holds its
    turn (``platform_wander_tau: 0``). Measured: 6 % closer on seeds 5000 and 5002 (71 against
    76 cm summed), 2-11 % on each of seeds 5000-5006."""
    held = dataclasses.replace(IMM, platform_wander_tau=0.0)
    relaxing, holding = 0.0, 0.0
    for seed in (5000, 5002):
        track = _cart_track(2.5, seed, 17.0)
        relaxing += prediction_errors(IMM, track, seed=seed, duration=15.0).mean()
        holding += prediction_errors(held, track, seed=seed, duration=15.0).mean()
    assert relaxing < 0.95 * holding, (relaxing, holding)


def _fly(tracker: PlatformTracker, track, t0: float, t1: float, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    t = np.arange(round(t0 * 100), round(t1 * 100)) / 100
    for ti, p in zip(t, track(t), strict=True):
        tracker.add_pose(Pose(float(ti), p + 1e-3 * rng.standard_normal(3), np.zeros(3)), ti)


def test_switches_from_straight_to_turn_when_the_deck_turns() -> None:
    """4 s on a straight line at 1 m/s, then a left turn of radius 2 m at the same speed."""

    def track(t: np.ndarray) -> np.ndarray:
        out = np.column_stack([t, np.zeros_like(t), np.full_like(t, 0.3)])
        a = np.clip(t - 4.0, 0.0, None) / 2.0  # angle turned, rad
        turning = t > 4.0
        out[turning, 0] = 4.0 + 2.0 * np.sin(a[turning])
        out[turning, 1] = 2.0 * (1.0 - np.cos(a[turning]))
        return out

    tr = PlatformTracker(IMM)
    _fly(tr, track, 0.0, 4.0)
    imm = tr._kf
    probs = imm.mode_probabilities  # a turn at rate 0 is a straight line too: both fit
    assert probs["straight"] > 0.5 and probs["manoeuvre"] < 0.1
    assert abs(imm.turn_rate) < 0.05
    _fly(tr, track, 4.0, 6.0, seed=1)
    probs = imm.mode_probabilities  # the wander mode fits a turn too, relaxing: ~0.17
    assert probs["straight"] < 0.1 and probs["turn"] > 0.7
    assert imm.turn_rate == pytest.approx(0.5, rel=0.1)
    # and 2 s into the turn the prediction 1 s ahead is on the arc (ca, the same poses: 8.8 cm)
    pred = tr.predict(np.array([7.0]))[0]
    assert np.linalg.norm(pred - track(np.array([7.0]))[0]) < 0.04
    ca = PlatformTracker(CA)
    _fly(ca, track, 0.0, 4.0)
    _fly(ca, track, 4.0, 6.0, seed=1)
    assert np.linalg.norm(ca.predict(np.array([7.0]))[0] - track(np.array([7.0]))[0]) > 0.07


def test_prediction_std_grows_with_the_lead_and_is_ca_free() -> None:
    tr = PlatformTracker(IMM)
    _fly(tr, lambda t: circle_track(t, radius=2.0, speed=1.0), 0.0, 5.0)
    s0, s1, s3 = (tr.prediction_std(dt) for dt in (0.0, 1.0, 3.0))
    assert s0 is not None and s1 is not None and s3 is not None
    assert s0 < 0.005 < s1 < s3
    assert PlatformTracker(CA).prediction_std(1.0) is None


@pytest.mark.parametrize(
    "key",
    [
        "platform_imm_accel_noise",
        "platform_manoeuvre_noise",
        "platform_turn_noise",
        "platform_wander_noise",
    ],
)
def test_imm_noise_must_be_positive_and_the_error_names_the_key(key: str) -> None:
    with pytest.raises(ConfigError) as info:
        config_from_dict({"estimator": {"platform_model": "imm", key: 0.0}})
    assert key in str(info.value)


def test_a_negative_wander_relaxation_is_an_error_naming_the_key() -> None:
    with pytest.raises(ConfigError) as info:
        config_from_dict({"estimator": {"platform_wander_tau": -1.0}})
    assert "platform_wander_tau" in str(info.value)


def test_unknown_platform_model_is_an_error_naming_the_key() -> None:
    with pytest.raises(ConfigError) as info:
        config_from_dict({"estimator": {"platform_model": "ct"}})
    assert "platform_model" in str(info.value)


def test_horizon_error_scores_the_prediction_that_came_due() -> None:
    """The tracker's own 1 s predictions against the poses: ca on the fast circle is scored
    at its real error (tens of cm), imm at a few cm; nothing before the first comes due."""

    def fast(t: np.ndarray) -> np.ndarray:
        return circle_track(t, radius=3.0, speed=2.0)

    scored = {}
    for name, model in (("ca", CA), ("imm", IMM)):
        cfg = dataclasses.replace(model, platform_check_ahead=1.0)
        tr = PlatformTracker(cfg)
        _fly(tr, fast, 0.0, 0.9)
        assert tr.horizon_error is None
        _fly(tr, fast, 0.9, 8.0)
        scored[name] = tr.horizon_error
        truth = prediction_errors(cfg, fast, seed=0, duration=8.0, warmup=6.0)
        assert scored[name] == pytest.approx(float(np.sqrt(np.mean(truth**2))), rel=0.3), name
    assert scored["ca"] > 0.15 and scored["imm"] < 0.05


def test_horizon_error_is_scored_from_poses_at_the_control_rate() -> None:
    """The pilot fuses the newest pose once per tick: 10 Hz poses are scored too."""
    for name, model in (("ca", CA), ("imm", IMM)):
        # 0.45 s ahead: due 0.05 s before a pose comes
        tr = PlatformTracker(dataclasses.replace(model, platform_check_ahead=0.45))
        for i in range(50):
            t = i / 10
            tr.add_pose(Pose(t, np.array([2.0, 1.0, 0.3]), np.zeros(3)), t)
        assert tr.horizon_error is not None and tr.horizon_error < 0.005, name
