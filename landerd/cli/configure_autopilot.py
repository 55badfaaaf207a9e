"""``landerd configure-autopilot``: set the ArduPilot parameters landerd needs, one line per
parameter (:mod:`landerd.io.autopilot_setup` says which and why)."""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mavlink", metavar="URL", help="overrides mavlink.url of the config")
    parser.add_argument("--config", metavar="FILE", help="landerd configuration (default: shipped)")
    parser.add_argument(
        "--no-extnav", action="store_true", help="leave the EKF sources, VISO and GPS alone"
    )
    parser.add_argument("--dry-run", action="store_true", help="read and report, change nothing")
    parser.add_argument(
        "--timeout", type=float, default=10.0, help="s to wait for the autopilot (default 10)"
    )


def main(args: argparse.Namespace) -> int:
    from landerd.config import ConfigError, load_config
    from landerd.io.autopilot_setup import configure, required_settings

    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        print(f"configure-autopilot: {exc}", file=sys.stderr)
        return 2
    link_cfg = cfg.mavlink
    if args.mavlink:
        link_cfg = dataclasses.replace(link_cfg, url=args.mavlink)
    # Never set a GPS origin from a configuration tool: outdoors it would move the EKF's origin.
    link_cfg = dataclasses.replace(link_cfg, send_origin=False)
    settings = required_settings(link_cfg.guid_timeout, extnav=not args.no_extnav)
    return asyncio.run(configure(link_cfg, settings, args.dry_run, args.timeout))
