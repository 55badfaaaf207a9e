"""`landerd bench tracker`: the platform predictor's error on synthetic tracks, cv, ca and imm.

Each track is sampled at the mocap rate with Gaussian position noise; after a warm-up, at every
control tick the tracker predicts the deck 1 s ahead (the NMPC's horizon) and the error to the
truth is collected. Prints one row per (model, motion): mean, p95 and max error in cm.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from landerd.config import EstimatorConfig
from landerd.estimator.platform import PlatformTracker
from landerd.types import Pose

Track = Callable[[np.ndarray], np.ndarray]  # times (n,) -> positions (n, 3)


def static_track(t: np.ndarray) -> np.ndarray:
    return np.tile([1.0, 2.0, 0.3], (len(t), 1))


def line_track(t: np.ndarray, speed: float = 1.0) -> np.ndarray:
    return np.column_stack([speed * t, np.full_like(t, 0.2), np.full_like(t, 0.3)])


def circle_track(t: np.ndarray, radius: float = 2.0, speed: float = 1.0) -> np.ndarray:
    w = speed / radius
    return np.column_stack([radius * np.cos(w * t), radius * np.sin(w * t), np.full_like(t, 0.3)])


def random_walk_track(seed: int, speed: float = 0.5, tau: float = 1.5) -> Track:
    """A platform pushed by hand: velocity an Ornstein-Uhlenbeck process (std ``speed``)."""

    def track(t: np.ndarray) -> np.ndarray:
        rng = np.random.default_rng(seed)
        dt = float(t[1] - t[0])
        v = np.zeros(2)
        p = np.zeros(2)
        out = np.zeros((len(t), 3))
        a = np.exp(-dt / tau)
        for i in range(len(t)):
            out[i, :2] = p
            v = a * v + speed * np.sqrt(1 - a * a) * rng.standard_normal(2)
            p = p + v * dt
        out[:, 2] = 0.3
        return out

    return track


def heading_walk_track(seed: int, speed: float = 0.7, turn_std: float = 0.5) -> Track:
    """A platform pushed by hand, steered: constant speed, heading a random walk."""

    def track(t: np.ndarray) -> np.ndarray:
        rng = np.random.default_rng(seed)
        dt = float(t[1] - t[0])
        heading = 0.0
        p = np.zeros(2)
        out = np.zeros((len(t), 3))
        for i in range(len(t)):
            out[i, :2] = p
            heading += turn_std * np.sqrt(dt) * rng.standard_normal()
            p = p + speed * dt * np.array([np.cos(heading), np.sin(heading)])
        out[:, 2] = 0.3
        return out

    return track


MOTIONS: dict[str, Track] = {
    "static": static_track,
    "line_1mps": line_track,
    "circle_r2_1mps": circle_track,
    "circle_r1_1mps": lambda t: circle_track(t, radius=1.0),
    "random_walk": random_walk_track(seed=7),
    "heading_walk": heading_walk_track(seed=8),
}


def prediction_errors(
    config: EstimatorConfig,
    track: Track,
    *,
    seed: int = 0,
    rate: float = 100.0,
    noise: float = 0.001,
    duration: float = 20.0,
    ahead: float = 1.0,
    warmup: float = 3.0,
    tick: float = 0.1,
) -> np.ndarray:
    """Errors (m) of the ``ahead`` prediction, one per control tick after the warm-up."""
    rng = np.random.default_rng(seed)
    n = round((duration + ahead) * rate)
    t = np.arange(n) / rate
    truth = track(t)
    meas = truth + noise * rng.standard_normal(truth.shape)
    tracker = PlatformTracker(config)
    every = round(tick * rate)
    k_ahead = round(ahead * rate)
    errors = []
    for i in range(round(duration * rate)):
        tracker.add_pose(Pose(float(t[i]), meas[i], np.zeros(3)), float(t[i]))
        if t[i] >= warmup and i % every == 0:
            pred = tracker.predict(np.array([t[i] + ahead]))[0]
            errors.append(float(np.linalg.norm(pred - truth[i + k_ahead])))
    return np.array(errors)
