"""An interacting-multiple-model (IMM) track of a ground platform: straight or turning.

Horizontal state ``[x, y, vx, vy, w]`` (w the turn rate, rad/s) shared by four modes:

* ``straight``: constant velocity, the turn rate held at 0 (a static deck, a line);
* ``turn``: a coordinated turn, the velocity vector rotating at w, w a slow random walk (a
  circle, a steady curve);
* ``wander``: the same turn with w fast and mean-reverting, relaxing to straight with time
  constant ``wander_tau`` (a pushed cart's steering: a hand turns it and straightens it out).
  Without the mode the turn mode's w lagged a cart whose turn rate wanders by 0.5 rad/s in a
  second: the predicted acceleration was 0.68 of the true one at 2.3 m/s, and raising the turn
  mode's own noise instead doubled the error on a 2.3 m/s circle. As a random walk (no
  relaxation) it predicted the turn of the moment for the whole horizon: a pushed cart's deck
  1 s ahead was 32 cm off at 2.5 m/s, and the plan, pulled by its late stages to where the cart
  would not be, followed it 15 cm off (the same run with the true path: 3 cm);
* ``manoeuvre``: the turn with a much larger acceleration noise (a hand changing its push).

Straight and turn carry a small white acceleration noise, the manoeuvre a large one: a steady
motion is told apart by its likelihood (with one large noise for all, every mode fits equally,
the straight mode's zero turn rate is mixed into the turn at every pose and a 2 m circle was
predicted with half its turn rate, 20 cm off 1 s ahead). Each mocap pose runs
the IMM cycle (Blom and Bar-Shalom): mix the mode estimates by the switching probabilities,
predict and update each mode (an extended Kalman filter for the turn), weigh the modes by their
likelihoods. A constant-acceleration track extrapolates a circle along its tangent parabola
and its acceleration estimate lags the rotating centripetal one; the turn mode's prediction
stays on the arc. The height is a separate constant-velocity chain (the deck does not climb).

Predictions over the horizon run each mode's own motion forward and weigh them by the mode
probabilities, with the spread of the modes added to the covariance: the positional standard
deviation a prediction ``dt`` ahead is what the mission's descent commit looks at.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from landerd.estimator.kalman import ChainKalman, Innovation

_STRAIGHT, _TURN, _WANDER, _MANOEUVRE = 0, 1, 2, 3
_MODES = (_STRAIGHT, _TURN, _WANDER, _MANOEUVRE)
_NAMES = ("straight", "turn", "wander", "manoeuvre")
_M = len(_MODES)
_H = np.zeros((2, 5))
_H[0, 0] = _H[1, 1] = 1.0
_W_SMALL = 1e-6  # rad/s, below it the turn is evaluated by its series (sin(wT)/w -> T)
_W_REST_STD = 1e-3  # rad/s, straight mode's turn rate: 0, known
_W_INIT_STD = 1.0  # rad/s, turn rate unknown at (re)start
_V_INIT_STD = 1.0  # m/s, velocity unknown at (re)start


def _turn_matrix(w: float, dt: float) -> np.ndarray:
    """[x, y, vx, vy] after dt at turn rate w (coordinated turn; a straight line at w = 0)."""
    wt = w * dt
    if abs(w) < _W_SMALL:
        s_w, c_w = dt, 0.5 * w * dt * dt  # sin(wT)/w, (1 - cos(wT))/w to first order
    else:
        s_w, c_w = math.sin(wt) / w, (1.0 - math.cos(wt)) / w
    c, s = math.cos(wt), math.sin(wt)
    return np.array(
        [
            [1.0, 0.0, s_w, -c_w],
            [0.0, 1.0, c_w, s_w],
            [0.0, 0.0, c, -s],
            [0.0, 0.0, s, c],
        ]
    )


def _accel_q(dt: float, q: float) -> np.ndarray:
    """Discrete covariance on [x, y, vx, vy] of white acceleration of density q per axis."""
    a, b, c = dt**3 / 3.0, dt**2 / 2.0, dt
    out = np.zeros((4, 4))
    for i in (0, 1):
        out[i, i], out[i, i + 2], out[i + 2, i], out[i + 2, i + 2] = a * q, b * q, b * q, c * q
    return out


class TurnIMM:
    """Straight / turn / wander / manoeuvre IMM in the plane plus a constant-velocity height
    chain."""

    def __init__(
        self,
        meas_std: float,
        accel_noise: float,
        manoeuvre_noise: float,
        turn_noise: float,
        wander_noise: float,
        switch_rate: float,
        height_noise: float,
        wander_tau: float = 0.0,
    ) -> None:
        self.meas_var = meas_std**2
        # s per mode: the turn rate relaxes to 0 with this time constant (inf: held)
        relax = wander_tau if wander_tau > 0 else math.inf
        self.turn_tau = (math.inf, math.inf, relax, math.inf)
        self.accel_noise = (accel_noise, accel_noise, accel_noise, manoeuvre_noise)  # per mode
        self.turn_noise = (0.0, turn_noise, wander_noise, turn_noise)  # straight: w known 0
        self.switch_rate = switch_rate
        self.x = np.zeros((_M, 5))  # per mode
        self.p = np.stack([np.eye(5)] * _M)
        self.mu = np.full(_M, 1.0 / _M)  # mode probabilities
        self._z = ChainKalman(2, 1, {1: height_noise}, meas_std, (_V_INIT_STD,))
        self.t: float | None = None

    @property
    def initialised(self) -> bool:
        return self.t is not None

    @property
    def mode_probabilities(self) -> dict[str, float]:
        return {n: float(m) for n, m in zip(_NAMES, self.mu, strict=True)}

    @property
    def turn_rate(self) -> float:
        """The turn mode's turn rate, rad/s (left positive)."""
        return float(self.x[_TURN, 4])

    def reset(self, t: float, position: np.ndarray, velocity: np.ndarray | None = None) -> None:
        x = np.zeros(5)
        x[0:2] = position[0:2]
        if velocity is not None:
            x[2:4] = velocity[0:2]
        p = np.diag([self.meas_var, self.meas_var, _V_INIT_STD**2, _V_INIT_STD**2, 0.0])
        p_turn = p.copy()
        p_turn[4, 4] = _W_INIT_STD**2
        p[4, 4] = _W_REST_STD**2
        self.x = np.stack([x] * _M)
        self.p = np.stack([p] + [p_turn] * (_M - 1))
        self.mu = np.full(_M, 1.0 / _M)
        vz = None if velocity is None else np.array([velocity[2]])
        self._z.reset(t, np.array([position[2]]), vz)
        self.t = t

    # ------------------------------------------------------------------ motion of one mode

    def _move(self, mode: int, x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """x after dt in this mode and the Jacobian of that motion. A relaxing turn rate turns
        the velocity by its integral; the path is the coordinated turn at that mean rate
        (exact in the heading, second order in the position: a pose step is 10 ms)."""
        turning = mode != _STRAIGHT
        w = x[4] if turning else 0.0
        # mean turn rate over dt, per unit w (scalar: this runs per mode at every pose)
        mean = float(_relaxed(self.turn_tau[mode], dt)) / dt if dt > 0 else 1.0
        a = _turn_matrix(w * mean, dt)
        out = np.zeros(5)
        out[0:4] = a @ x[0:4]
        jac = np.zeros((5, 5))
        jac[0:4, 0:4] = a
        if turning:
            keep = math.exp(-dt / self.turn_tau[mode])
            out[4] = w * keep
            jac[4, 4] = keep
            h = 1e-6
            wp, wm = (w + h) * mean, (w - h) * mean
            jac[0:4, 4] = (_turn_matrix(wp, dt) - _turn_matrix(wm, dt)) @ x[0:4] / (2 * h)
        return out, jac

    def _noise(self, mode: int, dt: float) -> np.ndarray:
        q = np.zeros((5, 5))
        q[0:4, 0:4] = _accel_q(dt, self.accel_noise[mode])
        q[4, 4] = self.turn_noise[mode] * dt if mode != _STRAIGHT else _W_REST_STD**2
        return q

    # ------------------------------------------------------------------ filter

    def predict(self, t: float) -> None:
        """Mix the modes for the time since the last update and move each to t."""
        dt = max(0.0, t - self.t) if self.t is not None else 0.0
        switch = 1.0 - math.exp(-self.switch_rate * dt)  # to any other mode
        trans = np.full((_M, _M), switch / (_M - 1))  # [from, to]
        np.fill_diagonal(trans, 1.0 - switch)
        prior = trans.T @ self.mu  # probability of each mode after the switch
        weights = trans * self.mu[:, None] / np.maximum(prior[None, :], 1e-300)  # [from, to]
        # the mixed start of each mode: mean and covariance over the modes it came from
        x0 = weights.T @ self.x  # [to]
        d = self.x[None, :, :] - x0[:, None, :]  # [to, from]
        p0 = np.einsum("ij,ikl->jkl", weights, self.p) + np.einsum("ij,jik,jil->jkl", weights, d, d)
        # straight has no turn: its rate is 0, known
        x0[_STRAIGHT, 4], p0[_STRAIGHT, 4, :], p0[_STRAIGHT, :, 4] = 0.0, 0.0, 0.0
        p0[_STRAIGHT, 4, 4] = _W_REST_STD**2
        xs, ps = np.zeros((_M, 5)), np.zeros((_M, 5, 5))
        for j in _MODES:
            xj, jac = self._move(j, x0[j], dt)
            xs[j], ps[j] = xj, jac @ p0[j] @ jac.T + self._noise(j, dt)
            # a turn rate the deck does not show (at rest it is not observable) stays bounded
            ps[j][4, 4] = min(ps[j][4, 4], _W_INIT_STD**2)
        self.x, self.p, self.mu = xs, ps, prior
        self._z.predict(t)
        self.t = t

    def update(self, z: np.ndarray) -> Innovation:
        """Fuse a position measurement taken at self.t (predict to its time first)."""
        z = np.asarray(z, dtype=float)
        combined = self._combined_xy()
        r = z[0:2] - self.x[:, 0:2]  # every mode at once (a 2x2 inverse in closed form)
        s = self.p[:, 0:2, 0:2] + self.meas_var * np.eye(2)
        det = s[:, 0, 0] * s[:, 1, 1] - s[:, 0, 1] * s[:, 1, 0]
        s_inv = np.stack([s[:, 1, 1], -s[:, 0, 1], -s[:, 1, 0], s[:, 0, 0]], axis=1)
        s_inv = s_inv.reshape(-1, 2, 2) / det[:, None, None]
        k = self.p[:, :, 0:2] @ s_inv
        self.x = self.x + np.einsum("mij,mj->mi", k, r)
        i_kh = np.eye(5) - k @ _H
        kt = k.transpose(0, 2, 1)
        self.p = i_kh @ self.p @ i_kh.transpose(0, 2, 1) + self.meas_var * k @ kt
        log_like = -0.5 * np.einsum("mi,mij,mj->m", r, s_inv, r) - 0.5 * np.log(det)
        post = np.log(np.maximum(self.mu, 1e-300)) + log_like
        post = np.exp(post - post.max())
        self.mu = np.clip(post / post.sum(), 1e-6, 1.0)
        self.mu /= self.mu.sum()
        inn_z = self._z.update(z[2:3])
        residual = np.array([*(z[0:2] - combined), inn_z.residual[0]])
        return Innovation(residual=residual, nis=float(residual @ residual / self.meas_var))

    def _combined_xy(self) -> np.ndarray:
        return self.mu @ self.x[:, 0:2]

    # ------------------------------------------------------------------ predictions

    def predicted(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and velocity (3,) at time t (forward only), the filter unchanged."""
        t0 = self.t if self.t is not None else 0.0
        pos, vel = self._moved(np.array([max(0.0, t - t0)]))
        zc = self._z.predicted(t)
        return np.array([*pos[0], zc[0, 0]]), np.array([*vel[0], zc[1, 0]])

    def positions(self, times: np.ndarray) -> np.ndarray:
        """Position at each time: (len(times), 3), each mode's motion weighed by its probability."""
        t0 = self.t if self.t is not None else 0.0
        dt = np.maximum(np.asarray(times, dtype=float) - t0, 0.0)
        out = np.zeros((len(dt), 3))
        out[:, 0:2] = self._moved(dt)[0]
        z = self._z.x
        out[:, 2] = z[0, 0] + dt * z[1, 0]
        return out

    def _moved(self, dt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Horizontal position and velocity (len(dt), 2) each dt ahead, the modes' turns weighed
        by their probabilities (all modes and times at once)."""
        x, y, vx, vy, w = (self.x[:, k, None] for k in range(5))  # (modes, 1)
        w = np.where(np.arange(_M)[:, None] == _STRAIGHT, 0.0, w)
        small = np.abs(w) < _W_SMALL
        w_safe = np.where(small, 1.0, w)
        wt = w * dt[None, :]
        s_w = np.where(small, dt, np.sin(wt) / w_safe)  # sin(wT)/w, (1 - cos(wT))/w
        c_w = np.where(small, 0.5 * w * dt * dt, (1.0 - np.cos(wt)) / w_safe)
        px, py = x + s_w * vx - c_w * vy, y + c_w * vx + s_w * vy
        heading = wt.copy()
        for m in _MODES:  # a relaxing turn: the heading is w's integral, the path its quadrature
            if math.isfinite(self.turn_tau[m]) and len(dt):
                heading[m] = w[m] * _relaxed(self.turn_tau[m], dt)
                px[m], py[m] = _relaxing_path(self.x[m, 0:4], float(w[m, 0]), self.turn_tau[m], dt)
        c, s = np.cos(heading), np.sin(heading)
        mu = self.mu[:, None]
        pos = np.stack([(mu * px).sum(0), (mu * py).sum(0)], 1)
        vel = np.stack([(mu * (c * vx - s * vy)).sum(0), (mu * (s * vx + c * vy)).sum(0)], 1)
        return pos, vel

    def position_std(self, dt: float) -> float:
        """Horizontal position standard deviation dt ahead (modes' covariance and spread)."""
        moved = []
        cov = np.zeros((2, 2))
        for j in _MODES:
            xj, jac = self._move(j, self.x[j], max(0.0, dt))
            pj = jac @ self.p[j] @ jac.T + self._noise(j, max(0.0, dt))
            moved.append(xj[0:2])
            cov += self.mu[j] * pj[0:2, 0:2]
        mean = self.mu @ np.array(moved)
        for j in _MODES:
            d = moved[j] - mean
            cov += self.mu[j] * np.outer(d, d)
        return float(math.sqrt(max(0.0, np.trace(cov))))


def _relaxed(tau: float, dt: Any) -> Any:
    """The integral over [0, dt] of a turn rate relaxing as exp(-t / tau), per unit rate
    (dt a float or an array, the answer the same)."""
    if not math.isfinite(tau):
        return dt
    return tau * -np.expm1(np.divide(-dt, tau))


_PATH_STEPS = 32  # trapezoid steps over the horizon: sub-millimetre on a 1 s, 2.5 m/s turn


def _relaxing_path(
    s: np.ndarray, w: float, tau: float, dt: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Positions x, y at each dt of [x, y, vx, vy] turning at w relaxing with tau."""
    grid = np.linspace(0.0, max(float(np.max(dt)), 1e-9), _PATH_STEPS + 1)
    heading = w * _relaxed(tau, grid)
    c, sn = np.cos(heading), np.sin(heading)
    vx, vy = c * s[2] - sn * s[3], sn * s[2] + c * s[3]
    h = grid[1] - grid[0]
    px = s[0] + np.concatenate(([0.0], np.cumsum(0.5 * h * (vx[1:] + vx[:-1]))))
    py = s[1] + np.concatenate(([0.0], np.cumsum(0.5 * h * (vy[1:] + vy[:-1]))))
    return np.interp(dt, grid, px), np.interp(dt, grid, py)
