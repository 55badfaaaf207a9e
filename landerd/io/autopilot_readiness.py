"""Readiness: the verdict on the ArduPilot parameters landerd needs before it may fly.

``landerd configure-autopilot`` (``autopilot_setup.py``) sets them; the link reads them after
every connect and refuses ARM and GUIDED while this verdict says no.
"""

from __future__ import annotations

from dataclasses import dataclass, field

GUID_OPTIONS_THRUST_AS_THRUST = 8  # bit 3
READINESS_PARAMS = ("MOT_THST_HOVER", "GUID_OPTIONS", "GUID_TIMEOUT", "ATC_ANGLE_BOOST")


@dataclass(frozen=True, slots=True)
class Readiness:
    """Verdict on the autopilot's parameters. ``refusals`` name the parameter and the value needed."""

    ok: bool
    refusals: tuple[str, ...]
    warnings: tuple[str, ...]
    hover_throttle: float | None
    params: dict[str, float | None] = field(default_factory=dict)

    def message(self) -> str:
        if self.ok:
            return "autopilot ready" + (f" ({'; '.join(self.warnings)})" if self.warnings else "")
        return "refusing to fly: " + "; ".join(self.refusals)


def readiness_verdict(params: dict[str, float | None], guid_timeout: float) -> Readiness:
    """Refuse without thrust-as-thrust (GUID_OPTIONS bit 3) or with angle boost on."""
    refusals: list[str] = []
    warnings: list[str] = []
    fix = "(`landerd configure-autopilot` sets it)"
    for name in READINESS_PARAMS:
        if params.get(name) is None:
            refusals.append(f"{name} could not be read")
    opts = params.get("GUID_OPTIONS")
    if opts is not None and not int(opts) & GUID_OPTIONS_THRUST_AS_THRUST:
        needed = int(opts) | GUID_OPTIONS_THRUST_AS_THRUST
        refusals.append(
            f"GUID_OPTIONS is {int(opts)}: bit 3 (value 8, thrust as thrust) must be set, "
            f"set GUID_OPTIONS = {needed} {fix}"
        )
    boost = params.get("ATC_ANGLE_BOOST")
    if boost is not None and boost != 0:
        refusals.append(
            f"ATC_ANGLE_BOOST is {boost:g}: angle boost would rescale the thrust, "
            f"set ATC_ANGLE_BOOST = 0 {fix}"
        )
    hover = params.get("MOT_THST_HOVER")
    if hover is not None and not 0.0 < hover < 1.0:
        refusals.append(f"MOT_THST_HOVER is {hover:g}: must lie in (0, 1)")
        hover = None
    timeout = params.get("GUID_TIMEOUT")
    if timeout is not None and timeout > guid_timeout + 1e-3:
        warnings.append(
            f"GUID_TIMEOUT is {timeout:g} s: a dead daemon's last setpoint is flown that long; "
            f"landerd expects {guid_timeout:g} {fix}"
        )
    return Readiness(not refusals, tuple(refusals), tuple(warnings), hover, dict(params))
