"""``landerd bench landing --autopilot ardupilot``: the bench's table through a real SITL."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from landerd.sim.ardupilot_sitl import find_arducopter


def bench(*args: str, env: dict[str, str] | None = None, timeout: float = 600):
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "landerd.cli",
            "bench",
            "landing",
            "--autopilot",
            "ardupilot",
            *args,
        ],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


def test_without_a_binary_it_is_a_clear_error(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "ARDUPILOT_ARDUCOPTER"}
    env["PATH"] = str(tmp_path)
    proc = bench("--scenarios", "static", "--runs", "1", env=env, timeout=60)
    assert proc.returncode == 2 and proc.stdout == ""
    assert "ARDUPILOT_ARDUCOPTER" in proc.stderr and "arducopter" in proc.stderr


def test_options_that_do_not_apply_are_refused() -> None:
    proc = bench("--scenarios", "static", "--jobs", "2", timeout=60)
    assert proc.returncode == 2 and "--jobs" in proc.stderr


@pytest.mark.skipif(
    find_arducopter() is None,
    reason="no ArduCopter SITL: set ARDUPILOT_ARDUCOPTER or put `arducopter` on PATH",
)
def test_a_static_landing_through_real_sitl(tmp_path: Path) -> None:
    proc = bench("--scenarios", "static", "--runs", "1", "--json",
                 "--keep-flights", str(tmp_path))  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    (row,) = json.loads(proc.stdout)["scenarios"]
    assert row["outcomes"] == {"landed": 1}, (row, proc.stderr[-3000:])
    assert row["landed"] == 1 and row["fpe_m"]["max"] <= 0.05
    assert list(tmp_path.glob("static-*.mcap"))  # the flight file was kept
