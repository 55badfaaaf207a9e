"""TRACK -> DESCEND on the predicted deck error (mission.commit: predicted) against the dwell."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from landerd.config import ConfigError, MissionConfig, VehicleConfig, config_from_dict
from landerd.mission.machine import Mission, MissionInput, Phase
from landerd.types import Command

V = VehicleConfig()
PREDICTED = MissionConfig(commit="predicted", commit_error=0.10)
DWELL = MissionConfig(commit="dwell")
DECK = np.array([2.0, 1.0, 0.3])


def _inp(t: float, p: np.ndarray, pred_err: float | None) -> MissionInput:
    x = np.zeros(12)
    x[0:3] = p
    return MissionInput(
        t=t,
        drone=x,
        pose_age=0.01,
        platform=DECK.copy(),
        platform_velocity=np.zeros(3),
        platform_age=0.01,
        platform_prediction_error=pred_err,
    )


def _tracking(c: MissionConfig) -> Mission:
    m = Mission(c, V)
    assert m.command(Command.ARM, _inp(0.0, np.array([0.0, 0.0, 0.08]), None))[0]
    m.update(_inp(1.0, np.array([0.0, 0.0, c.hold_altitude]), None))
    assert m.command(Command.LAND, _inp(2.0, np.array([0.0, 0.0, c.hold_altitude]), None))[0]
    m.update(_inp(3.0, DECK + np.array([0.0, 0.0, c.approach_height]), None))
    assert m.phase is Phase.TRACK
    return m


def _fly(m: Mission, t0: float, t1: float, offset: float, pred_err: float | None) -> None:
    above = DECK + np.array([offset, 0.0, m.config.approach_height])
    for t in np.arange(t0, t1, 0.05):
        m.update(_inp(float(t), above, pred_err))


def test_refuses_a_descent_onto_a_deck_it_mispredicts_though_right_above_it() -> None:
    # 0 error now, but the deck has been 0.3 m from its 1 s prediction (a push, a lagged turn)
    m = _tracking(PREDICTED)
    _fly(m, 3.05, 8.0, 0.0, 0.30)
    assert m.phase is Phase.TRACK
    # the dwell commit descends on the same inputs after track_dwell
    d = _tracking(DWELL)
    _fly(d, 3.05, 8.0, 0.0, 0.30)
    assert d.phase is Phase.DESCEND


def test_no_descent_before_the_deck_prediction_has_been_scored() -> None:
    m = _tracking(PREDICTED)
    _fly(m, 3.05, 8.0, 0.0, None)
    assert m.phase is Phase.TRACK


def test_descends_on_a_steady_error_the_fixed_tolerance_refuses() -> None:
    # 7 cm steady (the loop's lag at speed) + 2 cm deck prediction error < 10 cm
    m = _tracking(PREDICTED)
    _fly(m, 3.05, 3.05 + PREDICTED.track_dwell + 0.1, 0.07, 0.02)
    assert m.phase is Phase.DESCEND
    events, _ = m.drain()
    why = [e.message for e in events if e.kind == "transition"][-1]
    assert "deck predicted within 0.020 m" in why
    d = _tracking(DWELL)  # dwell: 7 cm > track_tolerance 6 cm, for ever
    _fly(d, 3.05, 8.0, 0.07, 0.02)
    assert d.phase is Phase.TRACK


def test_one_bad_prediction_restarts_the_dwell() -> None:
    m = _tracking(PREDICTED)
    _fly(m, 3.05, 3.05 + 0.8 * PREDICTED.track_dwell, 0.02, 0.02)
    t_bad = 3.05 + 0.8 * PREDICTED.track_dwell
    m.update(
        _inp(t_bad, DECK + np.array([0.02, 0.0, PREDICTED.approach_height]), 0.09)
    )  # 0.11 > 0.10
    _fly(m, t_bad + 0.05, t_bad + 0.9 * PREDICTED.track_dwell, 0.02, 0.02)
    assert m.phase is Phase.TRACK
    _fly(m, t_bad + 0.9 * PREDICTED.track_dwell, t_bad + 1.2 * PREDICTED.track_dwell, 0.02, 0.02)
    assert m.phase is Phase.DESCEND


def test_the_default_is_the_predicted_commit() -> None:
    assert MissionConfig().commit == "predicted"
    assert MissionConfig().commit_error < MissionConfig().descent_abort_distance


def test_commit_error_must_stay_below_the_descent_abort_distance() -> None:
    with pytest.raises(ConfigError) as info:
        config_from_dict({"mission": {"commit": "predicted", "commit_error": 0.25}})
    assert "commit_error" in str(info.value)
    with pytest.raises(ConfigError) as info:
        config_from_dict({"mission": {"commit": "instant"}})
    assert "commit" in str(info.value)
    assert dataclasses.replace(PREDICTED, commit_error=0.2).commit_error == 0.2
