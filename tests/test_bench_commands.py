"""Every ``landerd bench ...`` main, run as the user runs it (a process, ``--json``), with the
smallest options: the exact output shape and the numbers that must hold whatever the machine
(no timing is asserted; the benches print timings, they are not judged here)."""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

import pytest

pytestmark = pytest.mark.slow

FPE_MAX = 0.05  # m, the landing acceptance figure


def bench(*args: str, timeout: float = 300) -> tuple[int, Any, str]:
    proc = subprocess.run(
        [sys.executable, "-m", "landerd.cli", "bench", *args, "--json"],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    out = json.loads(proc.stdout) if proc.stdout.strip() else None
    return proc.returncode, out, proc.stderr


def test_bench_solver_lands_with_rti_sqp_and_fatrop_keeping_the_margin() -> None:
    rc, out, err = bench("solver", "--solvers", "rti,sqp,fatrop")
    assert rc == 0, err[-2000:]
    assert list(out) == ["solvers"] and list(out["solvers"]) == ["rti", "sqp", "fatrop"]
    for name, r in out["solvers"].items():
        assert set(r) == {"solve_ms", "failures", "fpe_m", "clearance_m"}, name
        assert set(r["solve_ms"]) == {"p50", "p95", "p99", "max"}
        assert r["failures"] == 0, (name, r)
        assert r["fpe_m"] is not None and r["fpe_m"] < FPE_MAX, (name, r)
        # the bench's clearance is the closest approach minus r_safe: >= 0 kept the margin
        assert r["clearance_m"] is not None and r["clearance_m"] >= 0.0, (name, r)
        assert 0 < r["solve_ms"]["p50"] <= r["solve_ms"]["p95"] <= r["solve_ms"]["max"]


def test_bench_tracker_prints_every_model_on_every_motion() -> None:
    rc, out, err = bench("tracker")
    assert rc == 0, err[-2000:]
    assert out["ahead_s"] == 1.0
    rows = {(r["model"], r["motion"]): r for r in out["rows"]}
    motions = {m for _, m in rows}
    assert {m for m, _ in rows} == {"cv", "ca", "imm"}
    assert len(rows) == 3 * len(motions) and {"static", "circle_r2_1mps"} <= motions
    for r in rows.values():
        assert 0 <= r["mean_cm"] <= r["p95_cm"] <= r["max_cm"], r
    # 1 mm noise, still: a prediction 1 s ahead is within a few cm
    assert rows["ca", "static"]["mean_cm"] < 3 and rows["cv", "static"]["mean_cm"] < 3
    # what the choice of ca rests on: a turn is followed, not lagged
    assert rows["ca", "circle_r2_1mps"]["mean_cm"] < 0.5 * rows["cv", "circle_r2_1mps"]["mean_cm"]
    # and the turn model stays on the arc where ca's parabola leaves it
    for circle in ("circle_r2_1mps", "circle_r1_1mps"):
        assert rows["imm", circle]["mean_cm"] < 3 < rows["ca", circle]["mean_cm"]


def test_bench_fuzz_counts_every_input_and_nothing_raises() -> None:
    rc, out, err = bench("fuzz", "--inputs", "300", "--seed", "3")
    assert rc == 0, err[-2000:]
    assert set(out) == {"vicon", "json_pose", "control"}
    for name, r in out.items():
        assert r["inputs"] == 300 and r["exceptions"] == 0 and r["first_failures"] == [], name
        assert r["accepted"] + sum(r["rejected"].values()) == 300, (name, r)
        assert r["accepted"] > 0 and r["rejected"], (name, r)  # the generators reach both


def test_bench_daemon_flies_the_real_daemon_for_two_seconds() -> None:
    rc, out, err = bench("daemon", "--duration", "2")
    assert rc == 0, err[-2000:]
    for key in (
        "tick_jitter_p99_ms",
        "setpoint_period_p50_ms",
        "vicon_to_setpoint_p50_ms",
        "daemon_cpu_share",
        "worker_cpu_share",
    ):
        assert out[key] is not None and out[key] >= 0, key
    assert out["rate_hz"] == 10.0 and out["phase"] == "TAKEOFF"
    # 2 s at 10 Hz: about 20 ticks, each with a setpoint the peer received
    assert 15 <= out["ticks"] <= 25 and 15 <= out["setpoints_received"] <= 25, out


def test_bench_faults_prints_the_rows_it_ran() -> None:
    rc, out, err = bench("faults", "--flight", "configs")
    assert rc == 0, err[-2000:]
    (row,) = out["faults"]
    assert list(row) == ["name", "expected", "outcome", "ok", "log_intact"]
    assert row["name"] == "bad_config_files" and row["ok"] is True and row["log_intact"] is True
