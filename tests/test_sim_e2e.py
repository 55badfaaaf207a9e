"""`landerd sim --json` end to end, as CI runs it: real processes on real loopback sockets.

The command starts the simulated world with the ArduCopter stand-in and the VICON emitter,
``landerd run`` as its own process, arms and lands through the control socket, and prints
the truth outcome. The default scenario is the paper's moving platform with an obstacle on
the way. One flight (about 20 s of wall time: the landing itself is flown in real time).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from landerd.io.mcap_files import ReadResult, iter_messages
from landerd.sim.ardupilot_sitl import find_arducopter
from landerd.sim.scenario import builtin

FPE_MAX = 0.05  # m, the acceptance figure
SAFETY_MARGIN = 0.30  # m, the paper's: centre to obstacle surface


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, str, str]:
    logs = tmp_path_factory.mktemp("sim-logs")
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.run(
        [sys.executable, "-m", "landerd.cli", "sim", "--json", "--log-dir", str(logs)],
        capture_output=True,
        text=True,
        timeout=240,
        env=env,
    )
    assert proc.stdout.strip(), f"no result (rc {proc.returncode}):\n{proc.stderr[-4000:]}"
    return json.loads(proc.stdout), proc.stderr, str(proc.returncode)


def test_lands_on_the_moving_platform_around_the_obstacle(flight: tuple[dict, str, str]) -> None:
    result, stderr, rc = flight
    # the contract's keys, and why the run ended
    assert set(result) == {
        "landed", "fpe_m", "min_clearance_m", "collisions", "phases", "mcap", "outcome",
    }  # fmt: skip
    assert result["landed"] is True, f"{result}\n{stderr[-4000:]}"
    assert result["outcome"] == "landed"
    # the operator waited for the daemon's "ready to arm" (the stand-in's pre-arm checks)
    assert "autopilot not ready to arm: PreArm: Gyros inconsistent" in stderr
    assert rc == "0"
    assert 0.0 <= result["fpe_m"] <= FPE_MAX, result
    assert result["collisions"] == 0, result
    # it really went around the obstacle: the world measured a closest approach (truth, the
    # drone's centre to the obstacle's surface), and it kept the 0.30 m safety margin
    assert result["min_clearance_m"] is not None and math.isfinite(result["min_clearance_m"])
    assert result["min_clearance_m"] >= SAFETY_MARGIN, result
    names = [name for name, _ in result["phases"]]
    times = [t for _, t in result["phases"]]
    assert names[0] == "IDLE" and names[-1] == "LANDED", names
    for phase in ("TAKEOFF", "HOLD", "APPROACH", "DESCEND", "TOUCHDOWN"):
        assert phase in names, names
    assert not {"ABORT", "FAILSAFE"} & set(names), names
    assert times == sorted(times)
    # the operator's land came at the scenario's time, not before
    land_at = builtin("moving_obstacle").operator.land
    assert times[names.index("APPROACH")] >= land_at - 0.2


def test_flight_file_is_readable(flight: tuple[dict, str, str]) -> None:
    result, _, _ = flight
    path = Path(result["mcap"])
    assert path.is_file()
    read = ReadResult()
    steps = [m.data for m in iter_messages(path, ("/landerd/step",), read)]
    assert read.complete, read.stopped_by
    # one step per control tick (10 Hz) over the flight from arm to LANDED
    flight_s = result["phases"][-1][1] - result["phases"][1][1]
    assert len(steps) >= 0.8 * 10 * flight_s, (len(steps), flight_s)
    phases = {s.get("phase") for s in steps}
    assert {"APPROACH", "DESCEND", "LANDED"} <= phases, phases


def test_ardupilot_without_a_binary_is_a_clear_error(tmp_path: Path) -> None:
    # neither the variable nor an `arducopter` on PATH
    env = {k: v for k, v in os.environ.items() if k != "ARDUPILOT_ARDUCOPTER"}
    env["PATH"] = str(tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "landerd.cli", "sim", "--autopilot", "ardupilot", "--json"],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert "ARDUPILOT_ARDUCOPTER" in proc.stderr


@pytest.mark.skipif(
    find_arducopter() is None,
    reason="no ArduCopter SITL: set ARDUPILOT_ARDUCOPTER or put `arducopter` on PATH",
)
def test_real_ardupilot_lands_the_same_scenario(tmp_path: Path) -> None:
    # SITL binds 0.0.0.0: a network namespace with only loopback, as the README says
    if subprocess.run(["unshare", "-rn", "true"], capture_output=True).returncode != 0:
        pytest.skip("unshare -rn (a user + network namespace) is not permitted here")
    cmd = (
        f"ip link set lo up && {sys.executable} -m landerd.cli sim --autopilot ardupilot "
        f"--json --log-dir {tmp_path} --ready-timeout 180"
    )
    proc = subprocess.run(
        ["unshare", "-rn", "sh", "-c", cmd], capture_output=True, text=True, timeout=600
    )
    assert proc.stdout.strip(), proc.stderr[-4000:]
    result = json.loads(proc.stdout)
    assert result["landed"] is True, f"{result}\n{proc.stderr[-4000:]}"
    assert result["outcome"] == "landed", result
    assert result["fpe_m"] <= FPE_MAX and result["collisions"] == 0, result
    # truth: the drone's centre kept the 0.30 m safety margin from the pole's surface
    assert result["min_clearance_m"] >= SAFETY_MARGIN, result
    # ArduPilot streams HIGHRES_IMU on the link's request: the accelerometer (FLU, at rest +g
    # up) reaches the daemon's telemetry on most ticks
    read = ReadResult()
    tel = [m.data for m in iter_messages(Path(result["mcap"]), ("/mavlink/TELEMETRY",), read)]
    forces = [t["specific_force"] for t in tel if t.get("specific_force") is not None]
    assert len(forces) >= 0.8 * len(tel) > 0, (len(forces), len(tel))
    resting = forces[0]  # the first is before the arm, on the ground
    assert abs(resting[0]) < 0.3 and abs(resting[1]) < 0.3, resting
    assert abs(resting[2] - 9.81) < 0.3, resting
