"""``landerd log info FILE``: topics, message counts and time span of a flight file."""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, help="MCAP flight file (complete or torn)")
    parser.add_argument("--json", action="store_true", help="machine-readable output")


def main(args: argparse.Namespace) -> int:
    from landerd.io.mcap_files import ReadResult, iter_messages

    result = ReadResult()
    counts: Counter[str] = Counter()
    first = last = None
    try:
        for m in iter_messages(args.file, result=result):
            counts[m.topic] += 1
            first = m.log_time if first is None else min(first, m.log_time)
            last = m.log_time if last is None else max(last, m.log_time)
    except OSError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if result.header is None:
        print(f"error: {args.file}: not an MCAP file ({result.stopped_by})", file=sys.stderr)
        return 2
    duration = (last - first) / 1e9 if first is not None and last is not None else 0.0
    info = {
        "file": str(args.file),
        "complete": result.complete,
        "stopped_by": result.stopped_by,
        "messages": sum(counts.values()),
        "duration_s": round(duration, 3),
        "topics": dict(sorted(counts.items())),
    }
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    state = "complete" if result.complete else f"torn ({result.stopped_by})"
    print(f"{args.file}: {state}, {info['messages']} messages over {duration:.1f} s")
    for topic, n in info["topics"].items():
        print(f"  {topic:<28} {n:>8}")
    return 0
