"""Set the ArduPilot parameters landerd needs (``landerd configure-autopilot``).

Each parameter is read, set only when it differs, and confirmed by the autopilot's PARAM_VALUE
echo (as recording A shows, 5-10 ms after the PARAM_SET). The tool prints one line per
parameter: what it was, what it is now, and why landerd needs it.

    GUID_OPTIONS     bit 3 (8) added: SET_ATTITUDE_TARGET thrust is thrust, not a climb rate
    ATC_ANGLE_BOOST  0: ArduPilot must not rescale the thrust with the tilt
    GUID_TIMEOUT     mavlink.guid_timeout (0.5 s): a dead daemon's last setpoint is flown no longer
    external navigation (unless --no-extnav), as recording C flew with:
    AHRS_EKF_TYPE 3, EK3_SRC1_POSXY/VELXY/POSZ/VELZ/YAW 6, VISO_TYPE 1, GPS1_TYPE 0
"""

from __future__ import annotations

import asyncio
import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from landerd.io.autopilot_readiness import GUID_OPTIONS_THRUST_AS_THRUST


@dataclass(frozen=True, slots=True)
class Setting:
    name: str
    target: Callable[[float | None], float]  # the value wanted, given the current one
    why: str
    reboot: bool = False  # takes effect only after an autopilot reboot


def _guid_options(current: float | None) -> float:
    return float((int(current) if current is not None else 0) | GUID_OPTIONS_THRUST_AS_THRUST)


def required_settings(guid_timeout: float, extnav: bool = True) -> list[Setting]:
    settings = [
        Setting("GUID_OPTIONS", _guid_options, "bit 3: SET_ATTITUDE_TARGET thrust is thrust"),
        Setting("ATC_ANGLE_BOOST", lambda _c: 0.0, "no tilt rescaling of our thrust"),
        Setting(
            "GUID_TIMEOUT",
            lambda _c: guid_timeout,
            "a dead daemon's last setpoint is flown at most this long",
        ),
    ]
    if extnav:
        settings.append(Setting("AHRS_EKF_TYPE", lambda _c: 3.0, "EKF3", reboot=True))
        for axis in ("POSXY", "VELXY", "POSZ", "VELZ", "YAW"):
            settings.append(
                Setting(f"EK3_SRC1_{axis}", lambda _c: 6.0, "EKF source: external navigation")
            )
        settings.append(
            Setting("VISO_TYPE", lambda _c: 1.0, "accept MAVLink ODOMETRY (mocap)", reboot=True)
        )
        settings.append(Setting("GPS1_TYPE", lambda _c: 0.0, "no GPS indoors", reboot=True))
    return settings


def same_param(a: float | None, b: float | None) -> bool:
    """Equal as the autopilot stores them (float32)."""
    return a is not None and b is not None and np.float32(a) == np.float32(b)


async def configure(link_cfg, settings: list[Setting], dry_run: bool, timeout: float) -> int:
    from landerd.io.mavlink import MavlinkLink
    from landerd.io.mavlink_transport import TransportError

    link = MavlinkLink(link_cfg)
    link.report_health(True)  # so that the first HEARTBEAT goes out at once (udpout peers)
    try:
        await link.open()
    except TransportError as exc:
        print(f"configure-autopilot: {exc}", file=sys.stderr)
        return 2
    keepalive = asyncio.get_running_loop().create_task(_keep_healthy(link))
    try:
        if not await _wait_connected(link, timeout):
            print(
                f"configure-autopilot: no autopilot HEARTBEAT on {link.url} within {timeout:g} s",
                file=sys.stderr,
            )
            return 2
        return await _apply(link, settings, dry_run)
    finally:
        keepalive.cancel()
        await link.close()


async def _keep_healthy(link) -> None:
    while True:  # our HEARTBEAT flows while the tool runs (the autopilot then sees a companion)
        link.report_health(True)
        await asyncio.sleep(0.3)


async def _wait_connected(link, timeout: float) -> bool:
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while not link.connected:
        if loop.time() > end:
            return False
        await asyncio.sleep(0.05)
    return True


async def _apply(link, settings: list[Setting], dry_run: bool) -> int:
    current = await link.read_params([s.name for s in settings])
    print(f"autopilot on {link.url}:")
    changed, failed, reboot = 0, 0, []
    for s in settings:
        old = current[s.name]
        if old is None:
            print(f"  {s.name:<16} not found on this autopilot: FAILED ({s.why})")
            failed += 1
            continue
        want = s.target(old)
        if same_param(old, want):
            print(f"  {s.name:<16} {old:g} unchanged")
            continue
        if dry_run:
            print(f"  {s.name:<16} {old:g} -> {want:g} would change ({s.why})")
            continue
        echo = await link.set_param(s.name, want)
        if same_param(echo, want):
            print(f"  {s.name:<16} {old:g} -> {want:g} changed, confirmed by echo ({s.why})")
            changed += 1
            if s.reboot:
                reboot.append(s.name)
        else:
            got = "no echo" if echo is None else f"echo {echo:g}"
            print(f"  {s.name:<16} {old:g} -> {want:g} FAILED ({got})")
            failed += 1
    print(f"{changed} changed, {failed} failed, {len(settings) - changed - failed} as needed")
    if reboot:
        print(f"reboot the autopilot so that {', '.join(reboot)} take effect")
    return 1 if failed else 0
