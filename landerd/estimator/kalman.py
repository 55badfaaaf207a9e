"""A linear Kalman filter on integrator chains, several identical axes at once.

State per axis: ``[q, q', q'', ...]`` (``order`` entries). Every axis has the same transition,
noise and measurement (position only), so all axes share one covariance: the x, y and z of a
constant-velocity track, or the three Euler angles, cost one small matrix update together.

Process noise is continuous white noise entering at chosen derivatives (``noise`` maps a state
index to its spectral density) and is discretised exactly, so the filter behaves the same at
any sample rate. An optional known input acceleration enters at index 2 (as a CA chain's
acceleration does); the drone filter uses it for the model's thrust acceleration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def transition(order: int, dt: float) -> np.ndarray:
    """F(dt) of an integrator chain: F[i, j] = dt^(j-i) / (j-i)!."""
    f = np.zeros((order, order))
    for i in range(order):
        for j in range(i, order):
            f[i, j] = dt ** (j - i) / math.factorial(j - i)
    return f


def white_noise_q(order: int, dt: float, noise: dict[int, float]) -> np.ndarray:
    """Exact discrete covariance of white noise of density q entering at state index j.

    Q_ab = q * integral_0^dt s^(j-a)/(j-a)! * s^(j-b)/(j-b)! ds, for a, b <= j.
    """
    qd = np.zeros((order, order))
    for j, q in noise.items():
        for a in range(j + 1):
            for b in range(j + 1):
                n = 2 * j - a - b + 1
                qd[a, b] += q * dt**n / (n * math.factorial(j - a) * math.factorial(j - b))
    return qd


def input_gain(order: int, dt: float) -> np.ndarray:
    """How a known acceleration held over dt moves [q, q', ...]: [dt^2/2, dt, 0, ...]."""
    g = np.zeros(order)
    g[0] = 0.5 * dt * dt
    if order > 1:
        g[1] = dt
    return g


@dataclass
class Innovation:
    """One measurement's innovation: per-axis residual and its normalised square (NIS)."""

    residual: np.ndarray  # (axes,)
    nis: float  # sum over axes of residual^2 / S


class ChainKalman:
    """``axes`` identical integrator chains of ``order`` states, measured in position."""

    def __init__(
        self, order: int, axes: int, noise: dict[int, float], meas_std: float, init_std: tuple
    ) -> None:
        self.order = order
        self.axes = axes
        self.noise = dict(noise)
        self.meas_var = meas_std**2
        self.init_var = np.array([meas_std, *init_std], dtype=float) ** 2
        self.x = np.zeros((order, axes))
        self.p = np.diag(self.init_var)
        self.t: float | None = None

    @property
    def initialised(self) -> bool:
        return self.t is not None

    def reset(self, t: float, position: np.ndarray, velocity: np.ndarray | None = None) -> None:
        self.x = np.zeros((self.order, self.axes))
        self.x[0] = position
        if velocity is not None and self.order > 1:
            self.x[1] = velocity
        self.p = np.diag(self.init_var)
        self.t = t

    def predicted(self, t: float, accel: np.ndarray | None = None) -> np.ndarray:
        """State at time t (forward only), the filter unchanged."""
        dt = max(0.0, t - self.t) if self.t is not None else 0.0
        x = transition(self.order, dt) @ self.x
        if accel is not None:
            x += np.outer(input_gain(self.order, dt), accel)
        return x

    def predict(self, t: float, accel: np.ndarray | None = None) -> None:
        dt = max(0.0, t - self.t) if self.t is not None else 0.0
        f = transition(self.order, dt)
        self.x = f @ self.x
        if accel is not None:
            self.x += np.outer(input_gain(self.order, dt), accel)
        self.p = f @ self.p @ f.T + white_noise_q(self.order, dt, self.noise)
        self.t = t

    def innovation(self, z: np.ndarray) -> Innovation:
        residual = np.asarray(z, dtype=float) - self.x[0]
        s = self.p[0, 0] + self.meas_var
        return Innovation(residual=residual, nis=float(residual @ residual / s))

    def update(self, z: np.ndarray) -> Innovation:
        """Fuse a position measurement taken at self.t (predict to its time first)."""
        inn = self.innovation(z)
        s = self.p[0, 0] + self.meas_var
        k = self.p[:, 0] / s
        self.x += np.outer(k, inn.residual)
        # Joseph form keeps P symmetric and positive under round-off
        i_kh = np.eye(self.order)
        i_kh[:, 0] -= k
        self.p = i_kh @ self.p @ i_kh.T + self.meas_var * np.outer(k, k)
        return inn

    def freeze(self, index: int) -> None:
        """Stop learning state ``index``: no noise, no correlation, so its gain is zero."""
        self.noise.pop(index, None)
        self.p[index, :] = 0.0
        self.p[:, index] = 0.0

    def unfreeze(self, index: int, density: float, std: float) -> None:
        if index in self.noise:
            return
        self.noise[index] = density
        self.p[index, index] = std**2
