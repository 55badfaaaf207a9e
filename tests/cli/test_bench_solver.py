"""landerd bench solver: argument errors and the exact JSON shape (no timed assertions)."""

from __future__ import annotations

import argparse
import json

from landerd.cli import bench_solver as bench


def args(**kw) -> argparse.Namespace:
    base = {"solvers": "rti", "scenario": "moving_obstacle", "config": None, "json": True}
    base.update(kw, realtime=False)
    return argparse.Namespace(**base)


def test_unknown_solver_is_an_error(capsys) -> None:
    assert bench.main(args(solvers="ipopt,nope")) == 2
    assert "nope" in capsys.readouterr().err


def test_unknown_scenario_is_an_error(capsys) -> None:
    assert bench.main(args(scenario="no_such_scenario")) == 2


def test_json_entry_has_exactly_the_agreed_keys() -> None:
    result = {
        "solve_ms": {"min": 0.1, "p50": 0.2, "p95": 0.3, "p99": 0.4, "max": 0.5},
        "failures": 0,
        "fpe_m": 0.01,
        "clearance_m": 0.02,
        "outcome": "landed",
        "iterations_mean": 1.0,
    }
    entry = json.loads(json.dumps(bench._json_entry(result)))
    assert set(entry) == {"solve_ms", "failures", "fpe_m", "clearance_m"}
    assert set(entry["solve_ms"]) == {"p50", "p95", "p99", "max"}
