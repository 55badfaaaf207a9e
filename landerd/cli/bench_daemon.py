"""``landerd bench daemon [--json]``: daemon tick jitter, latency and CPU on loopback
(:mod:`landerd.bench.daemon` does the measuring)."""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=float, default=20.0, help="s of measured flight")
    parser.add_argument("--rate", type=float, default=10.0, help="Hz, daemon.rate_hz")
    parser.add_argument("--vicon-rate", type=float, default=100.0, help="Hz of VICON frames")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--foxglove-clients",
        type=int,
        default=None,
        metavar="N",
        help="serve the Foxglove live view with N clients subscribed to every channel "
        "(0: the server on, nobody connected; default: the server off)",
    )


def main(args: argparse.Namespace) -> int:
    from landerd.bench.daemon import run_bench

    result = run_bench(args.duration, args.rate, args.vicon_rate, args.foxglove_clients)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for key, value in result.items():
            print(f"{key:32s} {value}")
    return 0
