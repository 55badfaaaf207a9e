"""The layers of ARCHITECTURE.md as import-linter contracts (pyproject.toml): kept by the code,
and broken by an upward import added on purpose to a copy of the package."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def lint_imports(tree: Path) -> subprocess.CompletedProcess[str]:
    """``lint-imports`` on the package under ``tree``, with the project's contracts."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    main = "from importlinter.cli import lint_imports_command as c; c()"  # = `lint-imports`
    cmd = [sys.executable, "-c", main, "--config", str(ROOT / "pyproject.toml"), "--no-cache"]
    return subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, timeout=300)


def test_the_package_keeps_every_layer_contract() -> None:
    run = lint_imports(ROOT)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "0 broken" in run.stdout


def test_an_upward_import_breaks_the_layers(tmp_path: Path) -> None:
    shutil.copytree(ROOT / "landerd", tmp_path / "landerd", ignore=shutil.ignore_patterns("*.pyc"))
    mission = tmp_path / "landerd" / "mission" / "machine.py"
    # lazy, inside a function: it still counts
    mission.write_text(
        mission.read_text() + "\n\ndef _upward() -> None:\n    import landerd.sim.runner\n"
    )
    run = lint_imports(tmp_path)
    assert run.returncode != 0, run.stdout
    assert "BROKEN" in run.stdout
    assert "landerd.mission.machine -> landerd.sim.runner" in run.stdout


def test_casadi_in_the_mission_breaks_its_contract(tmp_path: Path) -> None:
    shutil.copytree(ROOT / "landerd", tmp_path / "landerd", ignore=shutil.ignore_patterns("*.pyc"))
    arming = tmp_path / "landerd" / "mission" / "arming.py"
    arming.write_text(arming.read_text() + "\n\nimport casadi  # noqa: E402\n")
    run = lint_imports(tmp_path)
    assert run.returncode != 0, run.stdout
    assert "landerd.mission is not allowed to import casadi" in run.stdout
