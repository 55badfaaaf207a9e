"""``landerd report FLIGHT.mcap [--out DIR]``: figures, summary.json and summary.md of a flight."""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from landerd.report.layout import LAYOUT

# The Foxglove layout for the recorder's topics (3D scene with the horizon, plots, phase, log);
# a copy goes into every report directory.
FOXGLOVE_LAYOUT = LAYOUT


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("flight", help="a flight-*.mcap file (complete or torn)")
    parser.add_argument(
        "--out", metavar="DIR", default=None, help="output directory (default: FLIGHT-report/)"
    )
    parser.add_argument(
        "--fan-period",
        type=float,
        default=None,
        metavar="S",
        help="seconds between drawn horizons (default: about 60 over the flight, >= 0.5 s)",
    )


def default_out_dir(flight: Path) -> Path:
    return flight.with_name(flight.stem + "-report")


def main(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")  # no display needed, ever
    from landerd.report.figures import write_figures
    from landerd.report.load import FlightReadError, load_flight
    from landerd.report.summary import write_summary

    path = Path(args.flight)
    out = Path(args.out) if args.out else default_out_dir(path)
    try:
        flight = load_flight(path)
    except (FlightReadError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.fan_period is not None and args.fan_period <= 0:
        print("error: --fan-period must be > 0", file=sys.stderr)
        return 2
    summary = write_summary(flight, out)
    figures = write_figures(flight, out, args.fan_period)
    shutil.copyfile(FOXGLOVE_LAYOUT, out / FOXGLOVE_LAYOUT.name)
    fpe = summary["fpe_m"]
    print(
        f"{path.name}: {summary['outcome']}, "
        f"FPE {'-' if fpe is None else f'{100 * fpe:.2f} cm'}, "
        f"{summary['ticks']} ticks{'' if flight.read.complete else ' (torn file)'}"
    )
    print(
        f"wrote {out}/: summary.json, summary.md, {len(figures)} figures and "
        f"{FOXGLOVE_LAYOUT.name} (Foxglove: Layouts > Import from file)"
    )
    return 0
