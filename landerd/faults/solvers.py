"""A solver factory for fault injection: the real NMPC, failing or late on demand.

``python -m landerd.cli.faults_daemon run ...`` (``landerd run`` with this factory) builds the
normal NMPC in the worker process; before every solve it reads the file named by
``$LANDERD_FAULT_SOLVER`` (if set and present): ``fail`` returns a FAILED solution (as a
diverged solve does), ``slow`` answers only after ``$LANDERD_FAULT_SOLVER_DELAY`` s (default
1 s, past any tick deadline), anything else or no file solves normally. The file is the
switch the fault tests flip from outside the process; nothing else in the daemon changes.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from landerd.config import ControllerConfig, VehicleConfig
from landerd.types import ControlProblem, Solution, SolveStatus

ENV_SWITCH = "LANDERD_FAULT_SOLVER"
ENV_DELAY = "LANDERD_FAULT_SOLVER_DELAY"


class SwitchableNmpc:
    """Delegates to the real NMPC unless the switch file says otherwise."""

    def __init__(self, inner: Any, switch: Path | None, delay: float) -> None:
        self.inner = inner
        self.switch = switch
        self.delay = delay
        self.horizon_steps = inner.horizon_steps
        self.dt = inner.dt
        self.name = f"{inner.name}+switchable"

    def _mode(self) -> str:
        if self.switch is None:
            return ""
        try:
            return self.switch.read_text().strip()
        except OSError:
            return ""

    def solve(self, problem: ControlProblem) -> Solution:
        mode = self._mode()
        if mode == "fail":
            n = self.horizon_steps
            return Solution(
                np.full(4, np.nan),
                np.full((n + 1, 12), np.nan),
                np.full((n, 4), np.nan),
                SolveStatus.FAILED,
                0,
                0.0,
                solver=self.name,
            )
        if mode == "slow":
            time.sleep(self.delay)
        return self.inner.solve(problem)

    def reset(self) -> None:
        self.inner.reset()


def make_switchable_nmpc(vehicle: VehicleConfig, controller: ControllerConfig) -> SwitchableNmpc:
    from landerd.controller.nmpc import make_nmpc

    switch = os.environ.get(ENV_SWITCH)
    delay = float(os.environ.get(ENV_DELAY, "1.0"))
    return SwitchableNmpc(make_nmpc(vehicle, controller), Path(switch) if switch else None, delay)
