"""The solver bench (``landerd bench solver``): one closed-loop landing per NMPC solver.

Each solver flies the ``moving_obstacle`` scenario (a platform moving at 1 m/s, a pole on the
drone's path to it) on the nominal plant: the controller's own model with no mass or thrust
error, wind, noise, latency or motor lag, integrated with RK4 and driven with the NMPC's rotor
thrusts directly, so solvers are judged apart from model mismatch. The loop is the one control
step (``Pilot.prepare -> Nmpc.solve -> Pilot.finish``, via :func:`landerd.sim.runner.run_landing`)
on a simulated clock, with no compute delay. Solve times are wall time of ``Nmpc.solve`` (the
parameter packing and result unpacking included), measured on this machine: run it on an idle
core (``taskset -c 1``), or with ``--realtime`` (each solve under SCHED_FIFO, as the daemon's
worker should run) so that other processes do not preempt the solves being timed.

The command (:mod:`landerd.cli.bench_solver`) prints the figures of :func:`run_solver`.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class _Recorder:
    """An Nmpc that notes every answer it gives (the runner sees only the usable ones)."""

    nmpc: Any
    realtime: bool = False
    times: list[float] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)
    failures: int = 0
    slack_max: float = 0.0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.nmpc, name)

    def reset(self) -> None:
        self.nmpc.reset()

    def solve(self, problem: Any) -> Any:
        if self.realtime:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
            try:
                sol = self.nmpc.solve(problem)
            finally:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        else:
            sol = self.nmpc.solve(problem)
        self.times.append(sol.solve_time)
        self.iterations.append(sol.iterations)
        if not sol.usable:
            self.failures += 1
        elif np.isfinite(sol.slack_max):
            self.slack_max = max(self.slack_max, sol.slack_max)
        return sol


def realtime_available() -> bool:
    """Whether this process may switch itself to SCHED_FIFO."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (PermissionError, OSError, AttributeError):
        return False
    return True


def run_solver(name: str, scenario: Any, config: Any, realtime: bool = False) -> dict[str, Any]:
    """One landing with solver ``name``: its numbers as plain data."""
    from landerd.controller.nmpc import make_nmpc
    from landerd.sim.runner import run_landing

    built = time.perf_counter()
    rec = _Recorder(make_nmpc(config.vehicle, config.controller, name), realtime=realtime)
    build_s = time.perf_counter() - built
    result = run_landing(scenario, config=config, plant="nominal", nmpc=rec, compute_delay=0.0)
    ms = np.array(rec.times) * 1e3
    margin = config.controller.safety_margin
    clearance = None if result.min_clearance is None else result.min_clearance - margin
    return {
        "solve_ms": {
            "min": float(ms.min()) if ms.size else None,
            "p50": float(np.percentile(ms, 50)) if ms.size else None,
            "p95": float(np.percentile(ms, 95)) if ms.size else None,
            "p99": float(np.percentile(ms, 99)) if ms.size else None,
            "max": float(ms.max()) if ms.size else None,
        },
        "solves": int(ms.size),
        "iterations_mean": float(np.mean(rec.iterations)) if rec.iterations else 0.0,
        "iterations_max": int(max(rec.iterations)) if rec.iterations else 0,
        "failures": rec.failures,
        "outcome": result.outcome,
        "fpe_m": result.fpe,
        "clearance_m": clearance,
        "slack_max": rec.slack_max,
        "build_s": build_s,
    }
