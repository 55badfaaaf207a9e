"""The solver worker: a real spawned process, real pipes, real SIGKILL.

Deadlines and hangs are exercised with a stand-in solver whose solve time is set by the problem
(``problem.t`` seconds of sleep, a negative ``t`` raises), because a real solve's duration is not
ours to choose; the real NMPC is exercised by ``test_real_nmpc_*``.
"""

from __future__ import annotations

import asyncio
import os
import signal
import time

import numpy as np
import pytest

from landerd.config import Config
from landerd.controller.model import make_model
from landerd.controller.worker import SolverWorker
from landerd.types import ControlProblem, Solution, SolveStatus
from tests.controller.weights import stage_weights

CFG = Config()
N = CFG.controller.horizon_steps
SLEEPY = "tests.controller.test_worker:make_sleepy_solver"


class SleepySolver:
    """Sleeps ``problem.t`` seconds, then answers with its own pid in ``iterations``."""

    name = "sleepy"

    def solve(self, problem: ControlProblem) -> Solution:
        if problem.t < 0:
            raise RuntimeError("asked to fail")
        time.sleep(problem.t)
        return Solution(
            u0=np.full(4, problem.x0[2]),
            x_pred=np.repeat(problem.x0[None, :], N + 1, axis=0),
            u_pred=np.zeros((N, 4)),
            status=SolveStatus.OK,
            iterations=os.getpid(),
            solve_time=problem.t,
            solver=self.name,
        )

    def reset(self) -> None:
        pass


def make_sleepy_solver(vehicle: object, controller: object) -> SleepySolver:
    return SleepySolver()


def make_broken_solver(vehicle: object, controller: object) -> SleepySolver:
    raise RuntimeError("cannot build")


def problem(t: float = 0.0, z: float = 1.0) -> ControlProblem:
    x0 = np.zeros(12)
    x0[2] = z
    c = CFG.controller
    return ControlProblem(
        t=t,
        x0=x0,
        x_ref=np.repeat(x0[None, :], N + 1, axis=0),
        platform=np.zeros((N + 1, 3)),
        obstacles=np.zeros((c.max_obstacles, 3)),
        weights=stage_weights(c),
        surface_z=np.zeros(N + 1),
        disturbance=np.zeros(3),
    )


@pytest.fixture
def worker():
    w = SolverWorker(CFG.vehicle, CFG.controller, factory=SLEEPY, hang_timeout=1.0)
    w.start()
    assert w.wait_ready(30.0)
    yield w
    w.close()


def wait_restarted(w: SolverWorker, timeout: float = 30.0) -> list[str]:
    kinds: list[str] = []
    end = time.monotonic() + timeout
    while time.monotonic() < end and not ("worker_restarted" in kinds and w.ready):
        kinds += [e.kind for e in w.check()]
        w.wait_ready(0.05) or time.sleep(0.05)
    kinds += [e.kind for e in w.check()]
    return kinds


def test_child_is_spawned_and_answers(worker: SolverWorker) -> None:
    assert worker._ctx.get_start_method() == "spawn"
    out = worker.solve_blocking(problem(0.0, z=2.5), timeout=5.0)
    assert out.reason == ""
    assert out.solution is not None
    assert out.solution.u0[0] == 2.5  # the problem we sent came back solved
    assert out.solution.iterations == worker.pid != os.getpid()
    assert worker.stats.answered == 1


def test_late_answer_is_discarded_and_counted(worker: SolverWorker) -> None:
    out = worker.solve_blocking(problem(0.4), timeout=0.05)
    assert out.solution is None and out.reason == "late"
    assert worker.stats.late == 1
    # The worker is still on it: the next tick does not queue behind it.
    assert worker.solve_blocking(problem(0.0), timeout=0.05).reason == "busy"
    time.sleep(0.5)
    out = worker.solve_blocking(problem(0.0, z=3.0), timeout=5.0)
    assert out.reason == "" and out.solution is not None and out.solution.u0[0] == 3.0
    assert worker.stats.discarded == 1  # the late answer arrived and was not used
    assert worker.stats.busy == 1


def test_solver_exception_is_an_error_not_a_death(worker: SolverWorker) -> None:
    pid = worker.pid
    out = worker.solve_blocking(problem(-1.0), timeout=5.0)
    assert out.solution is None and out.reason == "error"
    kinds = [e.kind for e in worker.check()]
    assert "solver_exception" in kinds
    assert worker.pid == pid and worker.ready
    assert worker.solve_blocking(problem(0.0), timeout=5.0).reason == ""


