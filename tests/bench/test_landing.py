"""A short landing bench through the CLI: the real world, pilot and NMPC, two seeded runs."""

from __future__ import annotations

import json

import pytest

from landerd.bench.landing import run_bench, summarise
from landerd.bench.landing_table import format_table
from landerd.cli import main as cli_main
from landerd.config import Config
from landerd.sim.runner import run_landing
from landerd.sim.scenario import builtin

pytestmark = pytest.mark.slow

SAFETY_MARGIN = 0.30  # m, the paper's: centre to obstacle surface


def test_bench_landing_json_lands_and_has_the_exact_shape(capsys: pytest.CaptureFixture) -> None:
    rc = cli_main(["bench", "landing", "--scenarios", "static", "--runs", "2", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out) == ["scenarios"]
    (row,) = out["scenarios"]
    assert list(row) == [
        "name", "runs", "landed", "fpe_m", "min_clearance_m", "collisions",
        "solve_ms", "failsafes", "duration_s",  # the contract (issue 4), then why runs ended
        "outcomes", "land_retries",
    ]  # fmt: skip
    assert row["outcomes"] == {"landed": 2} and row["land_retries"] == 0
    assert list(row["fpe_m"]) == ["mean", "std", "max"]
    assert list(row["solve_ms"]) == ["p50", "p99", "max"]
    assert list(row["duration_s"]) == ["mean"]
    assert row["name"] == "static" and row["runs"] == 2 and row["landed"] == 2
    assert row["fpe_m"]["mean"] < 0.05  # a 0.8 m deck: landing anywhere on it is not enough
    assert row["min_clearance_m"] is None and row["collisions"] == 0
    assert row["solve_ms"]["p50"] > 0 and 0 < row["duration_s"]["mean"] < 30
    text = format_table(out["scenarios"], solver="rti")
    assert "static" in text and "2.1" in text  # the paper's number beside ours
    assert "landed 2" in text and "retry" in text
    # the same runs in two worker processes give the same numbers (seeded, per-run reset)
    sc = builtin("static")
    parallel = summarise([sc], run_bench([sc], 2, Config(), jobs=2), margin=0.30)
    assert parallel[0]["fpe_m"] == row["fpe_m"] and parallel[0]["landed"] == 2


def test_an_obstacle_run_keeps_clear_and_the_nominal_plant_lands() -> None:
    r = run_landing(builtin("static_obstacle"), seed=11)
    assert r.outcome == "landed" and not r.collided
    # truth: the drone's centre kept the 0.30 m safety margin from the obstacle's surface
    assert r.min_clearance is not None and r.min_clearance >= SAFETY_MARGIN, r.min_clearance
    assert r.phases[0] == (0.0, "IDLE") and r.phases[-1][1] == "LANDED"
    # the operator waited for "ready to arm" (recordings C / D: ~23 s after power-on)
    assert r.ready_t is not None and 22.5 < r.ready_t < 24.0 and r.arm_attempts == 1
    nominal = run_landing(builtin("static"), seed=11, plant="nominal")
    assert nominal.outcome == "landed" and nominal.fpe is not None and nominal.fpe < 0.05
