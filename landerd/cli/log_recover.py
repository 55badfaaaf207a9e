"""``landerd log recover FILE [-o OUT]``: rewrite a torn flight file into a complete one."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, help="MCAP flight file (e.g. left by a killed daemon)")
    parser.add_argument(
        "-o", "--output", type=Path, help="output file (default: FILE with .recovered.mcap)"
    )


def main(args: argparse.Namespace) -> int:
    from landerd.io.mcap_files import recover

    src: Path = args.file
    dst: Path = args.output or src.with_suffix(".recovered.mcap")
    try:
        report = recover(src, dst)
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    state = "was complete" if report.was_complete else f"was torn ({report.stopped_by})"
    print(f"{dst}: {report.messages} messages on {report.channels} channels; {src} {state}")
    return 0
