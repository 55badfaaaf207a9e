"""The fits on synthetic flights with known constants: a broken fit fails these."""

from __future__ import annotations

import math

import numpy as np
import pytest

from landerd.identify.fit import fit_rate_axis, fit_thrust
from landerd.identify.series import FlightSeries
from landerd.types import GRAVITY

_EMPTY = np.zeros(0)


def _rate_flight(tau: float, accel: float, amplitude: float, seed: int = 3) -> FlightSeries:
    """10 Hz held rate commands (random steps), the loop model's response integrated finely
    (1 kHz Euler, not the fit's own integrator), sampled at 50 Hz with 2 mrad/s noise."""
    rng = np.random.default_rng(seed)
    cmd_t = np.arange(0.0, 30.0, 0.1)
    levels = rng.choice([-amplitude, 0.0, amplitude], size=(cmd_t.size // 5, 3))
    cmd = np.repeat(levels, 5, axis=0)[: cmd_t.size]  # each level held 0.5 s
    h = 0.001
    t = np.arange(0.0, 30.0, h)
    w = np.zeros(3)
    out = np.empty((t.size, 3))
    for i, ti in enumerate(t):
        out[i] = w
        c = cmd[min(int(ti / 0.1 + 1e-9), cmd_t.size - 1)]
        w = w + h * accel * np.tanh((c - w) / (tau * accel))
    every = 20  # 50 Hz
    meas_t = t[::every]
    meas = out[::every] + rng.normal(0.0, 0.002, size=(meas_t.size, 3))
    return FlightSeries(
        source="synthetic",
        cmd_t=cmd_t,
        cmd_rates=cmd,
        meas_t=meas_t,
        meas_rates=meas,
        thr_t=_EMPTY,
        throttle=_EMPTY,
        vz_t=_EMPTY,
        vz_up=_EMPTY,
        tilt_cos=_EMPTY,
        active=[(0.0, 30.0)],
        airborne=[(0.0, 30.0)],
        params={"ATC_ACCEL_R_MAX": 110000.0},
    )


def test_small_steps_give_tau_and_the_logged_acceleration_limit() -> None:
    series = _rate_flight(tau=0.06, accel=19.2, amplitude=0.3)
    fit = fit_rate_axis(series, 0, accel_default=50.0)
    assert fit is not None
    assert fit.tau == pytest.approx(0.06, rel=0.03)
    # not excited (0.6 rad/s over 0.06 s asks 10 rad/s^2): the log's ATC_ACCEL_R_MAX, not 50
    assert not fit.accel_fitted
    assert fit.accel_max == pytest.approx(math.radians(1100.0))
    assert fit.fit_share > 0.99


def test_large_steps_fit_the_acceleration_limit() -> None:
    series = _rate_flight(tau=0.25, accel=4.71, amplitude=1.0)
    series.params["ATC_ACCEL_Y_MAX"] = 20000.0  # 3.49 rad/s^2: the log's value is 26 % low
    fit = fit_rate_axis(series, 2, accel_default=10.0)
    assert fit is not None and fit.accel_fitted
    assert fit.tau == pytest.approx(0.25, rel=0.05)
    assert fit.accel_max == pytest.approx(4.71, rel=0.05)
    assert fit.rms < 0.01 < fit.rms_zero


def test_no_commanded_change_is_no_fit() -> None:
    series = _rate_flight(tau=0.06, accel=19.2, amplitude=0.3)
    series.cmd_rates[:] = 0.0
    assert fit_rate_axis(series, 0, accel_default=19.2) is None


def test_thrust_curve_gives_hover_and_exponent() -> None:
    rng = np.random.default_rng(5)
    hover, n = 0.39, 1.3
    thr_t = np.arange(0.0, 40.0, 0.1)
    levels = hover * (1.0 + rng.uniform(-0.2, 0.2, size=thr_t.size // 10))
    throttle = np.repeat(levels, 10)  # each level held 1 s
    h = 0.01
    t = np.arange(0.0, 40.0, h)
    u = throttle[np.minimum((t / 0.1 + 1e-9).astype(int), thr_t.size - 1)]
    acc = GRAVITY * (u / hover) ** n - GRAVITY
    vz = np.concatenate(([0.0], np.cumsum(acc[:-1]) * h))
    meas = slice(None, None, 4)  # 25 Hz
    series = FlightSeries(
        source="synthetic",
        cmd_t=_EMPTY,
        cmd_rates=np.zeros((0, 3)),
        meas_t=_EMPTY,
        meas_rates=np.zeros((0, 3)),
        thr_t=thr_t,
        throttle=throttle,
        vz_t=t[meas],
        vz_up=vz[meas] + rng.normal(0.0, 0.002, size=t[meas].size),
        tilt_cos=np.ones(t[meas].size),
        active=[(0.0, 40.0)],
        airborne=[(0.0, 40.0)],
    )
    fit = fit_thrust(series)
    assert fit is not None
    assert fit.hover_throttle == pytest.approx(hover, rel=0.02)
    # clean steps and 2 mm of noise: nothing but the noise between the fit and the truth
    assert fit.exponent == pytest.approx(n, rel=0.02)
    assert fit.rms < fit.rms_linear  # the curve explains what a line cannot
