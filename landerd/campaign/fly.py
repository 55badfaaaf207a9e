"""Fly run ``i`` of a campaign and make its record (what runs on a Dask worker).

The setpoint delay is the bench's fixed 20 ms and the solver's wall-time budgets are off, so a
run's result depends on ``(campaign, i)`` only, not on how loaded the worker is. Everything
measured on the wall clock or CPU goes under the record's ``timing`` key, apart from the rest.
"""

from __future__ import annotations

import os
import socket
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from landerd.campaign.draw import DrawnRun, draw_run
from landerd.campaign.spec import Campaign
from landerd.config import Config, replace_in

_NMPC: dict[Any, Any] = {}  # one built solver per worker process and (vehicle, controller)
_LOGS_SET = False


def fly_run(campaign: Campaign, index: int) -> dict[str, Any]:
    """The record of run ``index`` (never raises for a failed landing; an exception in the
    stack is an outcome ``error: ...`` so that it is counted, not lost)."""
    _quiet_logs()
    cpu0, wall0 = time.thread_time(), time.perf_counter()
    run = draw_run(campaign, index)
    result = None
    try:
        result = fly_drawn(run)
        outcome = result.outcome
    except Exception as exc:  # a crash of the stack is a finding of the campaign
        outcome = f"error: {type(exc).__name__}: {exc}"
    record = run_record(run, result, outcome)
    record["timing"] = {
        "cpu_s": time.thread_time() - cpu0,
        "wall_s": time.perf_counter() - wall0,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
        **_solve_stats([] if result is None else result.solve_times),
    }
    return record


def _quiet_logs() -> None:
    """A worker's stdout may be the campaign command's (LocalCluster): warnings to stderr."""
    global _LOGS_SET
    if not _LOGS_SET:
        from landerd.io.logs import configure_logging

        configure_logging("warning", stream=sys.stderr)
        _LOGS_SET = True


def fly_drawn(run: DrawnRun, on_step: Callable[..., None] | None = None) -> Any:
    from landerd.controller.nmpc import make_nmpc  # CasADi: only where runs are flown
    from landerd.sim.runner import run_landing

    config = fixed_timing(run.config)
    key = (config.vehicle, config.controller)
    if key not in _NMPC:
        _NMPC[key] = make_nmpc(config.vehicle, config.controller)
    return run_landing(
        run.scenario, run.seed, config, nmpc=_NMPC[key], timing="fixed", on_step=on_step
    )


def fixed_timing(config: Config) -> Config:
    """No wall-time budget inside the solver: the same answer on a loaded machine."""
    return replace_in(config, "controller.cold_start_budget", 0.0)


def run_record(run: DrawnRun, result: Any, outcome: str) -> dict[str, Any]:
    margin = run.config.controller.safety_margin
    clearance = None if result is None else result.min_clearance
    return {
        "run": run.index,
        "scenario": run.scenario.name,
        "seed": run.seed,
        "drawn": run.drawn,
        "outcome": outcome,
        "landed": outcome == "landed",
        "fpe_m": None if result is None else result.fpe,
        # drone centre to the nearest obstacle surface, less the safety margin: < 0 is inside it
        "clearance_m": None if clearance is None else clearance - margin,
        "collided": bool(result is not None and result.collided),
        "collided_with": "" if result is None else result.collided_with,
        "touchdown_speed_mps": None if result is None else result.touchdown_speed,
        # the fastest contact with the ground or the deck after take-off, the landing's included:
        # a plan that dives into the ground and climbs out again is no collision, but a crash
        "contact_speed_max_mps": None
        if result is None
        else max((td.speed for td in result.touchdowns), default=None),
        "end_t": None if result is None else result.end_t,
        "land_command_t": None if result is None else result.land_command_t,
        "land_retries": None if result is None else result.land_retries,
        "failsafes": None if result is None else result.failsafes,
        "solves": None if result is None else len(result.solve_times),
        "solver_failures": None if result is None else result.solver_failures,
        "guard_brakes": None if result is None else result.guard_brakes,
        "final_phase": None if result is None or not result.phases else result.phases[-1][1],
    }


def _solve_stats(times: list[float]) -> dict[str, Any]:
    if not times:
        return {"solve_ms_p50": None, "solve_ms_max": None}
    ms = np.array(times) * 1e3
    return {"solve_ms_p50": float(np.percentile(ms, 50)), "solve_ms_max": float(ms.max())}
