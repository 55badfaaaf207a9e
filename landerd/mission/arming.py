"""Which ARM refusals pass by themselves, and what to tell the operator about them.

ArduPilot refuses ARM with MAV_RESULT_FAILED and "Arm: <reason>" STATUSTEXTs; the same checks
run every second for SYS_STATUS's pre-arm bit and are reported as "PreArm: <reason>". Some
reasons settle on their own after boot (IMU consistency needs 10 s of agreement per sensor
kind, the EKF needs its origin and fused poses): those are worth another ARM a little later.
Others (throttle high, a battery, a safety switch, a failsafe, a calibration) need a person.
"""

from __future__ import annotations

from collections.abc import Iterable

from landerd.types import ARMING_TEXT_PREFIXES

# Lower-case fragments of ArduPilot's reasons that settle without anyone doing anything
# (AP_Arming / AP_Arming_Copter / AP_NavEKF3 texts seen in the recordings and the source).
_PASSING = (
    "inconsistent",  # "Accels inconsistent", "Gyros inconsistent" (multi-IMU, 10 s each)
    "settling",  # "gyros still settling"
    "waiting for",  # "AHRS: waiting for home", "EKF3 waiting for GPS config data"
    "initialising",
    "initializing",
    "need alt estimate",
    "need position estimate",
    "ekf attitude is bad",
    "not started",  # "AHRS: EKF3 not started"
)


def reason_of(text: str) -> str:
    """ "Arm: Accels inconsistent" -> "Accels inconsistent"."""
    for prefix in ARMING_TEXT_PREFIXES:
        if text.startswith(prefix):
            return text[len(prefix) :].strip()
    return text.strip()


def passing_refusal(transient: bool, texts: Iterable[str]) -> bool:
    """Will this refusal pass if we ask again later?

    ``transient``: the autopilot answered FAILED / TEMPORARILY_REJECTED (not DENIED, not
    UNSUPPORTED, not a local refusal). A refusal without any reason text is given the benefit
    of the doubt (retried within the bounded time); one with a reason passes only if every
    reason is one that settles by itself.
    """
    if not transient:
        return False
    reasons = [reason_of(t).lower() for t in texts if t.strip()]
    return all(any(p in r for p in _PASSING) for r in reasons)
