"""``landerd sim [--json]``: one landing end to end, every part a real process on loopback.

:mod:`landerd.sim.flight` flies it (world + stand-in or SITL + VICON + the daemon process);
this module reads the flags and prints the result (``--json``: exactly one JSON object).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import signal
import sys
import tempfile
from pathlib import Path
from typing import Any


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="moving_obstacle", help="built-in name or YAML file")
    parser.add_argument("--seed", type=int, default=None, help="default: the scenario's")
    parser.add_argument(
        "--autopilot",
        choices=("builtin", "ardupilot"),
        default="builtin",
        help="builtin: the ArduCopter stand-in; ardupilot: a real arducopter SITL "
        "($ARDUPILOT_ARDUCOPTER) on the world's JSON physics",
    )
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object")
    parser.add_argument("--config", metavar="FILE", help="daemon config file (YAML) to start from")
    parser.add_argument("--socket", metavar="PATH", help="control socket (default: a temp path)")
    parser.add_argument("--log-dir", metavar="DIR", help="flight logs (default: a temp dir)")
    parser.add_argument(
        "--time-limit",
        type=float,
        default=None,
        help="s of flight after the operator's clock starts (default: the scenario's)",
    )
    parser.add_argument(
        "--ready-timeout", type=float, default=120.0, help="s for the daemon to become ready"
    )
    from landerd.config import FOXGLOVE_ADDRESS

    parser.add_argument(
        "--foxglove",
        nargs="?",
        const=FOXGLOVE_ADDRESS,
        metavar="[HOST:]PORT",
        help=f"the daemon serves the flight live to Foxglove (bare: {FOXGLOVE_ADDRESS})",
    )
    parser.add_argument(
        "--keep",
        action="store_true",
        help="keep the work directory (daemon config, output) with --log-dir",
    )


def main(args: argparse.Namespace) -> int:
    from landerd.config import ConfigError
    from landerd.sim.flight import Flight, say, starts_airborne
    from landerd.sim.scenario import resolve_scenarios

    try:
        scenario = resolve_scenarios([args.scenario])[0]
    except (ConfigError, ValueError, OSError) as exc:
        print(f"landerd sim: {exc}", file=sys.stderr)
        return 2
    if args.seed is not None:
        scenario = dataclasses.replace(scenario, seed=args.seed)
    if starts_airborne(scenario):
        print(
            f"landerd sim: {args.scenario}: drone.start: an airborne start (z "
            f"{scenario.drone.start[2]:g} m above the surface) is not flown by landerd sim (the "
            "daemon takes off from the ground); `landerd bench landing` flies it",
            file=sys.stderr,
        )
        return 2
    if args.autopilot == "ardupilot":
        from landerd.sim.ardupilot_sitl import enter_sitl_namespace

        problem = enter_sitl_namespace("landerd sim --autopilot ardupilot")
        if problem:
            print(problem, file=sys.stderr)
            return 2
    workdir = Path(tempfile.mkdtemp(prefix="landerd-sim-"))
    flight = Flight(_options(args), scenario, workdir)
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        result = flight.run()
    except KeyboardInterrupt:
        say("interrupted: stopping every child")
        return 130
    except (TimeoutError, RuntimeError, OSError) as exc:
        print(f"landerd sim: {exc}", file=sys.stderr)
        return 1
    finally:
        flight.close()
        signal.signal(signal.SIGTERM, previous)
    # the work directory holds the daemon's config and output (and, without --log-dir, the
    # flight file): kept unless the flights went elsewhere and this one landed
    if result.landed and args.log_dir is not None and not args.keep:
        shutil.rmtree(workdir, ignore_errors=True)
    elif not args.json:
        say(f"daemon config and output in {workdir}")
    if args.json:
        print(json.dumps(result.as_json()))
    else:
        print(format_result(result))
    return 0 if result.landed else 1


def _options(args: argparse.Namespace) -> Any:
    from landerd.sim.flight import FlightOptions

    names = [f.name for f in dataclasses.fields(FlightOptions)]
    return FlightOptions(**{name: getattr(args, name) for name in names})


def _raise_interrupt(*_a: object) -> None:
    raise KeyboardInterrupt


def format_result(result: Any) -> str:
    lines = [f"outcome    {result.outcome}   daemon landed {result.landed}"]
    lines.append("timeline   " + "  ".join(f"{t:6.2f}s {name}" for name, t in result.phases))
    fpe = "- (not landed)" if result.fpe_m is None else f"{100 * result.fpe_m:.1f} cm"
    mc = "-" if result.min_clearance_m is None else f"{100 * result.min_clearance_m:.1f} cm"
    lines.append(
        f"FPE        {fpe} (truth)   closest approach {mc}   collisions {result.collisions}"
    )
    solver = result.summary.get("solver", {})
    if solver:
        ms = solver.get("solve_ms", {})
        lines.append(
            f"solver     {','.join(solver.get('solver', []))}   answers {solver.get('answers_used')}"
            f"   solve ms p50 {_f(ms.get('p50'))} p99 {_f(ms.get('p99'))} max {_f(ms.get('max'))}"
            f"   over deadline {solver.get('over_deadline')}   failures {solver.get('solver_failures')}"
            f"   status {solver.get('status')}"
        )
    fs = result.summary.get("failsafes", {})
    if fs.get("count"):
        lines.append(f"failsafes  {fs.get('by_kind')}")
    tm = result.timing
    lines.append(
        f"timing     daemon tick jitter p99 {_ms(tm.get('jitter_p99'))}, VICON-to-setpoint "
        f"p50 {_ms(tm.get('latency_p50'))} p99 {_ms(tm.get('latency_p99'))}, "
        f"late ticks {tm.get('late_ticks')}; world behind the wall clock at most "
        f"{_ms(tm.get('world_lag_max'))}"
    )
    lines.append(f"mcap       {result.mcap}")
    return "\n".join(lines)


def _ms(v: Any) -> str:
    return "-" if v is None else f"{1e3 * float(v):.1f} ms"


def _f(v: Any) -> str:
    return "-" if v is None else f"{float(v):.1f}"
