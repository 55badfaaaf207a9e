"""Run ``landerd`` the way a user does: its own process, from this checkout."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_landerd(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    """``python -m landerd.cli ARGS`` with this checkout first on the path; output captured."""
    return subprocess.run(
        [sys.executable, "-m", "landerd.cli", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=timeout,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
