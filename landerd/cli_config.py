"""``landerd check-config FILE``: validate a configuration file."""

from __future__ import annotations

import argparse
import sys

from landerd.config import ConfigError, load_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="YAML configuration file")


def main(args: argparse.Namespace) -> int:
    try:
        load_config(args.file)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.file}: ok")
    return 0
