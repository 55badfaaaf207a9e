"""``landerd campaign replay OUT RUN [--mcap FILE]``: re-fly one run into a flight file."""

from __future__ import annotations

import argparse
import json
import sys

from landerd.config import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", help="the campaign's OUT directory")
    parser.add_argument("run", type=int, help="run index")
    parser.add_argument("--mcap", default=None, help="flight file (default: OUT/run-NNNNN.mcap)")
    parser.add_argument("--json", action="store_true", help="print the replayed run's record")


def main(args: argparse.Namespace) -> int:
    from landerd.io.logs import configure_logging

    configure_logging("warning", stream=sys.stderr)  # stdout is for the result (--json)
    from landerd.campaign.replay import replay
    from landerd.campaign.store import StoreError

    if args.run < 0:
        print("error: RUN must be >= 0", file=sys.stderr)
        return 2
    try:
        path, record = replay(args.out, args.run, args.mcap)
    except (StoreError, ConfigError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({**record, "mcap": str(path)}))
        return 0
    fpe = record["fpe_m"]
    print(
        f"run {args.run} ({record['scenario']}): {record['outcome']}, "
        f"FPE {'-' if fpe is None else f'{100 * fpe:.2f} cm'}; flight file {path}"
    )
    return 0
