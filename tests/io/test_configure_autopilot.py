"""`landerd configure-autopilot` as a real process against the loopback autopilot peer."""

from __future__ import annotations

import asyncio
import sys

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from landerd.io.autopilot_setup import required_settings, same_param
from tests.io.mavlink_peer import COPTER_DEFAULTS, AutopilotPeer


async def configure(peer: AutopilotPeer, *extra: str) -> tuple[int, str, str]:
    port = peer.conn.port.getsockname()[1]
    proc = await asyncio.create_subprocess_exec(
        sys.executable,
        "-m",
        "landerd.cli",
        "configure-autopilot",
        "--mavlink",
        f"udpout:127.0.0.1:{port}",
        "--timeout",
        "5",
        *extra,
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.PIPE,
    )
    out, err = await asyncio.wait_for(proc.communicate(), 30)
    assert proc.returncode is not None
    return proc.returncode, out.decode(), err.decode()


def run_with_peer(params: dict, steps) -> None:
    async def body() -> None:
        peer = AutopilotPeer("udpin:127.0.0.1:0", params=dict(params))
        peer.start()
        try:
            await steps(peer)
        finally:
            await peer.stop()

    asyncio.run(asyncio.wait_for(body(), 90))


def test_sets_confirms_and_reports_then_finds_nothing_to_do() -> None:
    params = dict(COPTER_DEFAULTS, GUID_OPTIONS=(2.0, mavlink2.MAV_PARAM_TYPE_INT32))

    async def steps(peer: AutopilotPeer) -> None:
        rc, out, err = await configure(peer)
        assert rc == 0, out + err
        assert "GUID_OPTIONS     2 -> 10 changed, confirmed by echo" in out  # bit 1 kept
        assert "ATC_ANGLE_BOOST  1 -> 0 changed" in out
        assert "GUID_TIMEOUT     3 -> 0.5 changed" in out
        assert "VISO_TYPE        0 -> 1 changed" in out
        assert "AHRS_EKF_TYPE    3 unchanged" in out
        assert "reboot the autopilot so that VISO_TYPE, GPS1_TYPE take effect" in out
        want = {"GUID_OPTIONS": 10, "ATC_ANGLE_BOOST": 0, "GUID_TIMEOUT": 0.5, "VISO_TYPE": 1}
        want |= {f"EK3_SRC1_{a}": 6 for a in ("POSXY", "VELXY", "POSZ", "VELZ", "YAW")}
        want |= {"GPS1_TYPE": 0}
        for name, value in want.items():
            assert same_param(peer.params[name][0], value), name
        # The tool never sets a GPS origin (outdoors that would move the EKF origin).
        assert peer.of_type("SET_GPS_GLOBAL_ORIGIN") == []
        sets = len(peer.of_type("PARAM_SET"))
        rc, out, _ = await configure(peer)
        assert rc == 0 and "0 changed, 0 failed" in out
        assert len(peer.of_type("PARAM_SET")) == sets  # nothing written the second time

    run_with_peer(params, steps)


def test_dry_run_and_missing_parameter() -> None:
    params = {k: v for k, v in COPTER_DEFAULTS.items() if k != "VISO_TYPE"}

    async def steps(peer: AutopilotPeer) -> None:
        rc, out, _ = await configure(peer, "--dry-run")
        assert rc == 1
        assert "VISO_TYPE        not found on this autopilot: FAILED" in out
        assert "GUID_OPTIONS     0 -> 8 would change" in out
        assert peer.of_type("PARAM_SET") == []
        rc, out, _ = await configure(peer, "--no-extnav")
        assert rc == 0 and "VISO_TYPE" not in out and "3 changed" in out

    run_with_peer(params, steps)


def test_no_autopilot_is_a_clear_error() -> None:
    async def steps(peer: AutopilotPeer) -> None:
        peer.heartbeats_on = False
        rc, _, err = await configure(peer, "--timeout", "1")
        assert rc == 2 and "no autopilot HEARTBEAT" in err

    run_with_peer(COPTER_DEFAULTS, steps)


def test_settings_list() -> None:
    names = [s.name for s in required_settings(0.4)]
    assert names[:3] == ["GUID_OPTIONS", "ATC_ANGLE_BOOST", "GUID_TIMEOUT"]
    assert {"EK3_SRC1_YAW", "VISO_TYPE", "GPS1_TYPE"} <= set(names)
    assert [s.name for s in required_settings(0.4, extnav=False)] == names[:3]
    timeout = required_settings(0.4)[2]
    assert timeout.target(3.0) == 0.4
    assert required_settings(0.4)[0].target(3.0) == 11.0
