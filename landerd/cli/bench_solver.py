"""``landerd bench solver``: the same closed-loop landing with each NMPC solver, side by side
(:mod:`landerd.bench.solver` flies it and says how it is measured).

Printed per solver: solve time min/p50/p95/p99/max in ms, QP/NLP iterations, failures (solves
whose answer was not usable), the final landing error (horizontal, drone to deck centre, at
first deck contact) and the closest approach to the obstacle minus r_safe (negative: the
safety margin was entered). ``--json`` prints one object, exactly
``{"solvers": {"<name>": {"solve_ms": {"p50", "p95", "p99", "max"}, "failures", "fpe_m",
"clearance_m"}}}`` (``fpe_m`` null when the drone did not land).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

DEFAULT_SOLVERS = "ipopt,rti"
DEFAULT_SCENARIO = "moving_obstacle"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--solvers",
        default=DEFAULT_SOLVERS,
        help=f"comma-separated solvers (ipopt, rti, sqp, fatrop; default {DEFAULT_SOLVERS})",
    )
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO, help="built-in name or YAML")
    parser.add_argument("--config", default=None, help="landerd configuration file")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="run each solve under SCHED_FIFO (as the daemon's worker should run), so that "
        "other processes on a busy machine do not preempt it; needs root or CAP_SYS_NICE",
    )


def main(args: argparse.Namespace) -> int:
    from landerd.bench.solver import realtime_available, run_solver
    from landerd.config import Config, ConfigError, load_config
    from landerd.controller.nmpc import SOLVERS
    from landerd.sim.scenario import resolve_scenarios

    names = [s.strip() for s in args.solvers.split(",") if s.strip()]
    unknown = [n for n in names if n not in SOLVERS]
    if not names or unknown:
        print(f"error: unknown solver(s) {unknown} (known: {', '.join(SOLVERS)})", file=sys.stderr)
        return 2
    try:
        config = load_config(args.config) if args.config else Config()
        (scenario,) = resolve_scenarios([args.scenario])
    except (ConfigError, ValueError, KeyError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    realtime = bool(args.realtime)
    if realtime and not realtime_available():
        print("warning: SCHED_FIFO not permitted; timing without --realtime", file=sys.stderr)
        realtime = False
    results = {name: run_solver(name, scenario, config, realtime) for name in names}
    if args.json:
        print(json.dumps({"solvers": {n: _json_entry(r) for n, r in results.items()}}))
    else:
        _print_table(scenario.name, results, realtime)
    return (
        0 if all(r["outcome"] == "landed" and r["failures"] == 0 for r in results.values()) else 1
    )


def _json_entry(r: dict[str, Any]) -> dict[str, Any]:
    t = r["solve_ms"]
    return {
        "solve_ms": {k: t[k] for k in ("p50", "p95", "p99", "max")},
        "failures": r["failures"],
        "fpe_m": r["fpe_m"],
        "clearance_m": r["clearance_m"],
    }


def _print_table(scenario: str, results: dict[str, dict[str, Any]], realtime: bool) -> None:
    sched = ", solves under SCHED_FIFO" if realtime else ""
    print(f"scenario {scenario}, nominal plant, one landing per solver{sched}")
    head = (
        f"{'solver':<8}{'min':>8}{'p50':>8}{'p95':>8}{'p99':>8}{'max':>8}  ms"
        f"{'iters':>7}{'fail':>6}{'outcome':>9}{'fpe mm':>8}{'clear mm':>9}{'slack':>8}"
    )
    print(head)

    def num(v: float | None, scale: float = 1.0, fmt: str = "8.3f") -> str:
        return format(v * scale, fmt) if v is not None else format("-", ">" + fmt.split(".")[0])

    for name, r in results.items():
        t = r["solve_ms"]
        print(
            f"{name:<8}{num(t['min'])}{num(t['p50'])}{num(t['p95'])}{num(t['p99'])}"
            f"{num(t['max'])}    {r['iterations_mean']:>7.1f}{r['failures']:>6}"
            f"{r['outcome']:>9}{num(r['fpe_m'], 1e3, '8.1f')}{num(r['clearance_m'], 1e3, '9.1f')}"
            f"{r['slack_max']:>8.3f}"
        )
    base = results.get("ipopt")
    if base and base["solve_ms"]["p50"]:
        for name, r in results.items():
            if name != "ipopt" and r["solve_ms"]["p50"]:
                ratio = base["solve_ms"]["p50"] / r["solve_ms"]["p50"]
                d_fpe = (
                    abs(r["fpe_m"] - base["fpe_m"]) * 1e3
                    if r["fpe_m"] is not None and base["fpe_m"] is not None
                    else None
                )
                extra = f", landing error differs by {d_fpe:.1f} mm" if d_fpe is not None else ""
                print(f"{name}: {ratio:.1f}x faster than ipopt at p50{extra}")
