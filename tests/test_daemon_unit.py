"""systemd/landerd.service: the directives the issue asks for, and systemd's own verdict."""

from __future__ import annotations

import configparser
import shutil
import subprocess
from pathlib import Path

import pytest

UNIT = Path(__file__).resolve().parent.parent / "systemd" / "landerd.service"


def directives() -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    section = ""
    for raw in UNIT.read_text().replace("\\\n", " ").splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("["):
            section = line.strip("[]")
            continue
        key, _, value = line.partition("=")
        out.setdefault(f"{section}.{key}", []).append(value)
    return out


def test_unit_has_notify_watchdog_sandbox_and_serial_access() -> None:
    d = directives()
    assert d["Service.Type"] == ["notify"]
    assert d["Service.WatchdogSec"] and d["Service.Restart"] == ["on-failure"]
    assert d["Service.User"] == ["landerd"] and d["Service.SupplementaryGroups"] == ["dialout"]
    assert d["Service.ProtectSystem"] == ["strict"] and d["Service.NoNewPrivileges"] == ["yes"]
    assert d["Service.StateDirectory"] and d["Service.LogsDirectory"] == ["landerd"]
    assert any(v.startswith("/dev/tty") for v in d["Service.DeviceAllow"])
    assert "Service.PrivateDevices" not in d  # it would hide the serial port
    assert d["Service.KillMode"] == ["mixed"]  # SIGTERM to the daemon, which stops its worker
    exec_start = d["Service.ExecStart"][0].split()
    assert exec_start[1:2] == ["run"] and "--log-dir" in exec_start and "--socket" in exec_start
    assert "/var/log/landerd" in exec_start  # LogsDirectory= is where the recorder writes


def test_unit_parses_as_ini() -> None:
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.read_string(UNIT.read_text())
    assert {"Unit", "Service", "Install"} <= set(parser.sections())


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="no systemd-analyze")
def test_systemd_analyze_finds_nothing_but_the_missing_install() -> None:
    out = subprocess.run(
        ["systemd-analyze", "verify", str(UNIT)], capture_output=True, text=True, timeout=60
    )
    complaints = [
        line
        for line in (out.stdout + out.stderr).splitlines()
        if line.strip() and "/opt/landerd/bin/landerd" not in line
    ]
    assert complaints == []


def test_stop_timeout_outlasts_the_daemons_safe_shutdown() -> None:
    # SIGKILL before the flight log is closed would tear it: systemd must wait for the mode
    # change (2 s) and the ODOMETRY that LAND/hold still flies on.
    from landerd.config import DaemonConfig

    stop = directives()["Service.TimeoutStopSec"][0]
    assert float(stop.rstrip("s")) >= 2.0 + DaemonConfig().shutdown_odometry + 3.0
