"""``landerd bench faults [--json] [--flight NAME]``: the fault matrix, end to end.

Runs every row of :mod:`landerd.faults.matrix` against the real daemon process flying the
simulated world over loopback, and prints one row per fault. With ``--json`` exactly::

    {"faults": [{"name": str, "expected": str, "outcome": str, "ok": bool, "log_intact": bool}]}

Exit status 1 unless every row is ok with its log intact.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print the JSON object only")
    parser.add_argument(
        "--flight",
        action="append",
        choices=("descent", "link", "disk", "configs"),
        help="only these flights (default: all)",
    )
    parser.add_argument("--keep", metavar="DIR", help="keep the daemons' files under DIR")


def run_matrix(workdir: Path, flights: list[str] | None = None) -> list[dict]:
    from landerd.faults.matrix import FLIGHTS

    rows = []
    for name in flights or list(FLIGHTS):
        print(f"flight {name} ...", file=sys.stderr, flush=True)
        for row in FLIGHTS[name](workdir):
            rows.append(row.as_dict())
            state = "ok" if row.ok and row.log_intact else f"FAILED: {row.outcome}"
            print(f"  {row.name}: {state}", file=sys.stderr, flush=True)
    return rows


def main(args: argparse.Namespace) -> int:
    import structlog

    # stdout is the JSON only: in-process log lines (the garbage row's own decoding) go to stderr
    structlog.configure(logger_factory=structlog.PrintLoggerFactory(sys.stderr))
    if args.keep:
        workdir = Path(args.keep)
        workdir.mkdir(parents=True, exist_ok=True)
        rows = run_matrix(workdir, args.flight)
    else:
        with tempfile.TemporaryDirectory(prefix="landerd-faults-") as tmp:
            rows = run_matrix(Path(tmp), args.flight)
    if args.json:
        print(json.dumps({"faults": rows}, indent=2))
    else:
        for r in rows:
            mark = "ok " if r["ok"] and r["log_intact"] else "BAD"
            print(f"{mark} {r['name']:44s} log {'intact' if r['log_intact'] else 'NOT intact'}")
            print(f"    expected: {r['expected']}")
            print(f"    outcome:  {r['outcome']}")
    return 0 if all(r["ok"] and r["log_intact"] for r in rows) else 1
