"""The "bad config files" row of ``landerd bench faults`` as an installed package runs it: no
source tree beside it, no pytest; its verdict and its "log intact" come from what it checked."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import landerd

pytestmark = pytest.mark.slow

_ROW = """
import json, sys
from pathlib import Path
from landerd.faults import matrix
(row,) = matrix.bad_configs(Path(sys.argv[1]))
print(json.dumps(row.as_dict()))
"""


def test_the_row_runs_from_an_installed_package(tmp_path: Path) -> None:
    site = tmp_path / "site"
    shutil.copytree(Path(landerd.__file__).parent, site / "landerd")  # the package alone
    env = {**os.environ, "PYTHONPATH": str(site)}
    proc = subprocess.run(
        [sys.executable, "-c", _ROW, str(tmp_path / "work")],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    row = json.loads(proc.stdout)
    assert row["ok"] and row["log_intact"], row
    assert "nothing started" in row["outcome"] and "PROBLEMS" not in row["outcome"]
