"""Ready to arm, through the daemon as a real process: an autopilot whose pre-arm checks fail
for its first seconds, ARM refusals that pass and one that does not. The CLI is the real one."""

from __future__ import annotations

import itertools
import time

import pytest

from landerd.bench.daemon import loopback_daemon
from tests.landerd_cli import run_landerd

pytestmark = pytest.mark.slow

NOT_READY_FOR = 6.0  # s from when the daemon is ready; long enough to ask, short enough for CI
REASON = "autopilot not ready to arm: PreArm: Gyros inconsistent"
FAST_RETRY = {"mission.arm_retry_interval": 0.5, "mission.arm_retry_time": 4.0}


def arm_commands(ap, since: float = 0.0) -> list[float]:
    m = ap.mavlink
    return [
        t
        for t, cmd, p in ap.commands
        if t >= since and cmd == m.MAV_CMD_COMPONENT_ARM_DISARM and p[0] >= 0.5
    ]


def test_not_ready_is_said_and_refused_then_arm_wait_arms_once_ready(tmp_path) -> None:
    with loopback_daemon(tmp_path, prearm_ready_after=1e9) as (daemon, ap, _):
        ready_at = time.monotonic() + NOT_READY_FOR
        ap.prearm_ready_after = ready_at - ap._t0
        sock = str(daemon.socket)
        # the reason is ArduPilot's own, learned by asking (RUN_PREARM_CHECKS)
        status = daemon.wait_status(lambda s: (s.get("arm_blocker") or "").startswith(REASON), 15)
        assert status["ready_to_arm"] is False and status["arm_blocker"] == REASON
        text = run_landerd("status", "--socket", sock)
        assert text.returncode == 0 and REASON in text.stdout

        refused = run_landerd("arm", "--socket", sock)
        assert refused.returncode == 1
        assert REASON in refused.stderr
        assert arm_commands(ap) == []  # nothing was sent to the vehicle
        assert daemon.request("status")["phase"] == "IDLE"

        ticks_before = daemon.request("status")["loop"]["ticks"]
        t_wait = time.monotonic()
        waited = run_landerd("arm", "--socket", sock, "--wait", "30")
        assert waited.returncode == 0, waited.stderr
        assert "waiting: " + REASON in waited.stderr
        assert "armed" in waited.stdout
        sent = arm_commands(ap)
        assert len(sent) == 1  # one ARM, once the autopilot said ready
        assert sent[0] >= ready_at
        assert ap.armed
        status = daemon.request("status")
        assert status["ready_to_arm"] is True and status["phase"] == "TAKEOFF"
        # the loop ran on through the wait (a loop held up by the waiting would miss seconds of
        # ticks; the bounds leave room for a loaded CI machine's scheduling noise)
        elapsed = time.monotonic() - t_wait
        ticks = status["loop"]["ticks"] - ticks_before
        assert ticks >= 0.8 * elapsed * status["rate_hz"]
        assert status["loop"]["jitter_max"] < 0.5


def test_a_final_refusal_ends_takeoff_in_ardupilots_words(tmp_path) -> None:
    with loopback_daemon(tmp_path, prearm_ready_after=0.0, overrides=FAST_RETRY) as (daemon, ap, _):
        ap.arm_refusals = ["Arm: Throttle too high"]
        daemon.wait_status(lambda s: bool(s.get("ready_to_arm")), 10)
        out = run_landerd("arm", "--socket", str(daemon.socket))
        assert out.returncode == 1
        assert "arm refused: Arm: Throttle too high" in out.stderr
        assert len(arm_commands(ap)) == 1  # not a passing reason: not asked again
        status = daemon.request("status")
        assert status["phase"] == "IDLE"
        assert status["phase_reason"] == "arm refused: Arm: Throttle too high"


def test_a_passing_refusal_is_retried_and_an_autopilot_without_the_bit_can_arm(tmp_path) -> None:
    # prearm_ready_after=None: this peer sends no SYS_STATUS at all (the pre-arm bit unknown)
    with loopback_daemon(tmp_path, overrides=FAST_RETRY) as (daemon, ap, _):
        ap.arm_refusals = ["Arm: Accels inconsistent", "Arm: Gyros inconsistent"]
        status = daemon.request("status")
        assert status["ready_to_arm"] is True and status["link"]["prearm_ok"] is None
        out = run_landerd("arm", "--socket", str(daemon.socket))
        assert out.returncode == 0, out.stderr
        sent = arm_commands(ap)
        assert len(sent) == 3
        gaps = [b - a for a, b in itertools.pairwise(sent)]
        assert all(g >= FAST_RETRY["mission.arm_retry_interval"] - 0.05 for g in gaps)
        assert ap.armed and daemon.request("status")["phase"] == "TAKEOFF"
