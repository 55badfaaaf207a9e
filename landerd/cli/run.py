"""``landerd run``: the daemon in the foreground (systemd runs this), with flag overrides."""

from __future__ import annotations

import argparse
import sys

from landerd.config import FOXGLOVE_ADDRESS, Config
from landerd.controller.worker import DEFAULT_FACTORY


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="FILE", help="YAML configuration (default: shipped)")
    parser.add_argument("--mavlink", metavar="URL", help="overrides mavlink.url")
    parser.add_argument("--vicon-port", metavar="PORT", type=int, help="overrides vicon.port")
    parser.add_argument("--socket", metavar="PATH", help="overrides daemon.socket")
    parser.add_argument("--log-dir", metavar="DIR", help="overrides recorder.log_dir")
    parser.add_argument("--log-level", default="info", help="debug, info, warning, error")
    parser.add_argument(
        "--foxglove",
        nargs="?",
        const=FOXGLOVE_ADDRESS,
        metavar="[HOST:]PORT",
        help=f"serve the flight live to Foxglove (read-only; bare: {FOXGLOVE_ADDRESS})",
    )


def config_from_args(args: argparse.Namespace) -> Config:
    """The config file with the command-line overrides applied (and validated again)."""
    from landerd.config import ConfigError, config_from_dict, load_config, to_dict

    cfg = load_config(args.config)
    data = to_dict(cfg)
    for flag, (section, key) in {
        "mavlink": ("mavlink", "url"),
        "vicon_port": ("vicon", "port"),
        "socket": ("daemon", "socket"),
        "log_dir": ("recorder", "log_dir"),
    }.items():
        value = getattr(args, flag, None)
        if value is not None:
            data[section][key] = value
    if getattr(args, "foxglove", None) is not None:
        from landerd.io.foxglove_live import parse_address

        try:
            host, port = parse_address(args.foxglove)
        except ValueError as exc:
            raise ConfigError(None, "--foxglove", f"{args.foxglove!r}: {exc}") from None
        data["foxglove"].update(enabled=True, host=host, port=port)
    return config_from_dict(data, file=f"{args.config or 'default config'} (with flags)")


def main(args: argparse.Namespace, worker_factory: str = DEFAULT_FACTORY) -> int:
    """``landerd run``. ``worker_factory``: see :func:`landerd.daemon.serve`."""
    from landerd.config import DEFAULT_CONFIG, ConfigError
    from landerd.daemon import serve

    try:
        cfg = config_from_args(args)
        refusal = cfg.vicon.unauthenticated()
        if refusal:
            raise ConfigError(args.config or DEFAULT_CONFIG, "vicon.allowed_sources", refusal)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return serve(cfg, args.log_level, worker_factory)
