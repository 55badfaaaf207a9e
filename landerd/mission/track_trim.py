"""Integral action on the tracking error, in the moving deck's own frame.

Chasing a deck at speed the loop settles behind it: rotor drag the controller does not model
(a force along the velocity, which turns with it on a curve), the autopilot's lag and the
command delay leave a steady error along and across the deck's path (15-20 cm at 2.3 m/s on a
3 m circle, tune.yaml run 0), which the world-frame disturbance estimate, constant over the
horizon and slow to turn, does not remove. The commit to descend (err + prediction error
within commit_error) then never comes and the run times out in TRACK.

The trim integrates the estimated error (deck minus drone) in the frame of the deck's velocity
(along, across), so a lag that turns with the path is a constant to it, and the reference aims
at the deck plus the trim turned back by each stage's heading. It only runs in TRACK and
DESCEND while the deck moves faster than ``trim_min_speed`` (slower, the heading is noise and a
static deck's offsets are the disturbance estimate's), is capped at ``trim_max`` and starts
from zero at every approach.
"""

from __future__ import annotations

import math

import numpy as np

from landerd.config import MissionConfig


class TrackTrim:
    """The (along, across) offset the reference adds to the deck while tracking it."""

    def __init__(self, config: MissionConfig) -> None:
        self.config = config
        self.offset = np.zeros(2)
        self._t: float | None = None

    def reset(self) -> None:
        self.offset[:] = 0.0
        self._t = None

    def update(
        self, t: float, drone_xy: np.ndarray, deck_xy: np.ndarray, deck_velocity: np.ndarray
    ) -> None:
        """One tick of integration on the error ``deck - drone`` (estimates, m)."""
        c = self.config
        dt = 0.0 if self._t is None else min(max(t - self._t, 0.0), 0.5)
        self._t = t
        speed = float(np.hypot(deck_velocity[0], deck_velocity[1]))
        if c.track_integral <= 0 or speed < c.trim_min_speed or dt <= 0:
            return
        err = np.asarray(deck_xy, float)[0:2] - np.asarray(drone_xy, float)[0:2]
        along = np.asarray(deck_velocity, float)[0:2] / speed
        across = np.array([-along[1], along[0]])
        self.offset += c.track_integral * dt * np.array([err @ along, err @ across])
        norm = float(np.linalg.norm(self.offset))
        if norm > c.trim_max:
            self.offset *= c.trim_max / norm

    def world(self, velocities: np.ndarray) -> np.ndarray:
        """The offset (n, 3) in the world at each stage's deck velocity ``velocities`` (n, 3);
        zero where the deck is slower than ``trim_min_speed``."""
        v = np.asarray(velocities, float)
        speed = np.hypot(v[:, 0], v[:, 1])
        out = np.zeros((len(v), 3))
        moving = speed >= self.config.trim_min_speed
        if not np.any(moving) or not np.any(self.offset):
            return out
        along = v[moving, 0:2] / speed[moving, None]
        across = np.stack([-along[:, 1], along[:, 0]], axis=1)
        out[moving, 0:2] = self.offset[0] * along + self.offset[1] * across
        return out

    @property
    def size(self) -> float:
        return math.hypot(*self.offset)
