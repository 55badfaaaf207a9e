"""``landerd identify`` on real recordings: the ArduPilot SITL tlog with its rate steps."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from landerd.config import load_config

ROOT = Path(__file__).resolve().parents[2]
# ../shared beside the repository (CI lays a copy of shared/ beside its clone)
TLOG = ROOT.parent / "shared" / "reference" / "ardupilot-sitl" / "A_builtin.tlog"


def test_identify_tlog_writes_a_loadable_config(tmp_path: Path) -> None:
    """README "Rate steps": roll/pitch reach 50 % of a 0.5 rad/s step in ~0.05 s, yaw's 1 rad/s
    step (ATC_ACCEL_Y_MAX 270 deg/s^2) in ~0.31 s; MOT_THST_HOVER learned 0.375 in flight."""
    # CI has ../shared beside the clone: absent recordings are a failure, not a skip
    assert TLOG.exists(), f"the shared SITL reference recordings are missing: {TLOG}"
    out = tmp_path / "identified.yaml"
    run = subprocess.run(
        [sys.executable, "-m", "landerd.cli", "identify", str(TLOG), "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    cfg = load_config(out)
    tau = cfg.controller.loop.rate_tau
    assert cfg.controller.model == "loop"
    assert 0.025 < tau[0] < 0.075 and 0.025 < tau[1] < 0.075  # 50 % at ~0.05 s
    assert 0.15 < tau[2] < 0.45
    assert cfg.controller.loop.rate_accel_max[2] == pytest.approx(4.712, abs=0.01)
    assert 0.34 < cfg.vehicle.hover_throttle < 0.40
    assert "rms" in run.stdout
