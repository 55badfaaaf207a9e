"""``landerd bench landing``: each scenario N times in simulated time, a Table-I-like summary.

:mod:`landerd.bench.landing` flies the runs (seeds, ``--jobs``); this module reads the flags and
prints the table or the JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any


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
    from landerd.bench.landing import (
        PAPER_FPE_CM,
        extra_columns,
        run_bench,
        run_sitl_bench,
        summarise,
    )
    from landerd.bench.landing_table import format_table
    from landerd.config import Config, ConfigError, load_config
    from landerd.sim.progress import Progress
    from landerd.sim.scenario import resolve_scenarios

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
