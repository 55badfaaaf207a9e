"""The operator of ``landerd identify --fly``: a hover-and-steps flight through a running daemon.

Over the control socket, as a person at ``landerd arm`` would: arm (unless it already flies),
wait for HOLD, let it settle, ``identify`` (the daemon's IDENTIFY phase flies the doublets of
:mod:`landerd.mission.excitation` around the hold point and goes back to HOLD by itself, or at
once when the vehicle strays; every failure edge of the mission applies as in any phase), then
``land`` or stay in HOLD as asked. The flight file is the daemon's recorder's.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

Request = Callable[[str, float], dict[str, Any]]

_POLL = 0.2  # s between status requests
_SETTLE = 3.0  # s in HOLD before the steps (takeoff transients out of the way)
_ARM_TIMEOUT = 40.0  # s for `arm`'s answer (io.control.ARM_ANSWER_TIMEOUT)
_HOLD_TIMEOUT = 60.0  # s from arm to HOLD
_REFUSED_RETRY = 10.0  # s of asking `identify` again while it is refused in HOLD
_LAND_TIMEOUT = 90.0  # s from `land` to LANDED
_LAND_RETRIES = 2  # `land` again after a go-around


class FlyError(RuntimeError):
    """The flight could not be flown (refused, timed out, the daemon went away)."""


@dataclass(frozen=True)
class FlyOutcome:
    completed: bool  # the excitation ran to its end (not stopped early)
    reason: str  # why IDENTIFY ended, in the daemon's words
    final_phase: str
    mcap: str  # the daemon's flight file
    phases: list[tuple[str, float]]  # (phase, s since the start)
    landing: str = ""  # why `--then land` did not land ("" landed, or not asked)


class _Watch:
    def __init__(self, request: Request, say: Callable[[str], None]) -> None:
        self.request, self.say = request, say
        self.t0 = time.monotonic()
        self.phases: list[tuple[str, float]] = []
        self.status: dict[str, Any] = {}

    def poll(self) -> str:
        self.status = self.request("status", 5.0)
        phase = str(self.status.get("phase", "?"))
        if not self.phases or self.phases[-1][0] != phase:
            t = time.monotonic() - self.t0
            self.phases.append((phase, t))
            self.say(f"t={t:6.2f}s phase {phase} ({self.status.get('phase_reason', '')})")
        return phase

    def until(self, done: Callable[[str], bool], timeout: float, what: str) -> str:
        end = time.monotonic() + timeout
        while True:
            phase = self.poll()
            if done(phase):
                return phase
            if phase in ("FAILSAFE", "IDLE") and not done(phase):
                raise FlyError(f"{what}: the daemon went to {phase}: {self._reason()}")
            if time.monotonic() > end:
                raise FlyError(f"{what}: not within {timeout:.0f} s (phase {phase})")
            time.sleep(_POLL)

    def _reason(self) -> str:
        return str(self.status.get("phase_reason", ""))


def fly_identification(
    request: Request, then: str, say: Callable[[str], None] = lambda _s: None
) -> FlyOutcome:
    """Fly the steps through the daemon behind ``request``; ``then``: "hold" or "land"."""
    if then not in ("hold", "land"):
        raise ValueError(f"then: 'hold' or 'land', not {then!r}")
    watch = _Watch(request, say)
    phase = watch.poll()
    if phase in ("IDLE", "LANDED"):
        end = time.monotonic() + _REFUSED_RETRY
        while True:
            reply = request("arm", _ARM_TIMEOUT)
            if reply.get("ok"):
                break
            # a stale pose passes (a busy machine's VICON); any other refusal is the answer
            if time.monotonic() > end or "fresh own pose" not in str(reply.get("error", "")):
                raise FlyError(f"arm refused: {reply.get('error')}")
            time.sleep(1.0)
        say(f"arm: {reply.get('message')}")
    elif phase not in ("TAKEOFF", "HOLD"):
        raise FlyError(f"the daemon is in {phase}: identify flies from HOLD")
    watch.until(lambda p: p == "HOLD", _HOLD_TIMEOUT, "reaching HOLD")
    time.sleep(_SETTLE)
    end = time.monotonic() + _REFUSED_RETRY
    while True:
        reply = request("identify", 5.0)
        if reply.get("ok"):
            say(f"identify: {reply.get('message')}")
            break
        # refused while settling, for a stale pose, or in a go-around: passing, asked again
        phase = watch.poll()
        if phase == "ABORT" and time.monotonic() <= end:
            watch.until(lambda p: p == "HOLD", _HOLD_TIMEOUT, "the go-around")
            time.sleep(_SETTLE)
        elif time.monotonic() > end or phase != "HOLD":
            raise FlyError(f"identify refused: {reply.get('error')}")
        time.sleep(0.5)
    watch.until(lambda p: p == "IDENTIFY", 5.0, "starting IDENTIFY")
    final = watch.until(lambda p: p != "IDENTIFY", 120.0, "the steps")
    reason = str(watch.status.get("phase_reason", ""))
    completed = final == "HOLD" and reason == "excitation complete"
    landing = ""
    if then == "land" and final == "HOLD":
        try:
            final = _land(request, watch)
        except FlyError as exc:  # the steps are flown and recorded: a failed landing is said
            landing, final = str(exc), watch.poll()
    mcap = str((watch.status.get("recorder") or {}).get("path", ""))
    return FlyOutcome(completed, reason, final, mcap, watch.phases, landing)


def _land(request: Request, watch: _Watch) -> str:
    """`land`, and again after a go-around back in HOLD (as an operator would), until LANDED."""
    for _ in range(1 + _LAND_RETRIES):
        reply = request("land", 5.0)
        if not reply.get("ok"):
            raise FlyError(f"land refused: {reply.get('error')}")
        watch.until(lambda p: p != "HOLD", 5.0, "landing")
        phase = watch.until(lambda p: p in ("LANDED", "HOLD"), _LAND_TIMEOUT, "landing")
        if phase == "LANDED":
            return phase
        time.sleep(2.0)  # back in HOLD after an abort: a moment, then ask again
    raise FlyError(f"not landed after {1 + _LAND_RETRIES} attempts (now HOLD)")
