"""``landerd bench fuzz [--inputs N] [--seed S] [--json]``: the long fuzz run per parser.

Runs the generators of :mod:`landerd.faults.fuzz` (the same ones the hypothesis tests in
tests/fuzz draw from) ``N`` times per parser and prints, per parser, the inputs, how many were
accepted, rejected by reason, the exceptions (must be 0) with the first few inputs that raised,
and the rate. Exit status 1 if any parser raised.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import random
import time
import traceback
import warnings
from collections import Counter
from typing import Any


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--inputs", type=int, default=100_000, help="inputs per parser")
    parser.add_argument("--seed", type=int, default=1, help="random seed (deterministic runs)")
    parser.add_argument(
        "--parser", action="append", choices=("vicon", "json_pose", "control"), help="only these"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run_fuzz(inputs: int, seed: int, parsers: list[str] | None = None) -> dict[str, Any]:
    import structlog

    from landerd.faults import fuzz

    # The receiver logs the first drop of each reason; keep the bench's output to its numbers.
    structlog.configure(
        wrapper_class=structlog.make_filtering_bound_logger(50), cache_logger_on_first_use=False
    )
    out: dict[str, Any] = {}
    # NaN/inf payloads make numpy warn; the outcome counts are what this bench reports.
    warnings.simplefilter("ignore", RuntimeWarning)
    for name in parsers or list(fuzz.TARGETS):
        rng = random.Random(f"{seed}:{name}")
        outcomes: Counter[str] = Counter()
        failures: list[dict[str, str]] = []
        t0 = time.perf_counter()
        if name == "control":
            asyncio.run(_control(inputs, rng, outcomes, failures))
        else:
            receiver = fuzz._Receiver()
            check = fuzz.check_vicon if name == "vicon" else fuzz.check_json_pose
            for _ in range(inputs):
                data = fuzz.draw(name, rng)
                try:
                    outcomes[check(data, receiver)] += 1
                except Exception as exc:
                    _failed(outcomes, failures, data, exc)
        elapsed = time.perf_counter() - t0
        rejected = {k.split(":", 1)[1]: v for k, v in sorted(outcomes.items()) if ":" in k}
        out[name] = {
            "inputs": inputs,
            "accepted": outcomes["accepted"],
            "rejected": rejected,
            "exceptions": outcomes["exception"],
            "first_failures": failures,
            "rate_per_s": round(inputs / elapsed, 1) if elapsed > 0 else None,
        }
    return out


async def _control(
    inputs: int, rng: random.Random, outcomes: Counter[str], failures: list[dict[str, str]]
) -> None:
    from landerd.faults import fuzz

    server = fuzz.control_server()
    for _ in range(inputs):
        line = fuzz.draw("control", rng)
        try:
            outcomes[await fuzz.check_control(line, server)] += 1
        except Exception as exc:
            _failed(outcomes, failures, line, exc)


def _failed(
    outcomes: Counter[str], failures: list[dict[str, str]], data: bytes, exc: Exception
) -> None:
    outcomes["exception"] += 1
    if len(failures) < 5:
        failures.append(
            {
                "input": repr(data[:200]),
                "error": f"{type(exc).__name__}: {exc}"[:300],
                "where": traceback.format_exception(exc)[-2].strip()[:300],
            }
        )


def main(args: argparse.Namespace) -> int:
    result = run_fuzz(args.inputs, args.seed, args.parser)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for name, r in result.items():
            print(
                f"{name:10s} inputs {r['inputs']:>8d}  accepted {r['accepted']:>7d}  "
                f"exceptions {r['exceptions']}  rate {r['rate_per_s']}/s"
            )
            for reason, n in r["rejected"].items():
                print(f"{'':10s}   rejected {reason:16s} {n:>8d}")
            for f in r["first_failures"]:
                print(f"{'':10s}   FAILED {f['error']}  on {f['input']}  at {f['where']}")
    return 1 if any(r["exceptions"] for r in result.values()) else 0
