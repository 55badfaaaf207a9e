"""``landerd bench landing``: each scenario N times in simulated time, a Table-I-like summary.

Run i of a scenario uses seed ``scenario.seed * 1000 + i`` (mocap noise, gusts, random paths),
so a table is reproducible. ``--jobs N`` spreads runs over N processes, each building its own
NMPC once (an Nmpc is built from configs only).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from typing import Any

import numpy as np

from landerd.config import Config, ConfigError, load_config, replace_in
from landerd.sim.progress import Progress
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
    parser.add_argument(
        "--timing",
        choices=("fixed", "measured"),
        default="fixed",
        help="setpoint delay: fixed 20 ms (reproducible) or each solve's own time, answers over "
        "the daemon's solve budget discarded (this machine's speed counts)",
    )
    parser.add_argument(
        "--autopilot",
        choices=("builtin", "ardupilot"),
        default="builtin",
        help="builtin: the ArduCopter stand-in in simulated time; ardupilot: each run through a "
        "real arducopter SITL on the wall clock (one at a time, in a loopback-only namespace)",
    )
    parser.add_argument(
        "--keep-flights", metavar="DIR", default=None, help="ardupilot: copy each flight file here"
    )
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--plot", metavar="DIR", default=None, help="also draw the FPE table beside the paper's"
    )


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
    if args.autopilot == "ardupilot":
        from landerd.sim.ardupilot_sitl import enter_sitl_namespace

        if args.plant != "truth" or args.jobs != 1 or args.solver is not None:
            print(
                "error: --autopilot ardupilot flies the truth plant, one run at a time, with the "
                "config's solver (--plant, --jobs, --solver do not apply)",
                file=sys.stderr,
            )
            return 2
        problem = enter_sitl_namespace("landerd bench landing --autopilot ardupilot")
        if problem:
            print(problem, file=sys.stderr)
            return 2
    progress = Progress(len(scenarios) * args.runs, enabled=sys.stderr.isatty())

    def advance(res: Any) -> None:
        progress.advance(res.scenario, res.landed)

    if args.autopilot == "ardupilot":
        results = run_sitl_bench(scenarios, args.runs, args.config, advance, args.keep_flights)
    else:
        results = run_bench(
            scenarios,
            args.runs,
            config,
            args.solver,
            args.plant,
            args.jobs,
            advance,
            timing=args.timing,
        )
    progress.close()
    summary = summarise(scenarios, results, config.controller.safety_margin)
    if args.json:
        print(json.dumps({"scenarios": summary}))
    else:
        name = args.solver or config.controller.solver
        print(format_table(summary, solver=name, extras=extra_columns(results)))
    if args.plot:
        from landerd.report.bench_chart import write_fpe_chart  # matplotlib only when asked

        chart = write_fpe_chart(summary, PAPER_FPE_CM, args.plot)
        print(f"chart: {chart}", file=sys.stderr if args.json else sys.stdout)
    return 0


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

    from landerd.sim.bench_sitl import run_sitl_landing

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


def format_table(
    rows: Sequence[dict[str, Any]],
    solver: str = "",
    extras: dict[str, dict[str, Any]] | None = None,
) -> str:
    """Table I of the paper (FPE) beside ours, with the extra columns."""

    def cm(v: float | None) -> str:
        return "-" if v is None else f"{100 * v:.1f}"

    def ms(v: float | None) -> str:
        return "-" if v is None else f"{v:.1f}"

    head = (
        f"{'scenario':<16} {'landed':>7} {'FPE cm mean':>11} {'std':>5} {'max':>5} "
        f"{'paper':>5} {'clear cm':>8} {'coll':>4} {'solve ms p50/p99/max':>20} "
        f"{'fails':>5} {'dur s':>6} {'retry':>5} {'late':>4} {'bad':>4} {'v_td':>5}  outcomes"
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
            f"{r['failsafes']:>5} {('-' if dur is None else f'{dur:.1f}'):>6} "
            f"{r.get('land_retries', 0):>5}"
            + _extra(extras.get(r["name"]) if extras else None)
            + f"  {_outcomes(r.get('outcomes', {}))}"
        )
    lines += _table_one(rows)
    lines.append(
        "FPE over landed runs; paper = Table I (Gazebo); clear = min distance to an obstacle "
        "surface minus the safety margin; dur = land command to touchdown; retry = 'land' asked "
        "again after an abort; late = solves over the daemon's budget (--timing measured); bad = "
        "unusable solves; v_td = touchdown m/s; outcomes = runs per outcome (landed: on the deck, "
        "mission LANDED, motors off). Scenario time starts when the autopilot is ready to arm."
    )
    return "\n".join(lines)


def _table_one(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The paper's own layout (static / moving x without / with obstacle), when all four ran."""
    fpe = {r["name"]: r["fpe_m"]["mean"] for r in rows}
    if not all(name in fpe for name in PAPER_FPE_CM):
        return []

    def cell(name: str) -> str:
        ours = "-" if fpe[name] is None else f"{100 * fpe[name]:.1f}"
        return f"{ours:>6} {PAPER_FPE_CM[name]:>6}"

    return [
        "",
        f"{'Table I, FPE cm':<18} {'static platform':^13}   {'moving 1 m/s':^13}",
        f"{'':<18} {'ours':>6} {'paper':>6}   {'ours':>6} {'paper':>6}",
        f"{'without obstacle':<18} {cell('static')}   {cell('moving')}",
        f"{'with obstacle':<18} {cell('static_obstacle')}   {cell('moving_obstacle')}",
        "",
    ]


def _outcomes(counts: dict[str, int]) -> str:
    return ", ".join(f"{name} {n}" for name, n in counts.items()) or "-"


def _extra(e: dict[str, Any] | None) -> str:
    if e is None:
        return ""
    td = "-" if e["touchdown"] is None else f"{e['touchdown']:.2f}"
    return f" {e['late']:>4} {e['failed']:>4} {td:>5}"
