"""The tracking trim: integral action in the deck's frame (landerd/mission/track_trim.py)."""

from __future__ import annotations

import dataclasses

import numpy as np

from landerd.config import MissionConfig
from landerd.mission.track_trim import TrackTrim


def circle(t: float, speed: float = 2.0, radius: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    w = speed / radius
    p = radius * np.array([np.cos(w * t), np.sin(w * t), 0.0])
    v = speed * np.array([-np.sin(w * t), np.cos(w * t), 0.0])
    return p, v


def test_a_lag_that_turns_with_the_path_is_one_constant_offset() -> None:
    """A drone 0.15 m behind and 0.05 m outside a deck on a circle: the trim grows along and
    across the path, the same numbers whichever way the deck is heading."""
    config = MissionConfig()
    trim = TrackTrim(config)
    dt = 0.05
    for k in range(30):  # 1.5 s
        t = k * dt
        p, v = circle(t)
        along = v[0:2] / np.linalg.norm(v[0:2])
        outward = p[0:2] / np.linalg.norm(p[0:2])
        drone = p[0:2] - 0.15 * along + 0.05 * outward
        trim.update(t, drone, p[0:2], v)
    # 29 steps of the error times the gain (the first tick only starts the clock)
    expected = config.track_integral * 29 * dt * np.array([0.15, 0.05])
    assert np.allclose(trim.offset, expected, atol=1e-9)  # across: the deck's left is inward
    # in the world it points ahead of the deck, wherever the deck heads
    _, v = circle(10.0)
    world = trim.world(v[None])[0]
    assert np.isclose(world[0:2] @ (v[0:2] / np.linalg.norm(v[0:2])), expected[0])
    assert world[2] == 0.0


def test_the_trim_is_capped_idle_on_a_slow_deck_and_reset() -> None:
    config = dataclasses.replace(MissionConfig(), trim_max=0.2)
    trim = TrackTrim(config)
    for k in range(200):
        trim.update(0.05 * k, np.zeros(2), np.array([1.0, 0.0]), np.array([2.0, 0.0, 0.0]))
    assert np.isclose(trim.size, 0.2)
    slow = np.array([[config.trim_min_speed * 0.5, 0.0, 0.0]])
    assert np.all(trim.world(slow) == 0.0)  # a crawling deck's heading is noise
    before = trim.offset.copy()
    trim.update(20.0, np.zeros(2), np.array([1.0, 0.0]), slow[0])
    assert np.array_equal(trim.offset, before)  # nor does it integrate there
    trim.reset()
    assert trim.size == 0.0


def test_a_zero_gain_turns_it_off() -> None:
    trim = TrackTrim(dataclasses.replace(MissionConfig(), track_integral=0.0))
    for k in range(20):
        trim.update(0.1 * k, np.zeros(2), np.array([0.5, 0.5]), np.array([2.0, 0.0, 0.0]))
    assert trim.size == 0.0
