"""The landing state machine.

    IDLE -arm-> TAKEOFF -> HOLD -land-> APPROACH -> TRACK -> DESCEND -> TOUCHDOWN -> LANDED
                          ^  |                          ^        |
                          |  |                          +--------+   (a drift: descent_retracks)
                          |  +-identify-> IDENTIFY -> HOLD       |   (done, or off the hold point)
                          +------------- ABORT <-----------------+   (and from APPROACH, TRACK)
    any flying phase -> FAILSAFE (own pose lost: ArduPilot's LAND mode) -> IDLE when disarmed

A plain synchronous object: :meth:`Mission.update` takes what the estimators say now and moves
the phase; :meth:`Mission.command` takes an operator command and accepts or refuses it. Every
transition is an :class:`Event` of kind ``"transition"`` with its reason, and every action the
vehicle must take (arm, mode change, force disarm) is queued for the caller; both are collected
with :meth:`Mission.drain`. Every threshold lives in :class:`MissionConfig`.

TRACK -> DESCEND (``commit``). ``dwell`` descends once the error to the deck has stayed within
``track_tolerance`` (6 cm) for ``track_dwell``. On the tuning campaign (seed 1414, circle /
random / moving, platform 0.5-2.5 m/s) 27 of 60 runs never left TRACK that way: at speed the
loop follows the deck with a steady error of 10-30 cm (rotor drag and the predictor's lag on a
turn) that no number of seconds brings under 6 cm, while on a pushed cart a deck the predictor
gets wrong by 20 cm a second ahead passed it by luck. ``predicted`` (the default) descends when
the error now plus the tracker's realised prediction error ``platform_check_ahead`` ahead
(:attr:`PlatformTracker.horizon_error`) is within ``commit_error`` for ``track_dwell``: onto a
deck whose motion is being predicted, not onto one that happens to be near. Touchdown still
needs ``touchdown_radius``, and a descent that drifts ``descent_abort_distance`` goes back to
TRACK (``descent_retracks`` times per land command, then it aborts). Tuned
on that campaign only (60 runs; the envelope campaign and the paper's four are the report
set): ca + dwell 31/60 landed; imm + dwell 33; imm + predicted (0.10 m, dwell 1 s) 23/40 vs
21/40; with ``track_lambdas`` 20 instead of 5, 25/40; commit_error 0.14, 43/60; and
track_dwell 0.5 s, 45/60 (FPE p95 8.8 cm, ca + dwell 10.0).
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from landerd.config import MissionConfig, VehicleConfig
from landerd.mission.arming import passing_refusal
from landerd.mission.excitation import schedule
from landerd.types import Action, Command, Event, Telemetry

# s before FORCE_DISARM is asked again: longer than ArduPilot's 1 Hz HEARTBEAT, which is where
# the disarm shows (asking every tick sent it 4-5 times to a real SITL)
_DISARM_AGAIN = 1.5


class Phase(enum.Enum):
    IDLE = "IDLE"
    TAKEOFF = "TAKEOFF"
    HOLD = "HOLD"
    IDENTIFY = "IDENTIFY"  # rate and thrust doublets around the hold point (landerd identify)
    APPROACH = "APPROACH"
    TRACK = "TRACK"
    DESCEND = "DESCEND"
    TOUCHDOWN = "TOUCHDOWN"
    LANDED = "LANDED"
    ABORT = "ABORT"
    FAILSAFE = "FAILSAFE"


# phases in which we fly the vehicle (send setpoints, watch the pose)
FLYING = frozenset(
    {
        Phase.TAKEOFF,
        Phase.HOLD,
        Phase.IDENTIFY,
        Phase.APPROACH,
        Phase.TRACK,
        Phase.DESCEND,
        Phase.ABORT,
    }
)
LANDING = frozenset({Phase.APPROACH, Phase.TRACK, Phase.DESCEND})


@dataclass(frozen=True)
class MissionInput:
    """What the mission may look at in one tick."""

    t: float
    drone: np.ndarray | None = None  # (12,) estimate at t
    pose_age: float = math.inf  # s since the last accepted own pose
    platform: np.ndarray | None = None  # (3,) deck-top centre now
    platform_velocity: np.ndarray | None = None
    platform_age: float = math.inf
    telemetry: Telemetry | None = None
    solver_failures: int = 0  # in a row
    # m, RMS horizontal error of the tracker's own deck predictions a horizon ahead (None:
    # none has come due yet)
    platform_prediction_error: float | None = None


class Mission:
    """Phase, hold point and the timers of the dwell and touchdown conditions."""

    def __init__(self, config: MissionConfig, vehicle: VehicleConfig) -> None:
        self.config = config
        self.vehicle = vehicle
        self.phase = Phase.IDLE
        self.phase_since = 0.0
        self.phase_reason = "start"  # why the newest transition happened
        self.hold_point = np.array([0.0, 0.0, config.hold_altitude])
        self.yaw_ref = 0.0
        self.last_platform: np.ndarray | None = None
        self.descent_start = (0.0, config.approach_height)  # (t, z) where the descent began
        self._dwell_since: float | None = None
        self._dwell_rel: deque[tuple[float, np.ndarray]] = deque()  # (t, relative velocity)
        # the tracker's realised prediction error, its worst since DESCEND began (inf: none)
        self._deck_worst_in_descent: float | None = None
        self._seen_armed = False
        self._seen_guided = False
        self._platform_seen_since: float | None = None
        self._reland_pending = False  # the last abort was for a lost platform
        self._relands_left = 0
        self._retracks_left = 0  # drifted descents that may still go back to TRACK
        self._disarm_asked_at = 0.0  # the newest FORCE_DISARM of this TOUCHDOWN
        self._arm_asked_at = 0.0  # the newest ARM attempt of this TAKEOFF
        self._arm_deadline = 0.0  # no ARM retry after this
        self._arm_retry_at: float | None = None
        self._events: list[Event] = []
        self._actions: list[Action] = []

    # ------------------------------------------------------------------ outbox

    def drain(self) -> tuple[list[Event], list[Action]]:
        events, actions = self._events, self._actions
        self._events, self._actions = [], []
        return events, actions

    # ---------------------------------------------------------------- commands

    def command(self, cmd: Command, inp: MissionInput) -> tuple[bool, str]:
        """Accept or refuse an operator command; an accepted one may move the phase."""
        ok, reason = self._command(cmd, inp)
        kind = "command" if ok else "command_refused"
        self._events.append(
            Event(inp.t, kind, f"{cmd.value}: {reason}", {"phase": self.phase.value})
        )
        return ok, reason

    def _command(self, cmd: Command, inp: MissionInput) -> tuple[bool, str]:
        c = self.config
        p = self.phase
        if cmd is Command.ARM:
            if p not in (Phase.IDLE, Phase.LANDED):
                return False, f"already {p.value}"
            if inp.drone is None or inp.pose_age > c.pose_coast_age:
                return False, "no fresh own pose"
            tel = inp.telemetry
            if tel is not None and tel.mode == "LAND" and tel.armed:
                return False, "the autopilot is landing the vehicle"
            if tel is not None and tel.prearm_ok is False and not tel.armed:
                return False, not_ready_reason(tel)
            x = inp.drone
            self.hold_point = np.array([x[0], x[1], c.ground_z + c.hold_altitude])
            if p is Phase.LANDED and self.last_platform is not None:
                self.hold_point[2] = max(
                    self.hold_point[2], self.last_platform[2] + c.approach_height
                )
            self.yaw_ref = float(x[8])
            self._seen_armed = False
            self._seen_guided = False
            self._actions += [Action.SET_MODE_GUIDED, Action.ARM]
            self._arm_asked_at = inp.t
            self._arm_deadline = inp.t + c.arm_retry_time
            self._arm_retry_at = None
            self._go(Phase.TAKEOFF, inp.t, "operator: arm and take off")
            return True, "taking off"
        if cmd is Command.LAND:
            if p in LANDING:
                return False, f"already landing ({p.value})"
            if p is not Phase.HOLD:
                return False, f"land only from HOLD, now {p.value}"
            if inp.platform is None or inp.platform_age > c.platform_lost_age:
                return False, "platform not seen"
            self._relands_left = c.reland_attempts
            self._retracks_left = c.descent_retracks
            self._go(Phase.APPROACH, inp.t, "operator: land")
            return True, "approaching the platform"
        if cmd is Command.IDENTIFY:
            if p is not Phase.HOLD:
                return False, f"identify only from HOLD, now {p.value}"
            x = inp.drone
            if x is None or inp.pose_age > c.pose_coast_age:
                return False, "no fresh own pose"
            off = float(np.linalg.norm(x[0:3] - self.hold_point))
            if off > 0.5 * c.identify_max_offset:
                return False, f"{off:.2f} m off the hold point: settle first"
            self._go(Phase.IDENTIFY, inp.t, "operator: identify")
            return True, f"rate and thrust steps for {schedule(c)[1]:.1f} s"
        if cmd is Command.ABORT:
            if p in (Phase.IDLE, Phase.LANDED):
                return False, "not flying"
            if p is Phase.FAILSAFE:
                return False, "the autopilot has the vehicle (failsafe)"
            if p is Phase.TOUCHDOWN:
                return False, "motors already cut"
            if p is Phase.ABORT:
                return False, "already aborting"
            if p is Phase.HOLD:
                return False, "already holding"
            self._abort(inp, "operator: abort")
            return True, "going around"
        return False, f"unknown command {cmd!r}"

    def adopt_airborne(self, inp: MissionInput) -> tuple[bool, str]:
        """The simulator's airborne start: a vehicle found flying, armed in a guided mode, is
        held where it is (HOLD at its pose), as if it had just taken off to there."""
        c = self.config
        if self.phase is not Phase.IDLE:
            return False, f"already {self.phase.value}"
        tel = inp.telemetry
        if tel is None or not tel.armed or tel.mode not in c.guided_modes:
            return False, "the vehicle is not flying in a guided mode"
        if inp.drone is None or inp.pose_age > c.pose_coast_age:
            return False, "no fresh own pose"
        x = inp.drone
        self.hold_point = np.array(x[0:3], dtype=float)
        self.yaw_ref = float(x[8])
        self._seen_armed = self._seen_guided = True
        self._go(Phase.HOLD, inp.t, "found flying: holding where it is")
        return True, "holding"

    def arm_result(self, t: float, ok: bool, texts: tuple[str, ...], transient: bool) -> None:
        """The autopilot's answer to our ARM: a passing refusal is asked again in
        ``arm_retry_interval`` (until ``arm_retry_time`` after the operator's ``arm``); any
        other refusal ends TAKEOFF with the autopilot's own words."""
        if ok or self.phase is not Phase.TAKEOFF or self._seen_armed:
            return
        c = self.config
        said = "; ".join(texts) if texts else "no reason given"
        retry_at = t + c.arm_retry_interval
        if passing_refusal(transient, texts) and retry_at <= self._arm_deadline:
            self._arm_retry_at = retry_at
            self._events.append(Event(t, "arm_retry", f"ARM refused ({said}): asking again"))
            return
        self._arm_retry_at = None
        self._go(Phase.IDLE, t, f"arm refused: {said}")

    # ------------------------------------------------------------------ update

    def update(self, inp: MissionInput) -> Phase:
        """Move the phase for what is observed now; returns the phase after."""
        c = self.config
        if inp.platform is not None and inp.platform_age <= c.platform_lost_age:
            self.last_platform = np.array(inp.platform, dtype=float)
            if self._platform_seen_since is None:
                self._platform_seen_since = inp.t
        else:
            self._platform_seen_since = None
        pred = inp.platform_prediction_error
        if self.phase is Phase.DESCEND:  # unknown once is unknown for the descent (inf)
            worst = self._deck_worst_in_descent or 0.0
            self._deck_worst_in_descent = math.inf if pred is None else max(worst, pred)
        tel = inp.telemetry
        p = self.phase
        if tel is not None and tel.armed:
            self._seen_armed = True
        if tel is not None and tel.mode in c.guided_modes:
            self._seen_guided = True

        if p is Phase.FAILSAFE:
            if tel is not None and self._seen_armed and not tel.armed:
                self._go(Phase.IDLE, inp.t, "autopilot landed and disarmed")
            return self.phase
        if p is Phase.TOUCHDOWN:
            if tel is not None and self._seen_armed and not tel.armed:
                self._go(Phase.LANDED, inp.t, "disarmed on the deck")
            elif (tel is None or not self._seen_armed) and (
                inp.t - self.phase_since >= c.touchdown_settle
            ):
                self._go(Phase.LANDED, inp.t, f"motors off for {c.touchdown_settle:.1f} s")
            elif tel is not None and tel.armed and inp.t - self._disarm_asked_at >= _DISARM_AGAIN:
                self._disarm_asked_at = inp.t  # not yet: ask again
                self._actions.append(Action.FORCE_DISARM)
            return self.phase
        if p not in FLYING:
            return self.phase

        # ---- failure edges first, most severe first
        if inp.pose_age > c.pose_failsafe_age:
            self._actions.append(Action.SET_MODE_LAND)
            self._go(Phase.FAILSAFE, inp.t, f"own pose lost for {inp.pose_age:.2f} s")
            return self.phase
        if tel is not None and self._seen_armed and not tel.armed:
            self._go(Phase.IDLE, inp.t, "disarmed by the autopilot")
            return self.phase
        if tel is not None and self._seen_guided and tel.mode not in (*c.guided_modes, "UNKNOWN"):
            self._go(Phase.IDLE, inp.t, f"autopilot switched to {tel.mode}: control handed over")
            return self.phase
        if p is Phase.TAKEOFF and not self._seen_armed:
            if self._arm_retry_at is not None and inp.t >= self._arm_retry_at:
                self._arm_retry_at = None
                self._arm_asked_at = inp.t
                self._actions.append(Action.ARM)
            elif (
                self._arm_retry_at is None
                and tel is not None
                and inp.t - self._arm_asked_at > c.arm_timeout
            ):
                self._go(Phase.IDLE, inp.t, f"arming not confirmed within {c.arm_timeout:.1f} s")
                return self.phase
        if p in LANDING and inp.pose_age > c.pose_abort_age:
            self._abort(inp, f"own pose lost for {inp.pose_age:.2f} s while landing")
            return self.phase
        # on the k-th failure only: the fallback then flies ABORT/HOLD without re-aborting
        if p is not Phase.ABORT and inp.solver_failures == c.solver_failures_abort:
            self._abort(inp, f"{inp.solver_failures} solver failures in a row")
            return self.phase
        if p in LANDING and (inp.platform is None or inp.platform_age > c.platform_lost_age):
            age = inp.platform_age
            self._abort(inp, f"platform lost ({age:.2f} s) during {p.value}")
            self._reland_pending = c.reland_attempts > 0
            return self.phase
        x = inp.drone
        if x is None or inp.pose_age > c.pose_coast_age:
            return self.phase  # coasting: no decision on a stale estimate

        # ---- the normal sequence
        if p is Phase.TAKEOFF:
            if abs(x[2] - self.hold_point[2]) < c.takeoff_tolerance:
                self._go(Phase.HOLD, inp.t, f"hold altitude {self.hold_point[2]:.2f} m reached")
        elif p is Phase.ABORT:
            if np.linalg.norm(x[0:3] - self.hold_point) < c.abort_tolerance:
                self._go(Phase.HOLD, inp.t, "go-around complete")
        elif p is Phase.IDENTIFY:
            self._identify(inp, x)
        elif p is Phase.HOLD and self._relands_left > 0 and self._reland_pending:
            seen = self._platform_seen_since
            if seen is not None and inp.t - seen >= c.reland_delay:
                self._relands_left -= 1
                self._reland_pending = False
                self._go(
                    Phase.APPROACH,
                    inp.t,
                    f"platform back for {c.reland_delay:.1f} s: landing again "
                    f"({self._relands_left} re-landings left)",
                )
        elif p in LANDING:
            self._landing(inp, x)
        return self.phase

    def _landing(self, inp: MissionInput, x: np.ndarray) -> None:
        c = self.config
        deck = inp.platform
        assert deck is not None
        err = float(np.linalg.norm(x[0:2] - deck[0:2]))
        vel = inp.platform_velocity if inp.platform_velocity is not None else np.zeros(3)
        feet = x[2] - self.vehicle.gear_height - deck[2]
        p = self.phase
        if p is Phase.APPROACH:
            dz = abs(x[2] - (deck[2] + c.approach_height))
            if err < c.approach_radius and dz < c.approach_height_tolerance:
                self._go(Phase.TRACK, inp.t, f"above the platform ({err:.2f} m)")
        elif p is Phase.TRACK:
            if err > c.track_lost_distance:
                self._go(Phase.APPROACH, inp.t, f"fell behind the platform ({err:.2f} m)")
                return
            if not self._commit_error(err, inp):
                self._dwell_since = None
                self._dwell_rel.clear()
                return
            if self._dwell_since is None:
                self._dwell_since = inp.t
            # the relative velocity of the dwell's last track_dwell s, not of one tick: each
            # tick's estimate carries the mocap noise (0.07 m/s RMS at 1.7 mm) and a static
            # deck held 5 cm off never saw 0.5 s of ticks under the tolerance in a row
            self._dwell_rel.append((inp.t, x[3:5] - vel[0:2]))
            while inp.t - self._dwell_rel[0][0] > c.track_dwell:
                self._dwell_rel.popleft()
            rel_speed = float(np.linalg.norm(np.mean([r for _, r in self._dwell_rel], axis=0)))
            if inp.t - self._dwell_since >= c.track_dwell and rel_speed < c.track_speed_tolerance:
                self.descent_start = (inp.t, float(x[2]))
                why = f"tracked within {err:.3f} m for {c.track_dwell:.1f} s"
                if c.commit == "predicted":
                    why += f", deck predicted within {inp.platform_prediction_error:.3f} m"
                self._go(Phase.DESCEND, inp.t, why)
        elif p is Phase.DESCEND:
            if err > c.descent_abort_distance:
                why = f"drifted {err:.2f} m off the platform in descent"
                if self._retracks_left > 0:
                    # the deck is still followed: tracking again costs a climb, a go-around a
                    # chase from where the deck was (a pushed cart at 2 m/s is 20 m away by then)
                    self._retracks_left -= 1
                    self._go(
                        Phase.TRACK, inp.t, f"{why}: tracking again ({self._retracks_left} left)"
                    )
                else:
                    self._abort(inp, why)
            elif (
                feet < c.touchdown_height
                and err < self.touchdown_radius(inp.t)
                and max(inp.pose_age, inp.platform_age) <= c.touchdown_max_age
            ):
                # fresh poses of both, not dead reckoning: a deck that stopped dead was taken
                # for one still moving while the gate rejected its poses (tune2.yaml run 295
                # with estimator.imu_drag: disarmed "4.7 cm off centre", 45 cm on truth, and
                # the drone fell off the deck's edge)
                self._actions.append(Action.FORCE_DISARM)
                self._disarm_asked_at = inp.t
                self._go(
                    Phase.TOUCHDOWN, inp.t, f"on the deck ({feet:.3f} m, {err:.3f} m off centre)"
                )

    def touchdown_radius(self, t: float) -> float:
        """How far off the deck's centre the motors may go off at t: ``touchdown_radius``;
        over a deck the tracker has known all through the descent (its realised prediction
        error over ``platform_check_ahead`` never beyond ``touchdown_radius_late``),
        ``touchdown_radius_late`` once the descent has lasted ``touchdown_patience``; over
        any other, ``touchdown_radius_erratic`` once it has lasted
        ``touchdown_patience_erratic``. Gusts keep a drone off a deck's centre for a while and
        then pass, so over a known deck waiting lands it close; a pushed cart the loop follows
        5-15 cm off does not pass: it timed out waiting for 5 cm (tuning set, random: 22/33
        landed at 3 / 5 cm, 30/33 at the former 5 / 10 cm, 31/33 at 3 / 5 / 10 cm by
        predictability). Known means known throughout: on the newest score alone a cart whose
        score dipped under the late radius waited for 5 cm, and tune2.yaml's carts landed 43 of
        53 (46 known throughout). Waiting 12 s over a known deck took tune2's static, line,
        circle and waypoint FPE p95 from 4.6-5.4 to 4.1-4.6 cm but timed out 5 of those runs
        in the strongest gusts: both patiences stay at 4 s."""
        c = self.config
        if self.phase is not Phase.DESCEND:
            return c.touchdown_radius
        lasted = t - self.phase_since
        worst = self._deck_worst_in_descent
        if worst is None or worst > c.touchdown_radius_late:
            erratic = lasted >= c.touchdown_patience_erratic
            return c.touchdown_radius_erratic if erratic else c.touchdown_radius
        return c.touchdown_radius_late if lasted >= c.touchdown_patience else c.touchdown_radius

    def _identify(self, inp: MissionInput, x: np.ndarray) -> None:
        """Back to HOLD when the doublets are done, or at once when the vehicle strays."""
        c = self.config
        off = float(np.linalg.norm(x[0:3] - self.hold_point))
        # the tilt as the autopilot has it (its own IMU, the freshest there is), else ours
        tel = inp.telemetry
        euler = tel.euler if tel is not None and tel.euler is not None else x[6:9]
        tilt = max(abs(float(euler[0])), abs(float(euler[1])))
        if off > c.identify_max_offset:
            self._go(Phase.HOLD, inp.t, f"excitation stopped: {off:.2f} m off the hold point")
        elif tilt > c.identify_max_tilt:
            self._go(Phase.HOLD, inp.t, f"excitation stopped: tilted {tilt:.2f} rad")
        elif inp.t - self.phase_since >= schedule(c)[1]:
            self._go(Phase.HOLD, inp.t, "excitation complete")

    def _commit_error(self, err: float, inp: MissionInput) -> bool:
        """Is the error small enough to descend on? ``dwell``: the error now within
        ``track_tolerance``. ``predicted``: the error now plus how far the deck has lately been
        from where it was predicted a horizon before, within ``commit_error``: the drone
        descends only onto a deck whose motion over the descent's horizon is known (a turn the
        predictor lags, a push that changes, are not), and a steady error of the loop at speed
        is taken for what it is rather than a fixed number of centimetres."""
        c = self.config
        if c.commit == "dwell":
            return err < c.track_tolerance
        pred = inp.platform_prediction_error
        return pred is not None and err + pred < c.commit_error

    def _abort(self, inp: MissionInput, reason: str) -> None:
        c = self.config
        if self.phase in (Phase.TAKEOFF, Phase.HOLD, Phase.IDENTIFY):
            # not landing yet: keep climbing to the hold above the take-off point (an abort on
            # the ground aimed at the platform flew there sideways at skid height)
            xy, z = self.hold_point[0:2], self.hold_point[2]
        elif self.last_platform is not None:
            xy = self.last_platform[0:2]
            z = max(c.ground_z + c.hold_altitude, self.last_platform[2] + c.approach_height)
        elif inp.drone is not None:
            xy, z = inp.drone[0:2], c.ground_z + c.hold_altitude
        else:
            xy, z = self.hold_point[0:2], self.hold_point[2]
        self.hold_point = np.array([xy[0], xy[1], z])
        self._reland_pending = False
        self._go(Phase.ABORT, inp.t, reason)

    def _go(self, phase: Phase, t: float, reason: str) -> None:
        old = self.phase
        self.phase = phase
        self.phase_since = t
        self.phase_reason = reason
        self._dwell_since = None
        self._dwell_rel.clear()
        self._deck_worst_in_descent = None
        self._events.append(
            Event(
                t,
                "transition",
                f"{old.value} -> {phase.value}: {reason}",
                {"from": old.value, "to": phase.value, "reason": reason},
            )
        )


def not_ready_reason(tel: Telemetry) -> str:
    """What the operator is told while the autopilot's pre-arm checks fail."""
    return f"autopilot not ready to arm: {tel.prearm_reason or 'pre-arm checks failing'}"
