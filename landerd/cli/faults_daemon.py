"""``python -m landerd.cli.faults_daemon run ...``: ``landerd run`` with the switchable solver.

The fault harness starts the daemon this way to make the solver fail or answer late on demand
(:mod:`landerd.faults.solvers`). ``landerd run`` itself has no option that names code to import:
the production daemon builds the solver the configuration asks for and nothing else.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from landerd.cli import run

FACTORY = "landerd.faults.solvers:make_switchable_nmpc"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m landerd.cli.faults_daemon", description=__doc__
    )
    sub = parser.add_subparsers(dest="command", required=True).add_parser("run")
    run.add_arguments(sub)
    return run.main(parser.parse_args(argv), worker_factory=FACTORY)


if __name__ == "__main__":
    sys.exit(main())
