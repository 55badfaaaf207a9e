"""Every edge of the landing state machine, failure edges included, with its reason."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from landerd.config import ConfigError, MissionConfig, VehicleConfig, config_from_dict
from landerd.mission.machine import Mission, MissionInput, Phase
from landerd.types import Action, Command, Telemetry

C = MissionConfig()
V = VehicleConfig()
DECK = np.array([2.0, 1.0, 0.3])


def state(p, v=(0.0, 0.0, 0.0)) -> np.ndarray:
    x = np.zeros(12)
    x[0:3] = p
    x[3:6] = v
    return x


def inp(
    t,
    p,
    *,
    platform=DECK,
    pose_age=0.01,
    platform_age=0.01,
    tel=None,
    fails=0,
    v=(0, 0, 0),
    pred=0.01,
):
    # the deck's own motion predicted within ``pred`` (the descent commit and the late
    # touchdown radius look at it)
    return MissionInput(
        t=t,
        drone=None if p is None else state(p, v),
        pose_age=pose_age,
        platform=None if platform is None else np.asarray(platform, dtype=float),
        platform_velocity=np.zeros(3),
        platform_age=platform_age,
        telemetry=tel,
        solver_failures=fails,
        platform_prediction_error=pred,
    )


def transitions(m: Mission) -> list[tuple[str, str, str]]:
    events, _ = m.drain()
    return [
        (e.data["from"], e.data["to"], e.data["reason"]) for e in events if e.kind == "transition"
    ]


def mission_in(phase: Phase) -> Mission:
    """A mission brought to ``phase`` along the normal sequence."""
    m = Mission(C, V)
    assert m.command(Command.ARM, inp(0.0, (0.0, 0.0, 0.08)))[0]
    if phase is Phase.TAKEOFF:
        return m
    m.update(inp(1.0, (0.0, 0.0, C.hold_altitude)))
    if phase is Phase.HOLD:
        return m
    assert m.command(Command.LAND, inp(2.0, (0.0, 0.0, C.hold_altitude)))[0]
    above = DECK + np.array([0.0, 0.0, C.approach_height])
    if phase is Phase.APPROACH:
        return m
    m.update(inp(3.0, above))
    if phase is Phase.TRACK:
        return m
    m.update(inp(3.1, above))
    m.update(inp(3.11 + C.track_dwell, above))
    if phase is Phase.DESCEND:
        return m
    m.update(inp(6.0, DECK + np.array([0.0, 0.0, V.gear_height + 0.01])))
    assert m.phase is Phase.TOUCHDOWN
    return m


def test_normal_sequence_with_reasons_and_actions() -> None:
    m = Mission(C, V)
    ok, why = m.command(Command.ARM, inp(0.0, (0.0, 0.0, 0.08)))
    assert ok and why == "taking off" and m.phase is Phase.TAKEOFF
    events, actions = m.drain()
    assert actions == [Action.SET_MODE_GUIDED, Action.ARM]
    assert any(e.kind == "transition" and "arm" in e.message for e in events)
    assert np.allclose(m.hold_point, [0.0, 0.0, C.hold_altitude])

    m.update(inp(1.0, (0.0, 0.0, C.hold_altitude - 0.5)))
    assert m.phase is Phase.TAKEOFF
    m.update(inp(2.0, (0.0, 0.0, C.hold_altitude - 0.05)))
    assert transitions(m) == [("TAKEOFF", "HOLD", "hold altitude 1.50 m reached")]

    assert m.command(Command.LAND, inp(3.0, (0.0, 0.0, 1.5))) == (True, "approaching the platform")
    assert transitions(m) == [("HOLD", "APPROACH", "operator: land")]

    above = DECK + np.array([0.0, 0.0, C.approach_height])
    m.update(inp(4.0, above + np.array([0.5, 0.0, 0.0])))  # still too far
    assert m.phase is Phase.APPROACH
    m.update(inp(5.0, above + np.array([0.1, 0.0, 0.0])))
    assert transitions(m) == [("APPROACH", "TRACK", "above the platform (0.10 m)")]

    m.update(inp(5.1, above + np.array([0.02, 0.0, 0.0])))
    m.update(inp(5.1 + 0.5 * C.track_dwell, above + np.array([0.02, 0.0, 0.0])))
    assert m.phase is Phase.TRACK  # dwell not yet over
    m.update(inp(5.1 + C.track_dwell, above + np.array([0.02, 0.0, 0.0])))
    why = "tracked within 0.020 m for 0.5 s, deck predicted within 0.010 m"
    assert transitions(m) == [("TRACK", "DESCEND", why)]

    m.update(inp(8.0, DECK + np.array([0.02, 0.0, V.gear_height + 0.1])))
    assert m.phase is Phase.DESCEND
    m.update(inp(9.0, DECK + np.array([0.02, 0.0, V.gear_height + 0.01])))
    (edge,) = transitions(m)
    assert edge[:2] == ("DESCEND", "TOUCHDOWN") and "on the deck" in edge[2]
    on_deck = DECK + np.array([0.02, 0.0, V.gear_height])
    m.update(inp(9.1, on_deck, tel=Telemetry(9.1, armed=True)))
    assert m.drain()[1] == []  # once per need: the disarm shows in the next 1 Hz heartbeat
    m.update(inp(10.6, on_deck, tel=Telemetry(10.6, armed=True)))
    _, actions = m.drain()
    assert actions == [Action.FORCE_DISARM]  # asked again while the autopilot still says armed
    m.update(inp(10.7, on_deck, tel=Telemetry(10.7, armed=True)))
    assert m.drain()[1] == []
    m.update(inp(10.8, on_deck, tel=Telemetry(10.8, armed=False)))
    assert transitions(m) == [("TOUCHDOWN", "LANDED", "disarmed on the deck")]


def test_touchdown_requests_force_disarm_and_lands_without_telemetry() -> None:
    m = mission_in(Phase.DESCEND)
    m.drain()
    m.update(inp(6.0, DECK + np.array([0.0, 0.0, V.gear_height + 0.01])))
    _, actions = m.drain()
    assert actions == [Action.FORCE_DISARM]
    m.update(inp(6.0 + C.touchdown_settle, DECK + np.array([0.0, 0.0, V.gear_height])))
    assert transitions(m) == [("TOUCHDOWN", "LANDED", "motors off for 0.5 s")]
    ok, _ = m.command(Command.ARM, inp(20.0, DECK + np.array([0.0, 0.0, V.gear_height])))
    assert ok and m.phase is Phase.TAKEOFF  # LANDED -> TAKEOFF, off the deck
    assert m.hold_point[2] >= DECK[2] + C.approach_height


def _drift_in_descent(m: Mission, t: float) -> tuple[str, str, str]:
    """Commit from over the deck, then drift past descent_abort_distance: the edge taken."""
    above = DECK + np.array([0.0, 0.0, m.config.approach_height])
    for dt in (0.0, 0.1, 0.11 + m.config.track_dwell):
        m.update(inp(t + dt, above))
    assert m.phase is Phase.DESCEND
    m.drain()
    drifted = DECK + np.array([m.config.descent_abort_distance + 0.05, 0.0, 0.5])
    m.update(inp(t + 1.0, drifted))
    (edge,) = transitions(m)
    return edge


def test_no_touchdown_off_centre_and_a_drift_tracks_again_then_aborts() -> None:
    m = mission_in(Phase.DESCEND)
    m.drain()
    m.update(inp(6.0, DECK + np.array([C.touchdown_radius + 0.02, 0.0, V.gear_height + 0.01])))
    assert m.phase is Phase.DESCEND
    m.update(inp(6.1, DECK + np.array([C.descent_abort_distance + 0.05, 0.0, 0.5])))
    left = C.descent_retracks - 1
    assert transitions(m) == [
        (
            "DESCEND",
            "TRACK",
            f"drifted 0.30 m off the platform in descent: tracking again ({left} left)",
        )
    ]
    for k in range(C.descent_retracks - 1):
        edge = _drift_in_descent(m, 10.0 + 5.0 * k)
        assert edge[:2] == ("DESCEND", "TRACK") and edge[2].endswith(f"({left - 1 - k} left)")
    edge = _drift_in_descent(m, 30.0)
    assert edge == ("DESCEND", "ABORT", "drifted 0.30 m off the platform in descent")


def test_a_land_command_gives_the_descent_its_retracks_again() -> None:
    cfg = config_from_dict({"mission": {"descent_retracks": 1}}).mission
    m = Mission(cfg, V)
    assert m.command(Command.ARM, inp(0.0, (0.0, 0.0, 0.08)))[0]
    m.update(inp(1.0, (0.0, 0.0, cfg.hold_altitude)))
    for t0 in (2.0, 40.0):  # two landings, each with its own retrack
        hold = m.hold_point.copy()
        assert m.command(Command.LAND, inp(t0, hold))[0]
        m.update(inp(t0 + 0.5, DECK + np.array([0.0, 0.0, cfg.approach_height])))
        assert m.phase is Phase.TRACK
        assert _drift_in_descent(m, t0 + 1.0)[:2] == ("DESCEND", "TRACK")
        assert _drift_in_descent(m, t0 + 5.0)[:2] == ("DESCEND", "ABORT")
        m.update(inp(t0 + 9.0, m.hold_point))
        assert m.phase is Phase.HOLD


def test_no_retracks_aborts_the_first_drift() -> None:
    cfg = config_from_dict({"mission": {"descent_retracks": 0}}).mission
    m = Mission(cfg, V)
    assert m.command(Command.ARM, inp(0.0, (0.0, 0.0, 0.08)))[0]
    m.update(inp(1.0, (0.0, 0.0, cfg.hold_altitude)))
    assert m.command(Command.LAND, inp(2.0, (0.0, 0.0, cfg.hold_altitude)))[0]
    m.update(inp(2.5, DECK + np.array([0.0, 0.0, cfg.approach_height])))
    assert _drift_in_descent(m, 3.0) == (
        "DESCEND",
        "ABORT",
        "drifted 0.30 m off the platform in descent",
    )


def test_track_falls_back_to_approach() -> None:
    m = mission_in(Phase.TRACK)
    m.drain()
    m.update(inp(4.0, DECK + np.array([C.track_lost_distance + 0.1, 0.0, C.approach_height])))
    assert transitions(m) == [("TRACK", "APPROACH", "fell behind the platform (0.90 m)")]


@pytest.mark.parametrize("phase", [Phase.APPROACH, Phase.TRACK, Phase.DESCEND])
def test_platform_lost_while_landing_aborts_above_last_known_platform(phase: Phase) -> None:
    m = mission_in(phase)
    m.drain()
    age = C.platform_lost_age + 0.1
    m.update(inp(7.0, DECK + np.array([0.0, 0.0, 0.5]), platform_age=age))
    assert transitions(m) == [
        (phase.value, "ABORT", f"platform lost ({age:.2f} s) during {phase.value}")
    ]
    assert np.allclose(m.hold_point[:2], DECK[:2])
    assert m.hold_point[2] == pytest.approx(max(C.hold_altitude, DECK[2] + C.approach_height))
    # go-around: HOLD when the hold point is reached
    m.update(inp(8.0, m.hold_point + np.array([0.0, 0.0, 0.3]), platform=None))
    assert m.phase is Phase.ABORT
    m.update(inp(9.0, m.hold_point + np.array([0.05, 0.0, 0.0]), platform=None))
    assert transitions(m) == [("ABORT", "HOLD", "go-around complete")]


def test_pose_ladder_coast_then_abort_then_failsafe() -> None:
    m = mission_in(Phase.DESCEND)
    m.drain()
    # older than t1, younger than the abort age: coast, no decision
    m.update(inp(6.0, DECK + np.array([0.0, 0.0, V.gear_height]), pose_age=C.pose_coast_age + 0.05))
    assert m.phase is Phase.DESCEND and transitions(m) == []
    m.update(inp(6.5, DECK + np.array([0.0, 0.0, 0.5]), pose_age=C.pose_abort_age + 0.05))
    assert transitions(m) == [("DESCEND", "ABORT", "own pose lost for 0.55 s while landing")]
    m.update(inp(7.5, DECK + np.array([0.0, 0.0, 0.5]), pose_age=C.pose_failsafe_age + 0.1))
    events, actions = m.drain()
    assert actions == [Action.SET_MODE_LAND]
    assert [e.data["reason"] for e in events] == ["own pose lost for 1.60 s"]
    assert m.phase is Phase.FAILSAFE
    # the autopilot lands; while armed we wait, once disarmed: IDLE
    m.update(inp(9.0, None, pose_age=5.0, tel=Telemetry(9.0, armed=True, mode="LAND")))
    assert m.phase is Phase.FAILSAFE
    m.update(inp(12.0, None, pose_age=8.0, tel=Telemetry(12.0, armed=False, mode="LAND")))
    assert transitions(m) == [("FAILSAFE", "IDLE", "autopilot landed and disarmed")]


@pytest.mark.parametrize("phase", [Phase.TAKEOFF, Phase.HOLD, Phase.ABORT])
def test_failsafe_from_any_flying_phase(phase: Phase) -> None:
    m = mission_in(Phase.DESCEND if phase is Phase.ABORT else phase)
    if phase is Phase.ABORT:
        m.command(Command.ABORT, inp(6.0, (2.0, 1.0, 1.0)))
    m.drain()
    m.update(inp(10.0, (0.0, 0.0, 1.0), pose_age=C.pose_failsafe_age + 0.5))
    (edge,) = transitions(m)
    assert edge[:2] == (phase.value, "FAILSAFE")


def test_k_solver_failures_in_a_row_abort_once() -> None:
    m = mission_in(Phase.TRACK)
    m.drain()
    above = DECK + np.array([0.0, 0.0, C.approach_height])
    m.update(inp(4.0, above, fails=C.solver_failures_abort - 1))
    assert m.phase is Phase.TRACK
    m.update(inp(4.1, above, fails=C.solver_failures_abort))
    assert transitions(m) == [("TRACK", "ABORT", "3 solver failures in a row")]
    # still failing: the fallback reaches the hold point; no abort loop
    m.update(inp(5.0, m.hold_point, fails=C.solver_failures_abort + 5))
    assert transitions(m) == [("ABORT", "HOLD", "go-around complete")]
    m.update(inp(5.1, m.hold_point, fails=C.solver_failures_abort + 6))
    assert m.phase is Phase.HOLD


def test_solver_failures_on_the_ground_in_takeoff_abort_straight_up() -> None:
    m = mission_in(Phase.TAKEOFF)
    m.drain()
    takeoff_hold = m.hold_point.copy()
    m.update(inp(0.5, (0.0, 0.0, 0.08), fails=C.solver_failures_abort))
    assert transitions(m) == [("TAKEOFF", "ABORT", "3 solver failures in a row")]
    # not towards the platform at skid height: up to the hold above the take-off point
    np.testing.assert_allclose(m.hold_point, takeoff_hold)
    assert np.linalg.norm(m.hold_point[0:2] - DECK[0:2]) > 1.0


def test_operator_abort_and_refusals() -> None:
    m = Mission(C, V)
    assert m.command(Command.ABORT, inp(0.0, (0, 0, 0.08))) == (False, "not flying")
    assert m.command(Command.LAND, inp(0.0, (0, 0, 0.08))) == (
        False,
        "land only from HOLD, now IDLE",
    )
    assert m.command(Command.ARM, inp(0.0, None, pose_age=9.0)) == (False, "no fresh own pose")
    events, _ = m.drain()
    assert [e.kind for e in events] == ["command_refused"] * 3
    m = mission_in(Phase.HOLD)
    assert m.command(Command.ARM, inp(2.0, (0, 0, 1.5))) == (False, "already HOLD")
    assert m.command(Command.ABORT, inp(2.0, (0, 0, 1.5))) == (False, "already holding")
    assert m.command(Command.LAND, inp(2.0, (0, 0, 1.5), platform=None)) == (
        False,
        "platform not seen",
    )
    m = mission_in(Phase.TRACK)
    assert m.command(Command.LAND, inp(4.0, (0, 0, 1.5))) == (False, "already landing (TRACK)")
    m.drain()
    assert m.command(Command.ABORT, inp(4.0, DECK + np.array([0, 0, 1.0]))) == (
        True,
        "going around",
    )
    assert transitions(m) == [("TRACK", "ABORT", "operator: abort")]
    assert m.command(Command.ABORT, inp(4.1, DECK + np.array([0, 0, 1.0]))) == (
        False,
        "already aborting",
    )
    m = mission_in(Phase.TOUCHDOWN)
    assert m.command(Command.ABORT, inp(7.0, DECK)) == (False, "motors already cut")
    m = mission_in(Phase.DESCEND)
    m.update(inp(7.0, (0, 0, 1), pose_age=9.0))
    assert m.command(Command.ABORT, inp(7.1, (0, 0, 1))) == (
        False,
        "the autopilot has the vehicle (failsafe)",
    )


def test_arming_not_confirmed_and_disarmed_in_flight() -> None:
    m = mission_in(Phase.TAKEOFF)
    m.drain()
    m.update(inp(C.arm_timeout + 0.1, (0, 0, 0.08), tel=Telemetry(0.0, armed=False)))
    assert transitions(m) == [("TAKEOFF", "IDLE", "arming not confirmed within 5.0 s")]
    m = mission_in(Phase.HOLD)
    m.drain()
    m.update(inp(3.0, (0, 0, 1.5), tel=Telemetry(3.0, armed=True)))
    m.update(inp(3.1, (0, 0, 1.5), tel=Telemetry(3.1, armed=False)))
    assert transitions(m) == [("HOLD", "IDLE", "disarmed by the autopilot")]


def test_relands_by_itself_when_the_lost_platform_returns_a_bounded_number_of_times() -> None:
    m = mission_in(Phase.DESCEND)
    t = 7.0
    for attempt in range(C.reland_attempts + 1):
        m.drain()
        lost = C.platform_lost_age + 0.1
        m.update(inp(t, DECK + np.array([0.0, 0.0, 0.5]), platform_age=lost))
        assert m.phase is Phase.ABORT
        m.update(inp(t + 1.0, m.hold_point, platform=None))
        assert m.phase is Phase.HOLD
        m.update(inp(t + 2.0, m.hold_point))  # back, but not for long enough yet
        assert m.phase is Phase.HOLD
        m.update(inp(t + 2.0 + C.reland_delay, m.hold_point))
        edges = transitions(m)
        if attempt < C.reland_attempts:
            left = C.reland_attempts - attempt - 1
            assert edges[-1] == (
                "HOLD",
                "APPROACH",
                f"platform back for 1.0 s: landing again ({left} re-landings left)",
            )
            m.phase = Phase.DESCEND  # (the approach and track are tested above)
        else:
            assert m.phase is Phase.HOLD  # attempts used up: wait for the operator
        t += 10.0
    assert m.command(Command.LAND, inp(t, m.hold_point))[0]  # the operator resets the count


def test_no_reland_after_an_operator_abort() -> None:
    m = mission_in(Phase.DESCEND)
    m.command(Command.ABORT, inp(7.0, DECK + np.array([0.0, 0.0, 0.5])))
    m.update(inp(8.0, m.hold_point))
    assert m.phase is Phase.HOLD
    m.update(inp(8.0 + 2 * C.reland_delay, m.hold_point))
    assert m.phase is Phase.HOLD


def test_leaving_guided_hands_control_over() -> None:
    m = mission_in(Phase.TRACK)
    m.drain()
    above = DECK + np.array([0.0, 0.0, C.approach_height])
    m.update(inp(4.0, above, tel=Telemetry(4.0, armed=True, mode="STABILIZE")))
    assert m.phase is Phase.TRACK  # not yet seen in GUIDED (the mode change is pending)
    m.update(inp(4.1, above, tel=Telemetry(4.1, armed=True, mode="GUIDED")))
    m.update(inp(4.2, above, tel=Telemetry(4.2, armed=True, mode="LOITER")))
    assert transitions(m) == [
        ("TRACK", "IDLE", "autopilot switched to LOITER: control handed over")
    ]


def _low(off: float) -> np.ndarray:
    """Feet 1 cm over the deck, ``off`` m off its centre."""
    return DECK + np.array([off, 0.0, V.gear_height + 0.01])


def test_a_long_descent_settles_for_the_late_touchdown_radius() -> None:
    """Off centre by more than touchdown_radius but within touchdown_radius_late, on a deck
    predicted within that: no touchdown early in the descent, touchdown once it has lasted
    touchdown_patience; beyond touchdown_radius_late it waits however long it lasts."""
    known = 0.5 * C.touchdown_radius_late
    m = mission_in(Phase.DESCEND)
    start = m.phase_since
    m.drain()
    low = _low(0.5 * (C.touchdown_radius + C.touchdown_radius_late))
    m.update(inp(start + 0.5 * C.touchdown_patience, low, pred=known))
    assert m.phase is Phase.DESCEND
    assert m.touchdown_radius(start + 0.5 * C.touchdown_patience) == C.touchdown_radius
    m.update(inp(start + C.touchdown_patience + 0.1, low, pred=known))
    (edge,) = transitions(m)
    assert edge[:2] == ("DESCEND", "TOUCHDOWN")
    between = 0.5 * (C.touchdown_radius_late + C.touchdown_radius_erratic)
    m2 = mission_in(Phase.DESCEND)
    m2.drain()
    for k in range(1, 6):
        t = m2.phase_since + k * C.touchdown_patience + 0.1
        m2.update(inp(t, _low(between), pred=known))
        assert m2.phase is Phase.DESCEND and m2.touchdown_radius(t) == C.touchdown_radius_late
    assert mission_in(Phase.TRACK).touchdown_radius(1e9) == C.touchdown_radius


def test_an_erratic_deck_gets_the_erratic_touchdown_radius_once_late() -> None:
    """A deck the tracker predicts worse than touchdown_radius_late (a pushed cart): once the
    descent has lasted touchdown_patience_erratic, an offset between the late and the erratic radius
    lands (over a known deck it does not: the test above); past the erratic radius it waits;
    with no prediction yet the deck counts as erratic."""
    assert C.touchdown_radius < C.touchdown_radius_late < C.touchdown_radius_erratic
    erratic = 1.5 * C.touchdown_radius_late
    between = 0.5 * (C.touchdown_radius_late + C.touchdown_radius_erratic)
    low = _low(between)
    m = mission_in(Phase.DESCEND)
    m.drain()
    t = m.phase_since + 0.5 * C.touchdown_patience_erratic
    m.update(inp(t, low, pred=erratic))
    assert m.phase is Phase.DESCEND and m.touchdown_radius(t) == C.touchdown_radius
    m.update(inp(m.phase_since + C.touchdown_patience_erratic + 0.1, low, pred=erratic))
    (edge,) = transitions(m)
    assert edge[:2] == ("DESCEND", "TOUCHDOWN")
    m2 = mission_in(Phase.DESCEND)
    m2.drain()
    far = _low(C.touchdown_radius_erratic + 0.02)
    m2.update(inp(m2.phase_since + 2 * C.touchdown_patience_erratic, far, pred=erratic))
    assert m2.phase is Phase.DESCEND
    m3 = mission_in(Phase.DESCEND)
    m3.update(inp(m3.phase_since + C.touchdown_patience_erratic + 0.1, low, pred=None))
    assert m3.phase is Phase.TOUCHDOWN


def test_each_deck_waits_its_own_patience() -> None:
    """A known deck's late radius comes after touchdown_patience, an erratic deck's radius
    after touchdown_patience_erratic, each on its own clock."""
    c = dataclasses.replace(C, touchdown_patience=12.0, touchdown_patience_erratic=4.0)
    between = 0.5 * (c.touchdown_radius + c.touchdown_radius_late)
    for pred, wait in ((0.5 * c.touchdown_radius_late, 12.0), (2.0 * c.touchdown_radius_late, 4.0)):
        m = mission_in(Phase.DESCEND)
        m.config = c
        m.update(inp(m.phase_since + wait - 0.2, _low(between), pred=pred))
        assert m.phase is Phase.DESCEND, pred
        m.update(inp(m.phase_since + wait + 0.1, _low(between), pred=pred))
        assert m.phase is Phase.TOUCHDOWN, pred
    # known means known all through the descent: one score beyond the late radius and the
    # deck is erratic for the rest of it (the erratic radius, not the late one, after 4 s)
    m = mission_in(Phase.DESCEND)
    m.config = c
    known, erratic = 0.5 * c.touchdown_radius_late, 2.0 * c.touchdown_radius_late
    far = _low(0.5 * (c.touchdown_radius_late + c.touchdown_radius_erratic))
    m.update(inp(m.phase_since + 1.0, far, pred=erratic))
    m.update(inp(m.phase_since + 4.1, far, pred=known))
    assert m.phase is Phase.TOUCHDOWN


def test_the_commit_takes_the_dwells_mean_relative_velocity_not_each_ticks() -> None:
    """A static deck held 2 cm off with a velocity estimate whose noise is above
    track_speed_tolerance every other tick commits after the dwell; a drone drifting across
    the deck at 1.2 x the tolerance, the error still small, does not."""
    above = DECK + np.array([0.0, 0.0, C.approach_height])
    noisy = mission_in(Phase.TRACK)
    ticks = np.arange(3.05, 3.05 + C.track_dwell + 0.06, 0.05)
    for k, t in enumerate(ticks):
        jitter = 1.5 * C.track_speed_tolerance * (1 if k % 2 else -1)
        noisy.update(inp(t, above + np.array([0.02, 0.0, 0.0]), v=(jitter, 0.0, 0.0)))
    assert noisy.phase is Phase.DESCEND
    drifting = mission_in(Phase.TRACK)
    speed = 1.2 * C.track_speed_tolerance
    for t in ticks:
        x = -0.05 + speed * (t - ticks[0]) * 0.1  # the error stays under 5 cm
        drifting.update(inp(t, above + np.array([x, 0.0, 0.0]), v=(speed, 0.0, 0.0)))
    assert drifting.phase is Phase.TRACK


def test_the_touchdown_radii_must_widen_in_order() -> None:
    """touchdown_radius <= touchdown_radius_late <= touchdown_radius_erratic <= the abort
    distance: each out of order is one error naming its key."""
    for radii, key in (
        ({"touchdown_radius_late": 0.02}, "touchdown_radius_late"),
        ({"touchdown_radius_erratic": 0.04}, "touchdown_radius_erratic"),
        ({"touchdown_radius_erratic": 0.3}, "touchdown_radius_erratic"),
    ):
        with pytest.raises(ConfigError) as info:
            config_from_dict({"mission": radii})
        assert info.value.key == f"mission.{key}", (radii, info.value)
    assert config_from_dict({"mission": {"touchdown_radius_erratic": 0.2}})


@pytest.mark.parametrize("stale", ["platform_age", "pose_age"])
def test_no_touchdown_over_a_pose_that_is_not_fresh(stale: str) -> None:
    """At the deck and centred, but the deck's (or the drone's) newest accepted pose is older
    than touchdown_max_age: the motors stay on (the estimate is dead reckoning, and a deck that
    stopped dead is where the gate rejects its poses); a fresh pose lets them go off."""
    m = mission_in(Phase.DESCEND)
    m.drain()
    low = DECK + np.array([0.0, 0.0, V.gear_height + 0.01])
    m.update(inp(6.0, low, **{stale: C.touchdown_max_age + 0.05}))
    assert m.phase is Phase.DESCEND
    assert m.drain()[1] == []
    m.update(inp(6.1, low, **{stale: C.touchdown_max_age - 0.01}))
    assert m.phase is Phase.TOUCHDOWN
    assert m.drain()[1] == [Action.FORCE_DISARM]
