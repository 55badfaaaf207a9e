"""``landerd bench landing``: each scenario N times in simulated time, a Table-I-like summary.

Run i of a scenario uses seed ``scenario.seed * 1000 + i`` (mocap noise, gusts, random paths),
so a table is reproducible. ``--jobs N`` spreads runs over N processes, each building its own
NMPC once (an Nmpc is built from configs only).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from typing import Any

import numpy as np

from landerd.config import Config, ConfigError, load_config
from landerd.sim.scenario import Scenario, resolve_scenarios

# Table I of the paper, Gazebo: FPE in cm.
PAPER_FPE_CM = {"static": 2.1, "static_obstacle": 3.4, "moving": 2.5, "moving_obstacle": 5.2}

_WORKER_NMPC: dict[str | None, Any] = {}  # one built solver per process and solver name


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenarios",
        nargs="+",
        default=["paper"],
        metavar="SPEC",
        help="paper (the four of Table I), all (every built-in), built-in names or YAML files",
    )
    parser.add_argument("--runs", type=int, default=10, help="runs per scenario (default 10)")
    parser.add_argument("--solver", default=None, help="NMPC solver (default: the config's)")
    parser.add_argument("--config", default=None, help="landerd configuration file")
    parser.add_argument("--plant", choices=("truth", "nominal"), default="truth")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def main(args: argparse.Namespace) -> int:
    try:
        config = load_config(args.config) if args.config else Config()
        scenarios = resolve_scenarios(args.scenarios)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.runs < 1 or args.jobs < 1:
        print("error: --runs and --jobs must be >= 1", file=sys.stderr)
        return 2
    progress = _Progress(len(scenarios) * args.runs, enabled=sys.stderr.isatty())
    results = run_bench(
        scenarios, args.runs, config, args.solver, args.plant, args.jobs, progress.advance
    )
    progress.close()
    summary = summarise(scenarios, results, config.controller.safety_margin)
    if args.json:
        print(json.dumps({"scenarios": summary}))
    else:
        print(format_table(summary, solver=args.solver or config.controller.solver))
    return 0


def run_bench(
    scenarios: Sequence[Scenario],
    runs: int,
    config: Config,
    solver: str | None = None,
    plant: str = "truth",
    jobs: int = 1,
    on_done: Callable[[Any], None] | None = None,
) -> dict[str, list[Any]]:
    """Every (scenario, run); returns the RunResults per scenario name, in seed order."""
    tasks = [
        (sc, sc.seed * 1000 + i, config, solver, plant) for sc in scenarios for i in range(runs)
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


def _run_one(sc: Scenario, seed: int, config: Config, solver: str | None, plant: str) -> Any:
    from landerd.controller.nmpc import make_nmpc
    from landerd.sim.runner import run_landing

    if solver not in _WORKER_NMPC:
        _WORKER_NMPC[solver] = make_nmpc(config.vehicle, config.controller, solver)
    return run_landing(sc, seed, config, nmpc=_WORKER_NMPC[solver], plant=plant)  # type: ignore[arg-type]


def summarise(
    scenarios: Sequence[Scenario], results: dict[str, list[Any]], margin: float
) -> list[dict[str, Any]]:
    """The JSON rows (the issue's exact keys), one per scenario."""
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
            }
        )
    return rows


def format_table(rows: Sequence[dict[str, Any]], solver: str = "") -> str:
    """Table I of the paper (FPE) beside ours, with the extra columns."""

    def cm(v: float | None) -> str:
        return "-" if v is None else f"{100 * v:.1f}"

    def ms(v: float | None) -> str:
        return "-" if v is None else f"{v:.1f}"

    head = (
        f"{'scenario':<16} {'landed':>7} {'FPE cm mean':>11} {'std':>5} {'max':>5} "
        f"{'paper':>5} {'clear cm':>8} {'coll':>4} {'solve ms p50/p99/max':>20} "
        f"{'fails':>5} {'dur s':>6}"
    )
    lines = [f"landing bench ({solver})" if solver else "landing bench", head, "-" * len(head)]
    for r in rows:
        f, s = r["fpe_m"], r["solve_ms"]
        paper = PAPER_FPE_CM.get(r["name"])
        solve = f"{ms(s['p50'])}/{ms(s['p99'])}/{ms(s['max'])}"
        dur = r["duration_s"]["mean"]
        lines.append(
            f"{r['name']:<16} {r['landed']:>3}/{r['runs']:<3} {cm(f['mean']):>11} "
            f"{cm(f['std']):>5} {cm(f['max']):>5} {('-' if paper is None else paper):>5} "
            f"{cm(r['min_clearance_m']):>8} {r['collisions']:>4} {solve:>20} "
            f"{r['failsafes']:>5} {('-' if dur is None else f'{dur:.1f}'):>6}"
        )
    lines.append(
        "FPE over landed runs; paper = Table I (Gazebo); clear = min distance to an obstacle "
        "surface minus the safety margin; dur = land command to touchdown."
    )
    return "\n".join(lines)


class _Progress:
    """A one-line progress bar on stderr (terminals only)."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.done, self.enabled = total, 0, enabled
        self.start = time.monotonic()
        self.failed = 0

    def advance(self, res: Any) -> None:
        self.done += 1
        self.failed += 0 if res.landed else 1
        if not self.enabled:
            return
        width = 30
        filled = int(width * self.done / self.total)
        elapsed = time.monotonic() - self.start
        sys.stderr.write(
            f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} "
            f"{res.scenario:<16} not landed: {self.failed}  {elapsed:5.0f} s"
        )
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()
