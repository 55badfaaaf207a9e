"""Fits of the loop model's constants to a :class:`~landerd.identify.series.FlightSeries`.

Rate response, per axis: the loop model's ``w_dot = a tanh((w_cmd - w) / (tau a))`` simulated
from each window's first measured rate with the logged commands held between their times
(output error: the fit must predict the rate over the window from the commands alone, which is
what the NMPC asks of the model), least squares in tau, and in a when the data saturate the
acceleration (the commanded error reaches past the known a tau by half again: the log's
ATC_ACCEL_*_MAX, else the configured value); otherwise a is that known value and the report
says "not excited"; so it also does when the fitted a is one the data do not reach. (A gate on
the fitted a alone opened on every flight: a low a with a
small tau always fits an overshooting loop a little better, 7.5 rad/s^2 on a SITL whose
ATC_ACCEL_R_MAX is 19.2.)

Thrust: the specific thrust ``(dvz/dt + g) / (cos roll cos pitch)`` against the throttle applied,
in the air, fitted as ``g (throttle / hover)^n``: hover is MOT_THST_HOVER's meaning, n = 1 says
the thrust is linear in the throttle (ArduPilot's thrust-as-thrust linearisation holds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import savgol_filter

from landerd.identify.series import FlightSeries
from landerd.types import GRAVITY

AXES = ("roll", "pitch", "yaw")
ACCEL_PARAMS = ("ATC_ACCEL_R_MAX", "ATC_ACCEL_P_MAX", "ATC_ACCEL_Y_MAX")  # centideg/s^2
_WINDOW = 1.0  # s, output-error window
_SUBSTEP = 0.002  # s, simulation step inside a window
_MIN_SAMPLES = 5  # measurements for a window to count
_MIN_STEP = 0.05  # rad/s, command change within a window for it to say anything about tau


@dataclass(frozen=True)
class AxisFit:
    axis: str
    tau: float  # s
    accel_max: float  # rad/s^2
    accel_fitted: bool  # False: not excited, from the log's parameters or the config
    rms: float  # rad/s, residual of the fit
    rms_zero: float  # rad/s, residual of "the rate stays where it was" (the baseline)
    samples: int
    windows: int
    excitation: float  # rad/s, std of the command over the windows

    @property
    def fit_share(self) -> float:
        """1 - (rms / rms_zero)^2: how much of the rate change the model explains."""
        return 1.0 - (self.rms / self.rms_zero) ** 2 if self.rms_zero > 0 else math.nan


@dataclass(frozen=True)
class ThrustFit:
    hover_throttle: float
    exponent: float  # n in g (thr / hover)^n
    hover_linear: float  # hover throttle with n = 1 fixed
    rms: float  # m/s^2, residual of the specific thrust (the n fit)
    rms_linear: float
    samples: int


def _windows(series: FlightSeries) -> list[tuple[np.ndarray, np.ndarray]]:
    """(measurement indices) per window of the active intervals, and their command indices."""
    out = []
    for start, end in series.active:
        edges = np.arange(start, end, _WINDOW)
        for lo in edges:
            hi = min(lo + _WINDOW, end)
            idx = np.flatnonzero((series.meas_t >= lo) & (series.meas_t <= hi))
            if idx.size >= _MIN_SAMPLES:
                out.append((idx, np.array([lo, hi])))
    return out


def _simulate(
    t_meas: np.ndarray,
    w0: float,
    cmd_t: np.ndarray,
    cmd: np.ndarray,
    tau: float,
    accel: float,
) -> np.ndarray:
    """The loop model's rate at the times t_meas, from w0 at t_meas[0], commands held."""
    out = np.empty(t_meas.size)
    out[0] = w = w0
    t = t_meas[0]
    j = max(int(np.searchsorted(cmd_t, t, side="right")) - 1, 0)
    for i in range(1, t_meas.size):
        target = t_meas[i]
        while t < target - 1e-12:
            while j + 1 < cmd_t.size and cmd_t[j + 1] <= t + 1e-12:
                j += 1
            h = min(_SUBSTEP, target - t)
            if j + 1 < cmd_t.size:
                h = min(h, max(cmd_t[j + 1] - t, 1e-6))
            c = cmd[j]
            # the loop model's w_dot = a tanh((c - w) / (tau a)), exact over the substep for
            # the linear part (small errors), a h for a saturated one
            sat = accel * tau
            w += (1.0 - math.exp(-h / tau)) * sat * math.tanh((c - w) / sat)
            t += h
        out[i] = w
    return out


