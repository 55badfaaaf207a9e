"""``landerd campaign FILE [--runs N] [--engine local|dask] [--scheduler ADDRESS] [--workers N]
[--out DIR] [--json]`` and ``landerd campaign replay OUT RUN``.

The first flies the runs not yet in ``OUT/runs.jsonl`` (a rerun of the same command resumes),
then writes ``OUT/summary.json`` and the figures and prints the verdict (``--json``: the
summary alone on stdout). The progress bar goes to stderr on a terminal. Exit status: 0 when
every run was flown (whatever their outcomes), 2 for a bad campaign file or OUT or a
scheduler that cannot be reached, 130 on Ctrl-C (every finished run is kept).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from landerd.config import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="campaign file (YAML)")
    parser.add_argument("--runs", type=int, default=None, help="runs (default: the file's)")
    parser.add_argument(
        "--engine",
        choices=("local", "dask"),
        default=None,
        help="local: a Dask LocalCluster on this machine (default); dask: --scheduler's cluster",
    )
    parser.add_argument(
        "--scheduler", default=None, metavar="ADDRESS", help="Dask scheduler, tcp://host:8786"
    )
    parser.add_argument(
        "--workers", type=int, default=None, help="local worker processes (default: every core)"
    )
    parser.add_argument("--out", default=None, metavar="DIR", help="default: campaign-<name>/")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def main(args: argparse.Namespace) -> int:
    from landerd.io.logs import configure_logging

    configure_logging("warning", stream=sys.stderr)  # stdout is for the result (--json)
    from landerd.campaign.engine import run_campaign
    from landerd.campaign.figures import write_figures
    from landerd.campaign.spec import load_campaign
    from landerd.campaign.store import SUMMARY_FILE, RunStore, StoreError
    from landerd.campaign.verdict import format_verdict, verdict
    from landerd.sim.progress import Progress

    try:
        campaign = load_campaign(args.file)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    runs = args.runs if args.runs is not None else campaign.runs
    engine = args.engine or ("dask" if args.scheduler else "local")
    if runs < 1 or (args.workers is not None and args.workers < 1):
        print("error: --runs and --workers must be >= 1", file=sys.stderr)
        return 2
    if engine == "dask" and not args.scheduler:
        print("error: --engine dask needs --scheduler ADDRESS", file=sys.stderr)
        return 2
    if engine == "local" and args.scheduler:
        print("error: --scheduler is for --engine dask", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path(f"campaign-{campaign.name}")
    try:
        store = RunStore(out, campaign)
    except StoreError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    with store:
        todo = [i for i in range(runs) if i not in store.done()]
        progress = Progress(runs, enabled=sys.stderr.isatty(), already=runs - len(todo))

        def on_record(record: dict) -> None:
            store.append(record)
            progress.advance(record["scenario"], record["landed"])

        try:
            info = run_campaign(campaign, todo, on_record, engine, args.scheduler, args.workers)
        except KeyboardInterrupt:
            progress.close()
            print(
                f"interrupted: {len(store.first(runs))} of {runs} runs kept in {store.path}",
                file=sys.stderr,
            )
            return 130
        except (OSError, TimeoutError, ValueError) as exc:  # no scheduler, bad address
            progress.close()
            print(f"error: {exc} ({len(store.first(runs))} runs kept)", file=sys.stderr)
            return 2
        progress.close()
        records = store.first(runs)
    summary = verdict(records, info.engine, info.workers, time.perf_counter() - start)
    (out / SUMMARY_FILE).write_text(json.dumps(summary, indent=1))
    figures = write_figures(records, out)
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"campaign {campaign.name}: {out}/")
        print(format_verdict(summary))
        print("figures: " + ", ".join(p.name for p in figures))
    return 0
