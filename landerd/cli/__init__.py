"""The ``landerd`` command line.

Every command is a module of this package that parses its arguments, calls into the layer
that does the work and prints the result; this file only knows their names. Each command
module exposes ``add_arguments(parser)`` and ``main(args) -> int`` and is imported only when
its command runs (``landerd status`` must not pay for CasADi).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

# (words, module, one-line help)
COMMANDS: list[tuple[tuple[str, ...], str, str]] = [
    (("check-config",), "landerd.cli.check_config", "validate a configuration file"),
    (("bench", "solver"), "landerd.cli.bench_solver", "closed-loop solver benchmark"),
    (("bench", "tracker"), "landerd.cli.bench_tracker", "platform predictor error, cv against ca"),
    (
        ("bench", "margin"),
        "landerd.cli.bench_margin",
        "the barrier buffer the measured tracking error asks, from a campaign's flights",
    ),
    (
        ("bench", "landing"),
        "landerd.cli.bench_landing",
        "landing accuracy in simulated time (Table I)",
    ),
    (
        ("log", "recover"),
        "landerd.cli.log_recover",
        "rewrite a torn MCAP flight file into a complete one",
    ),
    (
        ("log", "info"),
        "landerd.cli.log_info",
        "topics, message counts and time span of a flight file",
    ),
    (
        ("log", "play"),
        "landerd.cli.log_play",
        "replay a flight file to Foxglove at its own pace (--foxglove [HOST:]PORT, --speed X)",
    ),
    (
        ("identify",),
        "landerd.cli.identify",
        "fit hover throttle, thrust curve and the rate response from a flight log",
    ),
    (("run",), "landerd.cli.run", "run the daemon in the foreground (systemd runs this)"),
    (("arm",), "landerd.cli.ctl", "arm and take off to hold altitude (asks the running daemon)"),
    (("land",), "landerd.cli.ctl", "land on the platform (asks the running daemon)"),
    (("abort",), "landerd.cli.ctl", "abort: go around to hold altitude (asks the running daemon)"),
    (("status",), "landerd.cli.ctl", "the running daemon's state [--json]"),
    (
        ("bench", "daemon"),
        "landerd.cli.bench_daemon",
        "daemon tick jitter, latency and CPU on loopback",
    ),
    (
        ("configure-autopilot",),
        "landerd.cli.configure_autopilot",
        "set the ArduPilot parameters landerd needs (GUID_OPTIONS, angle boost, extnav)",
    ),
    (
        ("bench", "fuzz"),
        "landerd.cli.bench_fuzz",
        "fuzz the VICON, JSON pose and control-socket parsers (--inputs N per parser)",
    ),
    (
        ("bench", "faults"),
        "landerd.cli.bench_faults",
        "the fault matrix end to end against the real daemon [--json]",
    ),
    (
        ("sim-world",),
        "landerd.cli.sim_world",
        "simulated world + ArduCopter stand-in + VICON emitter, for `landerd run` elsewhere",
    ),
    (
        ("campaign", "replay"),
        "landerd.cli.campaign_replay",
        "re-fly one run of a campaign exactly into a flight file (OUT RUN)",
    ),
    (
        ("campaign",),
        "landerd.cli.campaign",
        "dispersed landings on every core or a Dask cluster, with a verdict (FILE; replay OUT RUN)",
    ),
    (("report",), "landerd.cli.report", "figures and a summary of a recorded flight (MCAP)"),
    (
        ("sim",),
        "landerd.cli.sim",
        "one landing end to end: world + stand-in + VICON + the daemon process [--json]",
    ),
]


def _load(module: str):
    return importlib.import_module(module)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # Build only the parser of the command asked for, so one command never imports another's deps.
    parser = _parser_for(argv)
    args = parser.parse_args(argv)
    try:
        return int(_load(args._module).main(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def _parser_for(argv: list[str]) -> argparse.ArgumentParser:
    words = [a for a in argv if not a.startswith("-")][:2]
    chosen = [c for c in COMMANDS if list(c[0]) == words[: len(c[0])]]
    if not chosen:
        return _names_only_parser()
    parser = argparse.ArgumentParser(prog="landerd")
    top = parser.add_subparsers(dest="command", required=True)
    cmd_words, module, help_text = chosen[0]
    sub = top.add_parser(cmd_words[0], help=help_text)
    if len(cmd_words) == 2:
        sub = sub.add_subparsers(dest="subcommand", required=True).add_parser(
            cmd_words[1], help=help_text
        )
    sub.set_defaults(_module=module)
    _load(module).add_arguments(sub)
    return parser


def _names_only_parser() -> argparse.ArgumentParser:
    """Lists every command without importing any of them (for --help and typos)."""
    parser = argparse.ArgumentParser(prog="landerd", description=__doc__.splitlines()[0])
    top = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    groups: dict[str, argparse._SubParsersAction] = {}
    singles = {c[0][0] for c in COMMANDS if len(c[0]) == 1}
    for words, _module, help_text in COMMANDS:
        if len(words) == 2 and words[0] in singles:
            continue  # e.g. `campaign replay`: the one-word command's own --help names it
        if len(words) == 1:
            top.add_parser(words[0], help=help_text)
        else:
            if words[0] not in groups:
                groups[words[0]] = top.add_parser(
                    words[0], help=f"{words[0]} commands"
                ).add_subparsers(dest="subcommand", metavar="WHAT", required=True)
            groups[words[0]].add_parser(words[1], help=help_text)
    return parser