def test_sigkilled_worker_is_detected_and_restarted(worker: SolverWorker) -> None:
    old = worker.pid
    assert old is not None
    os.kill(old, signal.SIGKILL)
    time.sleep(0.2)
    kinds = wait_restarted(worker)
    assert "worker_died" in kinds and "worker_restarted" in kinds and "worker_ready" in kinds
    assert worker.pid != old
    assert worker.stats.deaths == 1 and worker.stats.restarts == 1
    out = worker.solve_blocking(problem(0.0), timeout=5.0)
    assert out.reason == "" and out.solution is not None
    assert out.solution.iterations == worker.pid


def test_sigkill_during_async_solve_returns_before_deadline(worker: SolverWorker) -> None:
    async def run() -> tuple[str, float]:
        worker.attach(asyncio.get_running_loop())
        loop = asyncio.get_running_loop()
        loop.call_later(0.1, os.kill, worker.pid, signal.SIGKILL)
        t0 = time.monotonic()
        out = await worker.solve(problem(5.0), deadline=t0 + 3.0)
        return out.reason, time.monotonic() - t0

    reason, took = asyncio.run(run())
    assert reason == "dead"
    assert took < 1.5  # EOF on the pipe wakes the tick; it does not wait for the deadline
    worker._loop = None  # that loop is closed; the next user attaches its own
    assert "worker_restarted" in wait_restarted(worker)


def test_async_solve_in_time_and_late(worker: SolverWorker) -> None:
    async def run() -> list[str]:
        reasons = []
        for t, budget in ((0.0, 2.0), (0.3, 0.05)):
            out = await worker.solve(problem(t), deadline=time.monotonic() + budget)
            reasons.append(out.reason)
        await asyncio.sleep(0.4)
        out = await worker.solve(problem(0.0), deadline=time.monotonic() + 2.0)
        reasons.append(out.reason)
        return reasons

    assert asyncio.run(run()) == ["", "late", ""]
    assert worker.stats.discarded == 1


def test_hung_worker_is_killed_and_replaced(worker: SolverWorker) -> None:
    old = worker.pid
    assert worker.solve_blocking(problem(30.0), timeout=0.05).reason == "late"
    time.sleep(1.2)  # hang_timeout = 1 s
    kinds = wait_restarted(worker)
    assert "worker_hung" in kinds and "worker_restarted" in kinds
    assert worker.pid != old and worker.stats.hangs == 1


def test_factory_failure_is_reported_and_retried_slowly() -> None:
    w = SolverWorker(
        CFG.vehicle, CFG.controller, factory="tests.controller.test_worker:make_broken_solver"
    )
    w.start()
    try:
        assert not w.wait_ready(10.0)
        kinds = [e.kind for e in w.check()]
        assert "worker_fatal" in kinds and "worker_died" in kinds
        assert w.solve_blocking(problem(0.0), timeout=0.1).reason in ("dead", "starting")
        # Respawns are at least a second apart: a broken build never spins the CPU. (Seen
        # times, not a count in a fixed window: on a loaded machine a respawn's imports alone
        # can take seconds, which only widens the gaps.)
        seen: list[float] = []
        end = time.monotonic() + 30.0
        while len(seen) < 3 and time.monotonic() < end:
            now = time.monotonic()
            seen += [now for e in w.check() if e.kind == "worker_restarted"]
            w.wait_ready(0.05)
        assert len(seen) == 3, seen
        assert min(np.diff(seen)) > 0.9
    finally:
        w.close()


def test_real_nmpc_solves_hover_in_worker() -> None:
    w = SolverWorker(CFG.vehicle, CFG.controller)
    w.start()
    try:
        assert w.wait_ready(120.0)
        out = w.solve_blocking(problem(0.0, z=1.0), timeout=10.0)
        assert out.reason == "" and out.solution is not None and out.solution.usable
        # the configured model's hover input (loop: m g and zero rate commands)
        hover = make_model(CFG.vehicle, CFG.controller).u_hover
        assert np.allclose(out.solution.u0, hover, rtol=0.1, atol=0.05)
        # A deadline no solve can meet: counted late, the next tick finds it busy or free.
        assert w.solve_blocking(problem(0.0, z=1.2), timeout=1e-5).reason == "late"
        assert w.stats.late == 1
    finally:
        w.close()
