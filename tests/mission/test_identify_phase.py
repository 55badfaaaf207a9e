"""The IDENTIFY phase: entered from HOLD only, back to HOLD when the doublets end or the
vehicle strays, and every failure edge of a flying phase; the doublets themselves."""

from __future__ import annotations

import numpy as np
import pytest

from landerd.config import MissionConfig, VehicleConfig
from landerd.mission.excitation import excitation, schedule
from landerd.mission.machine import Mission, MissionInput, Phase
from landerd.types import Command

C = MissionConfig()
V = VehicleConfig()
HOLD = (0.0, 0.0, C.hold_altitude)


def inp(t: float, p=HOLD, *, pose_age: float = 0.01, tilt: float = 0.0, fails: int = 0):
    x = np.zeros(12)
    x[0:3] = p
    x[6] = tilt
    return MissionInput(t=t, drone=x, pose_age=pose_age, solver_failures=fails)


def holding() -> Mission:
    m = Mission(C, V)
    assert m.command(Command.ARM, inp(0.0, (0.0, 0.0, 0.08)))[0]
    m.update(inp(1.0))
    assert m.phase is Phase.HOLD
    m.drain()
    return m


def identifying() -> Mission:
    m = holding()
    ok, reason = m.command(Command.IDENTIFY, inp(2.0))
    assert ok, reason
    assert m.phase is Phase.IDENTIFY
    return m


def test_identify_only_from_hold_and_near_the_hold_point() -> None:
    m = Mission(C, V)
    ok, reason = m.command(Command.IDENTIFY, inp(0.0, (0.0, 0.0, 0.08)))
    assert not ok and "only from HOLD" in reason and m.phase is Phase.IDLE
    m = holding()
    off = (0.6 * C.identify_max_offset, 0.0, C.hold_altitude)
    ok, reason = m.command(Command.IDENTIFY, inp(2.0, off))
    assert not ok and "settle first" in reason and m.phase is Phase.HOLD
    ok, _ = m.command(Command.IDENTIFY, inp(2.0, pose_age=1.0))
    assert not ok and m.phase is Phase.HOLD


def test_identify_returns_to_hold_when_the_doublets_end() -> None:
    m = identifying()
    duration = schedule(C)[1]
    m.update(inp(2.0 + duration - 0.05))
    assert m.phase is Phase.IDENTIFY
    m.update(inp(2.0 + duration))
    assert m.phase is Phase.HOLD and m.phase_reason == "excitation complete"
    assert np.allclose(m.hold_point, HOLD)


@pytest.mark.parametrize(
    ("where", "tilt", "words"),
    [
        ((C.identify_max_offset + 0.05, 0.0, C.hold_altitude), 0.0, "off the hold point"),
        (HOLD, C.identify_max_tilt + 0.05, "tilted"),
    ],
)
def test_straying_stops_the_excitation(where, tilt, words) -> None:
    m = identifying()
    m.update(inp(3.0, where, tilt=tilt))
    assert m.phase is Phase.HOLD and words in m.phase_reason


def test_failure_edges_apply_in_identify() -> None:
    m = identifying()
    m.update(inp(3.0, pose_age=C.pose_failsafe_age + 0.1))
    assert m.phase is Phase.FAILSAFE
    m = identifying()
    m.update(inp(3.0, fails=C.solver_failures_abort))
    assert m.phase is Phase.ABORT and np.allclose(m.hold_point, HOLD)  # back to the same hold
    m = identifying()
    ok, _ = m.command(Command.ABORT, inp(3.0))
    assert ok and m.phase is Phase.ABORT
    m.update(inp(3.1))
    assert m.phase is Phase.HOLD


def test_doublets_turn_back_to_where_they_started() -> None:
    doublets, duration = schedule(C)
    assert {d.axis for d in doublets} == {0, 1, 2, 3}
    h = 0.001
    t = np.arange(0.0, duration, h)
    rates = np.array([excitation(C, s)[0] for s in t])
    thrust = np.array([excitation(C, s)[1] for s in t])
    # each axis: the integral of the command (the angle it asks for) returns to zero
    assert np.allclose(rates.sum(axis=0) * h, 0.0, atol=5 * h)
    assert abs(thrust.sum() * h) < 5 * h * C.identify_thrust_step
    assert np.max(np.abs(rates[:, 0:2])) == C.identify_rate_step
    assert np.max(np.abs(rates[:, 2])) == C.identify_yaw_step
    # one axis at a time, nothing before the settle or after the end
    assert np.all(np.count_nonzero(np.column_stack([rates, thrust]), axis=1) <= 1)
    assert not np.any(rates[t < doublets[0].start])
    assert excitation(C, duration + 0.1) == (pytest.approx(np.zeros(3)), 0.0)
