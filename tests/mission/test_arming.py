"""Ready to arm: a refused `arm` while the pre-arm checks fail, ARM retried while ArduPilot's
refusal passes by itself (within the bounded time), and a final refusal in ArduPilot's words."""

from __future__ import annotations

import numpy as np

from landerd.config import MissionConfig, VehicleConfig
from landerd.mission.arming import passing_refusal
from landerd.mission.machine import Mission, MissionInput, Phase
from landerd.types import Action, Command, Telemetry

C = MissionConfig()
V = VehicleConfig()
GROUND = (0.0, 0.0, 0.08)


def inp(t: float, tel: Telemetry | None = None) -> MissionInput:
    x = np.zeros(12)
    x[0:3] = GROUND
    return MissionInput(t=t, drone=x, pose_age=0.01, telemetry=tel)


def test_arm_is_refused_with_the_autopilots_reason_while_pre_arm_fails() -> None:
    m = Mission(C, V)
    tel = Telemetry(0.0, prearm_ok=False, prearm_reason="PreArm: Gyros inconsistent")
    ok, reason = m.command(Command.ARM, inp(0.0, tel))
    assert (ok, reason) == (False, "autopilot not ready to arm: PreArm: Gyros inconsistent")
    assert m.phase is Phase.IDLE and m.drain()[1] == []
    ok, reason = m.command(Command.ARM, inp(0.1, Telemetry(0.1, prearm_ok=False)))
    assert reason == "autopilot not ready to arm: pre-arm checks failing"
    # healthy, or an autopilot that does not report the bit at all: arm is tried
    assert m.command(Command.ARM, inp(0.2, Telemetry(0.2, prearm_ok=None)))[0]


def test_a_passing_refusal_is_asked_again_until_the_retry_time_then_ends_takeoff() -> None:
    m = Mission(C, V)
    assert m.command(Command.ARM, inp(0.0, Telemetry(0.0, prearm_ok=True)))[0]
    assert m.drain()[1] == [Action.SET_MODE_GUIDED, Action.ARM]
    t, attempts = 0.0, 1
    texts = ("Arm: Accels inconsistent",)
    while m.phase is Phase.TAKEOFF:
        m.arm_result(t, False, texts, transient=True)
        # until the retry is due nothing is asked and the arm timeout does not fire
        for k in range(1, 20):
            m.update(inp(t + 0.1 * k, Telemetry(t, armed=False)))
            if m.phase is not Phase.TAKEOFF or Action.ARM in m.drain()[1]:
                break
        t += 0.1 * k
        attempts += m.phase is Phase.TAKEOFF
    assert t <= C.arm_retry_time + C.arm_retry_interval + 1e-9
    assert attempts == int(C.arm_retry_time / C.arm_retry_interval) + 1
    assert m.phase_reason == "arm refused: Arm: Accels inconsistent"


def test_a_final_refusal_ends_takeoff_at_once_in_the_autopilots_words() -> None:
    m = Mission(C, V)
    assert m.command(Command.ARM, inp(0.0))[0]
    m.drain()
    m.arm_result(0.05, False, ("Arm: Throttle too high",), transient=True)
    assert m.phase is Phase.IDLE
    assert m.phase_reason == "arm refused: Arm: Throttle too high"
    events, actions = m.drain()
    assert actions == []
    assert events[-1].data["reason"] == "arm refused: Arm: Throttle too high"


def test_an_accepted_arm_keeps_takeoff_and_the_timeout_counts_from_the_last_attempt() -> None:
    m = Mission(C, V)
    assert m.command(Command.ARM, inp(0.0))[0]
    m.arm_result(0.01, True, (), transient=True)
    m.update(inp(C.arm_timeout - 0.1, Telemetry(0.0, armed=False)))
    assert m.phase is Phase.TAKEOFF
    m.update(inp(C.arm_timeout + 0.1, Telemetry(0.0, armed=False)))
    assert m.phase is Phase.IDLE


def test_which_refusals_pass() -> None:
    assert passing_refusal(True, ["Arm: Accels inconsistent"])
    assert passing_refusal(True, ["Arm: Gyros inconsistent", "Arm: AHRS: waiting for home"])
    assert passing_refusal(True, ["Arm: Need Position Estimate", "Arm: EKF attitude is bad"])
    assert passing_refusal(True, [])  # FAILED without a text: worth another try
    assert not passing_refusal(True, ["Arm: Accels inconsistent", "Arm: Throttle too high"])
    assert not passing_refusal(True, ["Arm: Hardware safety switch"])
    assert not passing_refusal(False, ["Arm: Accels inconsistent"])  # DENIED / local refusal