def fit_rate_axis(
    series: FlightSeries, axis: int, accel_default: float, tau_guess: float = 0.08
) -> AxisFit | None:
    """The rate response of one axis, or None when the log has no window to fit."""
    if series.cmd_t.size == 0:
        return None
    cmd_t, cmd = series.cmd_t, series.cmd_rates[:, axis]
    tm, wm = series.meas_t, series.meas_rates[:, axis]
    windows = []
    for idx, (lo, hi) in _windows(series):
        inside = cmd[max(int(np.searchsorted(cmd_t, lo)) - 1, 0) : np.searchsorted(cmd_t, hi)]
        if inside.size and np.ptp(inside) >= _MIN_STEP:  # hover windows only add noise
            windows.append((idx, (lo, hi)))
    if not windows:
        return None
    param = series.params.get(ACCEL_PARAMS[axis])
    accel_known = math.radians(param / 100.0) if param else accel_default

    def residuals(theta: np.ndarray, fit_accel: bool) -> np.ndarray:
        tau = float(theta[0])
        accel = float(theta[1]) if fit_accel else accel_known
        res = []
        for idx, _ in windows:
            sim = _simulate(tm[idx], wm[idx[0]], cmd_t, cmd, tau, accel)
            res.append(sim[1:] - wm[idx[1:]])
        return np.concatenate(res)

    first = least_squares(
        residuals, [tau_guess], bounds=([0.005], [2.0]), args=(False,), x_scale=[0.05]
    )
    tau = float(first.x[0])
    # excitation of the acceleration limit: the largest commanded error over a tau
    errs = []
    for idx, _ in windows:
        j = np.clip(np.searchsorted(cmd_t, tm[idx], side="right") - 1, 0, None)
        errs.append(np.abs(cmd[j] - wm[idx]))
    err_max = float(np.max(np.concatenate(errs)))
    fitted, accel, res = False, accel_known, first.fun
    if err_max / tau > 1.5 * accel_known:
        second = least_squares(
            residuals,
            [tau, accel_known],
            bounds=([0.005, 0.1], [2.0, 200.0]),
            args=(True,),
            x_scale=[0.05, 5.0],
        )
        tau2, accel2 = float(second.x[0]), float(second.x[1])
        # and the fitted limit must be one the data reach: a fit that leaves it far above
        # (66 rad/s^2 on a real SITL's yaw, whose response is not first order) found none
        if err_max / tau2 > 1.5 * accel2:
            tau, accel, fitted, res = tau2, accel2, True, second.fun
    base = np.concatenate([wm[idx[0]] - wm[idx[1:]] for idx, _ in windows])
    used = np.concatenate([idx for idx, _ in windows])
    j = np.clip(np.searchsorted(cmd_t, tm[used], side="right") - 1, 0, None)
    return AxisFit(
        axis=AXES[axis],
        tau=tau,
        accel_max=accel,
        accel_fitted=fitted,
        rms=float(np.sqrt(np.mean(res**2))),
        rms_zero=float(np.sqrt(np.mean(base**2))),
        samples=int(res.size),
        windows=len(windows),
        excitation=float(np.std(cmd[j])),
    )


def fit_thrust(series: FlightSeries) -> ThrustFit | None:
    """Hover throttle and thrust-curve exponent, or None without airborne samples."""
    t, vz = series.vz_t, series.vz_up
    if t.size < 20 or series.thr_t.size == 0:
        return None
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        return None
    # derivative of the climb rate on a uniform grid (Savitzky-Golay, ~0.3 s window)
    grid = np.arange(t[0], t[-1], dt)
    vg = np.interp(grid, t, vz)
    win = max(5, round(0.3 / dt) | 1)
    if grid.size <= win:
        return None
    acc = savgol_filter(vg, win, 2, deriv=1, delta=dt)
    tilt = np.interp(grid, t, series.tilt_cos)
    inside = np.zeros(grid.size, dtype=bool)
    for lo, hi in series.airborne:
        inside |= (grid >= lo + 0.5) & (grid <= hi - 0.5)
    j = np.searchsorted(series.thr_t, grid, side="right") - 1
    valid = inside & (j >= 0) & (tilt > 0.8)
    thr = series.throttle[np.clip(j, 0, None)]
    valid &= thr > 0.05
    if valid.sum() < 20:
        return None
    s = (acc[valid] + GRAVITY) / tilt[valid]
    # every grid point's throttle, for the filter's window (none yet or no number: 0)
    u = np.clip(np.nan_to_num(np.where(j >= 0, thr, 0.0)), 0.0, None)

    def curve(theta: np.ndarray) -> np.ndarray:
        # the model's climb acceleration through the same filter as the measured one (its
        # integral differentiated by the same Savitzky-Golay window): a throttle step is a step
        # in the true acceleration, which the derivative spreads over its window (compared
        # unfiltered, the exponent came out 7 % low on clean steps)
        a = GRAVITY * (u / theta[0]) ** theta[1] * tilt
        v = np.concatenate(([0.0], np.cumsum(0.5 * (a[1:] + a[:-1])) * dt))
        model = savgol_filter(v, win, 2, deriv=1, delta=dt)
        return model[valid] / tilt[valid] - s

    lin = least_squares(lambda th: curve(np.array([th[0], 1.0])), [0.4], bounds=([0.05], [0.95]))
    full = least_squares(curve, [float(lin.x[0]), 1.0], bounds=([0.05, 0.3], [0.95, 3.0]))
    return ThrustFit(
        hover_throttle=float(full.x[0]),
        exponent=float(full.x[1]),
        hover_linear=float(lin.x[0]),
        rms=float(np.sqrt(np.mean(full.fun**2))),
        rms_linear=float(np.sqrt(np.mean(lin.fun**2))),
        samples=int(valid.sum()),
    )
