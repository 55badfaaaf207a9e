"""The tracker scores its own predictions: the deck predicted ``ahead`` s before, against the
pose that then arrives. What the descent commit needs is how far the deck will be from where
the NMPC was told it would be; the filters' covariances do not know a push or a turn they do
not model (a ca track on a fast circle believes itself to a few mm and is 30 cm off 1 s ahead),
the realised error does.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

_STORE_EVERY = 0.02  # s between stored predictions (the mocap runs at 100-300 Hz)
# s, a pose this long after a prediction's time still scores it (carried on at the deck's
# velocity): the pilot fuses the newest pose once per tick, 10-50 Hz; after a longer gap the
# carry would be a guess
_DUE_WITHIN = 0.25


class PredictionCheck:
    """RMS horizontal error of the ``ahead`` predictions realised in the last ``window`` s."""

    def __init__(self, ahead: float, window: float) -> None:
        self.ahead = ahead
        self.window = window
        self._pending: deque[tuple[float, np.ndarray]] = deque()  # (target t, predicted xy)
        self._scores: deque[tuple[float, float]] = deque()  # (t, squared error)
        self._last_store = -math.inf

    def reset(self) -> None:
        self._pending.clear()
        self._scores.clear()
        self._last_store = -math.inf

    def add(self, t: float, xy: np.ndarray, velocity_xy: np.ndarray, predicted: np.ndarray) -> None:
        """A pose at t (deck xy, its velocity now) and the tracker's prediction for t + ahead."""
        while self._pending and self._pending[0][0] <= t:
            target, pred = self._pending.popleft()
            # the pose is up to one tick past the target time: carry the prediction there
            err = xy - (pred + velocity_xy * (t - target))
            if t - target <= _DUE_WITHIN:
                self._scores.append((t, float(err @ err)))
        while self._scores and self._scores[0][0] < t - self.window:
            self._scores.popleft()
        if t - self._last_store >= _STORE_EVERY:
            self._pending.append((t + self.ahead, np.array(predicted[0:2], dtype=float)))
            self._last_store = t

    @property
    def error(self) -> float | None:
        """m, None until a prediction has come due (the first ``ahead`` s of a track)."""
        if not self._scores:
            return None
        return math.sqrt(sum(s for _, s in self._scores) / len(self._scores))
