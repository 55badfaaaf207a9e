"""The stop guard (controller/guard.py): a command flies only if the drone can still brake
clear of every pole after it."""

from __future__ import annotations

import dataclasses

import numpy as np

from landerd.config import Config
from landerd.controller.fallback import hover_command
from landerd.controller.guard import StopGuard
from landerd.controller.model import NP, P_THRUST_SCALE, LoopModel

CFG = Config()
VEHICLE, CONTROLLER, MISSION = CFG.vehicle, CFG.controller, CFG.mission
MARGIN = CONTROLLER.safety_margin  # the spec's: what the truth must keep
RATE = 10.0
POLE = np.array([0.0, 0.0, 0.2])
OBSTACLES = np.array([POLE, [0.0, 0.0, -1.0]])  # a second, unused row (the OCP's convention)
# the law that does not care about poles: a PD pull at 3 m/s toward a point beyond the pole
CHASE = dataclasses.replace(MISSION, fallback_speed_max=3.0, fallback_tilt_max=0.5)


def guard(delay: float = 0.0) -> StopGuard:
    return StopGuard(VEHICLE, dataclasses.replace(CONTROLLER, guard_delay=delay), MISSION, RATE)


def state(x: float, y: float, vx: float, vy: float) -> np.ndarray:
    s = np.zeros(12)
    s[0:6] = (x, y, 1.5, vx, vy, 0.0)
    return s


def clearance(s: np.ndarray) -> float:
    """The drone's centre from the pole's surface, less the spec's margin (< 0: inside it)."""
    return float(np.hypot(s[0] - POLE[0], s[1] - POLE[1]) - POLE[2] - MARGIN)


def check(g: StopGuard, s: np.ndarray, rates: np.ndarray, thrust: float):
    return g.check(s, rates, thrust, OBSTACLES, np.zeros(3), 1.0, 0.0, 0.0)


def fly(
    start: np.ndarray, target: np.ndarray, guarded: bool, seconds: float = 6.0, delay: float = 0.0
):
    """The chase law flown on the loop model at 10 Hz, through the guard or not: (lowest
    clearance, ticks the guard braked)."""
    model = LoopModel(VEHICLE, CONTROLLER.loop)
    p = np.zeros(NP)
    p[P_THRUST_SCALE] = 1.0
    g = guard(delay)
    s, lowest, braked = start.copy(), clearance(start), 0
    for _ in range(int(seconds * RATE)):
        rates, thrust = hover_command(s, target, 0.0, VEHICLE, CHASE)
        if guarded:
            brake = check(g, s, rates, thrust)
            if brake is not None:
                rates, thrust = brake
                braked += 1
        for _ in range(5):  # the plant at 50 Hz
            s = model.rk4(s, np.r_[thrust, rates], p, 0.02)
            lowest = min(lowest, clearance(s))
    return lowest, braked


def test_a_chase_at_a_pole_is_braked_short_of_the_margin() -> None:
    start, beyond = state(-4.0, 0.05, 0.0, 0.0), np.array([3.0, 0.0, 1.5])
    unguarded, _ = fly(start, beyond, guarded=False)
    assert unguarded < -0.3  # without the guard the chase goes through the pole
    lowest, braked = fly(start, beyond, guarded=True)
    assert braked > 0
    assert lowest >= 0.0  # the spec's margin holds
    # on the guard's own model nothing is missed: it keeps its whole buffer beyond the margin
    # (the buffer is for the loop the model misses; the guard must not spend it here)
    assert lowest >= CONTROLLER.guard_buffer - 0.01


def test_a_pass_that_keeps_clear_is_left_alone() -> None:
    # 1.5 m off the pole's axis at up to 3 m/s: braking at any point of it stays clear
    lowest, braked = fly(state(-4.0, 1.5, 0.0, 0.0), np.array([4.0, 1.5, 1.5]), guarded=True)
    assert braked == 0 and lowest > 0.5


def test_inside_the_radius_it_lets_the_drone_out_but_not_further_in() -> None:
    hover = VEHICLE.mass * 9.81
    g = guard()
    inside = 0.6  # from the axis: inside r + margin + buffer (0.6), outside the pole itself
    out = state(-inside + 0.05, 0.0, -0.5, 0.0)
    assert check(g, out, np.zeros(3), hover) is None
    g = guard()
    assert check(g, state(-inside + 0.05, 0.0, 0.5, 0.0), np.zeros(3), hover) is not None


def test_the_braking_holds_the_point_where_it_began() -> None:
    hover = VEHICLE.mass * 9.81
    g = guard()
    s = state(-1.2, 0.0, 2.5, 0.0)  # 2.5 m/s at a pole 1 m away: no command stops clear
    assert check(g, s, np.zeros(3), hover) is not None
    began = g.brake_point.copy()
    assert np.allclose(began, s[0:3])
    s2 = state(-1.1, 0.0, 2.0, 0.0)
    assert check(g, s2, np.zeros(3), hover) is not None
    assert np.allclose(g.brake_point, began)  # the same braking, not a new one each tick


def test_no_poles_or_no_horizon_means_no_check() -> None:
    hover = VEHICLE.mass * 9.81
    s = state(-1.2, 0.0, 2.5, 0.0)
    g = guard()
    assert g.check(s, np.zeros(3), hover, None, np.zeros(3), 1.0, 0.0, 0.0) is None
    off = StopGuard(VEHICLE, dataclasses.replace(CONTROLLER, guard_horizon=0.0), MISSION, RATE)
    assert check(off, s, np.zeros(3), hover) is None


def test_a_non_finite_estimate_is_not_braked_on() -> None:
    """No braking command from a NaN state (it would be NaN itself): the caller's own checks
    and the hover law's handle a broken estimate."""
    hover = VEHICLE.mass * 9.81
    s = state(-1.2, 0.0, 2.5, 0.0)
    assert check(guard(), s, np.zeros(3), hover) is not None  # the same state, finite: brakes
    s[4] = np.nan
    assert check(guard(), s, np.zeros(3), hover) is None
    bad_wind = guard().check(
        state(-1.2, 0.0, 2.5, 0.0), np.zeros(3), hover, OBSTACLES, np.full(3, np.inf), 1.0, 0, 0
    )
    assert bad_wind is None


def test_a_delay_brakes_earlier_by_about_the_distance_it_covers() -> None:
    """guard_delay holds the candidate that much longer in the rollout: at the chase's 3 m/s
    the braking starts earlier and the drone stops farther out, by a good part of 3 m/s x the
    delay (the braking from a faster state takes back some of it)."""
    start, beyond = state(-4.0, 0.05, 0.0, 0.0), np.array([3.0, 0.0, 1.5])
    delay = 0.15
    prompt, _ = fly(start, beyond, guarded=True)
    late, braked = fly(start, beyond, guarded=True, delay=delay)
    assert braked > 0
    assert late - prompt > 0.5 * CHASE.fallback_speed_max * delay
