"""Real ArduPilot on the simulated world through the JSON physics, when the user has a binary.

Needs an ``arducopter`` SITL build: ``$ARDUPILOT_ARDUCOPTER`` or ``arducopter`` on PATH. SITL binds 0.0.0.0, so the flight runs inside a network namespace with only
loopback (``unshare -rn``, then ``ip link set lo up``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from landerd.sim.ardupilot_sitl import find_arducopter

BINARY = find_arducopter() or ""

pytestmark = pytest.mark.skipif(
    not BINARY,
    reason="no ArduCopter SITL: set ARDUPILOT_ARDUCOPTER or put `arducopter` on PATH to fly "
    "real ArduPilot on the simulated world",
)


def test_real_arducopter_arms_takes_off_and_lands_on_the_json_physics(tmp_path):
    if not os.access(BINARY, os.X_OK):
        pytest.fail(f"ARDUPILOT_ARDUCOPTER={BINARY!r} is not an executable file")
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        pytest.skip("needs unshare and ip (util-linux, iproute2) for a loopback-only namespace")
    script = Path(__file__).with_name("ardupilot_json_flight.py")
    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ, PYTHONPATH=str(root))
    inner = f"ip link set lo up && exec {sys.executable} {script} {BINARY} {tmp_path}"
    proc = subprocess.run(
        ["unshare", "-rn", "sh", "-c", inner], capture_output=True, text=True, timeout=400, env=env
    )
    sitl_log = (tmp_path / "sitl.txt").read_text() if (tmp_path / "sitl.txt").exists() else ""
    assert proc.returncode == 0, proc.stdout + proc.stderr + sitl_log[-2000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["armed"], result
    assert result["max_alt"] > 0.8, result
    assert result["landed_disarmed"], result
    assert result["physics"]["packets"] > 10000 and result["physics"]["bad"] == 0
    assert "JSON received:" in sitl_log or result["physics"]["packets"] > 0
