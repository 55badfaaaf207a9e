"""The landing bench (``landerd bench landing``): each scenario N times in simulated time.

Run i of a scenario uses seed ``scenario.seed * 1000 + i`` (mocap noise, gusts, random paths),
so a table is reproducible. ``--jobs N`` spreads runs over N processes, each building its own
NMPC once (an Nmpc is built from configs only).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from typing import Any

import numpy as np

from landerd.config import Config, replace_in
from landerd.sim.scenario import Scenario

# Table I of the paper, Gazebo: FPE in cm.
PAPER_FPE_CM = {"static": 2.1, "static_obstacle": 3.4, "moving": 2.5, "moving_obstacle": 5.2}

_WORKER_NMPC: dict[str | None, Any] = {}  # one built solver per process and solver name


def run_bench(
    scenarios: Sequence[Scenario],
    runs: int,
    config: Config,
    solver: str | None = None,
    plant: str = "truth",
    jobs: int = 1,
    on_done: Callable[[Any], None] | None = None,
    timing: str = "fixed",
) -> dict[str, list[Any]]:
    """Every (scenario, run); returns the RunResults per scenario name, in seed order.

    With fixed timing the solver's wall-time budgets are switched off, so that a table does not
    depend on how loaded the machine is; measured timing keeps the configured behaviour.
    """
    if timing == "fixed" and hasattr(config.controller, "cold_start_budget"):
        config = replace_in(config, "controller.cold_start_budget", 0.0)
    tasks = [
        (sc, sc.seed * 1000 + i, config, solver, plant, timing)
        for sc in scenarios
        for i in range(runs)
    ]
    out: dict[str, list[Any]] = {sc.name: [] for sc in scenarios}
    if jobs == 1:
        for task in tasks:
            res = _run_one(*task)
            out[res.scenario].append(res)
            if on_done:
                on_done(res)
    else:
        # spawn: a fresh interpreter per worker, no CasADi state inherited through fork
        with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
            futures = [pool.submit(_run_one, *task) for task in tasks]
            for fut in as_completed(futures):
                res = fut.result()
                out[res.scenario].append(res)
                if on_done:
                    on_done(res)
    for lst in out.values():
        lst.sort(key=lambda r: r.seed)
    return out


def run_sitl_bench(
    scenarios: Sequence[Scenario],
    runs: int,
    config_file: str | None,
    on_done: Callable[[Any], None] | None = None,
    keep_flights: str | None = None,
) -> dict[str, list[Any]]:
    """Every (scenario, run) through real SITL, one after another, same seeds as run_bench."""
    from pathlib import Path

    from landerd.bench.landing_sitl import run_sitl_landing

    keep = Path(keep_flights) if keep_flights else None
    out: dict[str, list[Any]] = {sc.name: [] for sc in scenarios}
    for sc in scenarios:
        for i in range(runs):
            res = run_sitl_landing(sc, sc.seed * 1000 + i, config_file, keep)
            out[sc.name].append(res)
            if on_done:
                on_done(res)
    return out


def _run_one(
    sc: Scenario, seed: int, config: Config, solver: str | None, plant: str, timing: str
) -> Any:
    from landerd.controller.nmpc import make_nmpc
    from landerd.sim.runner import run_landing

    if solver not in _WORKER_NMPC:
        _WORKER_NMPC[solver] = make_nmpc(config.vehicle, config.controller, solver)
    nmpc = _WORKER_NMPC[solver]
    return run_landing(sc, seed, config, nmpc=nmpc, plant=plant, timing=timing)  # type: ignore[arg-type]


def summarise(
    scenarios: Sequence[Scenario], results: dict[str, list[Any]], margin: float
) -> list[dict[str, Any]]:
    """The JSON rows, one per scenario: the issue's exact keys (issue 4), then ``outcomes``
    (runs per outcome, see ``landerd.sim.runner.OUTCOMES``) and ``land_retries``."""
    rows = []
    for sc in scenarios:
        rs = results[sc.name]
        fpes = [r.fpe for r in rs if r.landed and r.fpe is not None]
        solves = np.array([t for r in rs for t in r.solve_times]) * 1e3
        clearances = [r.min_clearance for r in rs if r.min_clearance is not None]
        rows.append(
            {
                "name": sc.name,
                "runs": len(rs),
                "landed": sum(r.landed for r in rs),
                "fpe_m": {
                    "mean": float(np.mean(fpes)) if fpes else None,
                    "std": float(np.std(fpes)) if fpes else None,
                    "max": float(np.max(fpes)) if fpes else None,
                },
                "min_clearance_m": (
                    float(min(clearances) - margin) if sc.obstacles and clearances else None
                ),
                "collisions": sum(r.collided for r in rs),
                "solve_ms": {
                    "p50": float(np.percentile(solves, 50)) if solves.size else None,
                    "p99": float(np.percentile(solves, 99)) if solves.size else None,
                    "max": float(np.max(solves)) if solves.size else None,
                },
                "failsafes": sum(r.failsafes for r in rs),
                "duration_s": {"mean": float(np.mean([r.duration for r in rs])) if rs else None},
                # beyond the contract's keys: why each run ended, and the operator's retries
                "outcomes": dict(Counter(r.outcome for r in rs).most_common()),
                "land_retries": sum(r.land_retries for r in rs),
            }
        )
    return rows


def extra_columns(results: dict[str, list[Any]]) -> dict[str, dict[str, Any]]:
    """Text-table columns beyond the JSON contract: late and failed solves, touchdown speed."""
    out = {}
    for name, rs in results.items():
        speeds = [r.touchdown_speed for r in rs if r.landed and r.touchdown_speed is not None]
        out[name] = {
            "late": sum(r.late_solves for r in rs),
            "failed": sum(r.solver_failures for r in rs),
            "touchdown": float(np.mean(speeds)) if speeds else None,
        }
    return out
