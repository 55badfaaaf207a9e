"""``landerd check-config FILE``: validate a configuration file."""

from __future__ import annotations

import argparse
import sys

from landerd.config import ConfigError, config_warnings, load_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="YAML configuration file")


def main(args: argparse.Namespace) -> int:
    try:
        cfg = load_config(args.file)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    warnings = config_warnings(cfg)
    for key, message in warnings:  # legal, and the daemon runs with it, but say so
        print(f"warning: {args.file}: {key}: {message}", file=sys.stderr)
    print(f"{args.file}: ok" + (f" ({len(warnings)} warning(s))" if warnings else ""))
    return 0
