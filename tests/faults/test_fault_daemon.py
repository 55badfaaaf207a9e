"""The fault harness's daemon entry point: the switchable solver, and nowhere else."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from landerd.bench.daemon import loopback_daemon

pytestmark = pytest.mark.slow


def test_landerd_run_imports_no_code_named_on_its_command_line(tmp_path: Path) -> None:
    marker = tmp_path / "imported"
    (tmp_path / "evil.py").write_text(f"open({str(marker)!r}, 'w').close()\ndef make(*a): pass\n")
    config = tmp_path / "loopback.yaml"
    config.write_text("vicon: {bind: 127.0.0.1, port: 0}\n")
    args = ["--config", str(config), "--socket", str(tmp_path / "s.sock")]
    path = os.pathsep.join(p for p in (str(tmp_path), os.environ.get("PYTHONPATH")) if p)
    run = subprocess.run(
        [sys.executable, "-m", "landerd.cli", "run", *args, "--solver-factory", "evil:make"],
        capture_output=True,
        text=True,
        timeout=20,
        env={**os.environ, "PYTHONPATH": path},
    )
    assert run.returncode == 2
    assert "unrecognized arguments: --solver-factory" in run.stderr
    assert not marker.exists()


def test_the_fault_entry_point_flies_the_switchable_solver(tmp_path: Path) -> None:
    entry = [sys.executable, "-m", "landerd.cli.faults_daemon"]
    with loopback_daemon(tmp_path, entry=entry) as (daemon, _, _):
        status = daemon.wait_status(lambda s: s["worker"]["ready"], 60.0)
        assert status["worker"]["solver"].endswith("+switchable")
