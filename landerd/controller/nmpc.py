"""The NMPC-CBF controller: the OCP of :mod:`landerd.controller.ocp` behind one interface.

``make_nmpc(vehicle, controller)`` builds the solver named by ``controller.solver`` once; every
tick calls ``solve(problem)``, which never raises on a numerical failure or bad input but
returns a :class:`Solution` whose status says so, and warm-starts from its previous solution
shifted by one stage.

Solvers:
  ``ipopt``  the paper's: Ipopt (interior point, MUMPS) on the SX problem, exact Hessian.
  ``rti``    real-time iteration: one Gauss-Newton SQP step per tick on the condensed QP
             (see :mod:`landerd.controller.rti`); a cold start iterates to convergence first.
  ``sqp``    the same Gauss-Newton step iterated to convergence every tick (a reference for
             the RTI's accuracy, not for speed).
  ``fatrop`` fatrop (a structure-exploiting interior point method) on the same NLP.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod

import casadi as ca
import numpy as np

from landerd.config import ControllerConfig, VehicleConfig
from landerd.controller.model import make_model
from landerd.controller.ocp import Ocp
from landerd.controller.rti import CondensedRti
from landerd.types import NX, ControlProblem, Solution, SolveStatus

SOLVERS = ("ipopt", "rti", "sqp", "fatrop")
_DIVERGED = 1e4  # a Gauss-Newton step larger than this is divergence, not progress


class Nmpc(ABC):
    """One NMPC-CBF solver, built once from configs (a worker process can build its own)."""

    name: str

    def __init__(self, vehicle: VehicleConfig, controller: ControllerConfig) -> None:
        self.model = make_model(vehicle, controller)
        self.config = controller
        self.ocp = Ocp(self.model, controller)
        self.horizon_steps = controller.horizon_steps
        self.dt = controller.dt
        self._w: np.ndarray | None = None  # previous solution (the warm start)
        self._p = np.zeros(self.ocp.layout.np)
        self.last_error = ""  # why the last failed solve failed

    def reset(self) -> None:
        """Forget the warm start: the next solve starts cold."""
        self._w = None

    def solve(self, problem: ControlProblem) -> Solution:
        """Solve one tick's problem. Never raises: a failure is a status."""
        start = time.perf_counter()
        try:
            self.ocp.layout.pack(problem, self._p)
            self._set_floor(self.ocp.floor_of(problem.floor_z))
        except Exception as exc:  # wrong shapes or types: bad input, not a crash
            return self._failed(problem, start, SolveStatus.FAILED, f"bad problem: {exc}")
        if not math.isfinite(self._p.sum()):  # any NaN or inf makes the sum non-finite
            return self._failed(problem, start, SolveStatus.FAILED, "non-finite problem data")
        try:
            w, status, iterations = self._solve(self._p)
        except Exception as exc:  # a solver that throws must not take the loop with it
            self._w = None
            return self._failed(problem, start, SolveStatus.FAILED, str(exc))
        if not math.isfinite(w.sum()):
            status = SolveStatus.FAILED
        usable = status in (SolveStatus.OK, SolveStatus.MAX_ITER)
        self._w = w if usable else None
        x_pred, u_pred, slacks = self.ocp.unpack(w)
        return Solution(
            u0=u_pred[0],
            x_pred=x_pred,
            u_pred=u_pred,
            status=status,
            iterations=iterations,
            solve_time=time.perf_counter() - start,
            slack_max=max(0.0, float(slacks.max())) if slacks.size else 0.0,
            solver=self.name,
            box_slack=self._box_slack() if usable else 0.0,
        )

    def _box_slack(self) -> float:
        """How far the last plan is past its state boxes (only the RTI's soft QP relaxes them)."""
        return 0.0

    @abstractmethod
    def _set_floor(self, lower: np.ndarray) -> None:
        """This tick's lower bounds of the z entries ``ocp.floor_w``."""

    @abstractmethod
    def _solve(self, p: np.ndarray) -> tuple[np.ndarray, SolveStatus, int]:
        """(w, status, iterations) for the packed parameters ``p``."""

    def _guess(self, p: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The warm start: the previous solution shifted one stage, x_0 the measurement."""
        x0 = p[0:NX]
        if self._w is None:
            guess = self.ocp.initial_guess(x0)
            if out is not None:
                out[:] = guess
                guess = out
        else:
            guess = np.empty_like(self._w) if out is None else out
            self.ocp.shift(self._w, guess)
        guess[0:NX] = x0
        return guess

    def _failed(
        self, problem: ControlProblem, start: float, status: SolveStatus, reason: str
    ) -> Solution:
        n = self.horizon_steps
        try:
            x0 = np.asarray(problem.x0, dtype=float).ravel()
        except Exception:  # the input that failed may not even have a usable x0
            x0 = np.empty(0)
        x0 = x0 if x0.size == NX else np.full(NX, np.nan)
        hover = self.model.u_hover
        self.last_error = reason
        return Solution(
            u0=hover.copy(),
            x_pred=np.tile(x0, (n + 1, 1)),
            u_pred=np.tile(hover, (n, 1)),
            status=status,
            iterations=0,
            solve_time=time.perf_counter() - start,
            slack_max=math.nan,
            solver=self.name,
        )


class NlpsolNmpc(Nmpc):
    """Ipopt (or fatrop) on the full NLP, warm-started from the shifted previous solution."""

    _FATROP_SCALE = 1e-2  # fatrop converges more reliably on an objective of order one

    def __init__(self, vehicle: VehicleConfig, controller: ControllerConfig, plugin: str) -> None:
        super().__init__(vehicle, controller)
        self.name = plugin
        ocp = self.ocp
        nlp = {"x": ocp.w, "p": ocp.p, "f": ocp.f, "g": ocp.g}
        opts: dict = {"print_time": False, "error_on_fail": False}
        if plugin == "ipopt":
            opts["ipopt"] = {
                "print_level": 0,
                "sb": "yes",
                "max_iter": controller.max_iter,
                "tol": controller.tolerance,
                "linear_solver": "mumps",
            }
        elif plugin == "fatrop":
            # fatrop's structure detection wants the gaps as x_{k+1} - F(x_k, u_k)
            lay = ocp.layout
            stage_eq = [True] * NX + [False] * lay.nc
            sign = np.tile(np.r_[-np.ones(NX), np.ones(lay.nc)], lay.n)
            nlp = {**nlp, "g": ca.DM(sign) * ocp.g, "f": self._FATROP_SCALE * ocp.f}
            opts.update(structure_detection="auto", equality=stage_eq * lay.n)
            opts["fatrop"] = {
                "print_level": 0,
                "max_iter": controller.max_iter,
                "tol": controller.tolerance,
            }
        else:
            raise ValueError(f"unknown NLP solver {plugin!r}")
        self._solver = ca.nlpsol(f"nmpc_{plugin}", plugin, nlp, opts)
        self._lbw = ocp.lbw.copy()
        self._ubw = ocp.ubw.copy()

    def _set_floor(self, lower: np.ndarray) -> None:
        self._lbw[self.ocp.floor_w] = lower

    def _solve(self, p: np.ndarray) -> tuple[np.ndarray, SolveStatus, int]:
        self._lbw[0:NX] = p[0:NX]
        self._ubw[0:NX] = p[0:NX]
        res = self._solver(
            x0=self._guess(p),
            p=p,
            lbx=self._lbw,
            ubx=self._ubw,
            lbg=self.ocp.lbg,
            ubg=self.ocp.ubg,
        )
        stats = self._solver.stats()
        w = np.asarray(res["x"]).ravel()
        return w, _nlp_status(stats), int(stats.get("iter_count", 0) or 0)


def _nlp_status(stats: dict) -> SolveStatus:
    if stats.get("success"):
        return SolveStatus.OK
    text = str(stats.get("return_status", "")).lower()
    if "infeasib" in text:
        return SolveStatus.INFEASIBLE
    if "maximum" in text or "max_iter" in text or "acceptable" in text:
        return SolveStatus.MAX_ITER
    return SolveStatus.FAILED


class RtiNmpc(Nmpc):
    """Real-time iteration: one Gauss-Newton step per tick (``iterate=False``), or the same step
    iterated to convergence every tick (``iterate=True``, the ``sqp`` solver)."""

    def __init__(
        self, vehicle: VehicleConfig, controller: ControllerConfig, iterate: bool = False
    ) -> None:
        super().__init__(vehicle, controller)
        self.name = "sqp" if iterate else "rti"
        self._iterate = iterate
        self._rti = CondensedRti(self.ocp, compile_c=controller.codegen)
        self._p = self._rti.p  # pack straight into the linearisation's input buffer
        self._step_tol = controller.tolerance  # on max |step|

    def _solve(self, p: np.ndarray) -> tuple[np.ndarray, SolveStatus, int]:
        rti = self._rti
        cold = self._w is None
        self._guess(p, out=rti.wbar)
        if not (cold or self._iterate):
            return self._warm(rti)
        # converge with full Gauss-Newton steps (one converged solve, then RTI), within
        # controller.cold_start_budget: a start that has not converged by then is used as it is
        # (MAX_ITER) and the following ticks' steps carry on from it
        budget = self.config.cold_start_budget
        deadline = time.perf_counter() + budget if budget > 0 and not self._iterate else math.inf
        for it in range(1, self.config.max_iter + 1):
            w, ok, _ = rti.step()
            if not ok:
                return w, self._failure(), it
            change = float(np.abs(w - rti.wbar).max())
            if not change < _DIVERGED:  # also catches NaN
                return w, SolveStatus.FAILED, it
            rti.wbar[:] = w
            if change < self._step_tol:
                return w, SolveStatus.OK, it
            if time.perf_counter() > deadline:
                return w, SolveStatus.MAX_ITER, it
        return w, SolveStatus.MAX_ITER, self.config.max_iter

    def _warm(self, rti: CondensedRti) -> tuple[np.ndarray, SolveStatus, int]:
        """Up to ``controller.rti_steps`` Gauss-Newton steps from the shifted plan. A later step
        that fails or diverges is dropped and the last good one flies: an extra step may only
        refine the plan, never cost the tick its answer."""
        w, ok, _ = rti.step()
        if not ok:
            return w, self._failure(), 1
        steps = 1
        while steps < self.config.rti_steps:
            change = float(np.abs(w - rti.wbar).max())
            if change < self._step_tol:
                break
            box_slack = rti.box_slack
            rti.wbar[:] = w
            nxt, ok, _ = rti.step()
            if not (ok and float(np.abs(nxt - w).max()) < _DIVERGED):
                rti.box_slack = box_slack  # the plan that flies is the previous step's
                break
            w, steps = nxt, steps + 1
        return w, SolveStatus.OK, steps

    def _box_slack(self) -> float:
        return self._rti.box_slack

    def _set_floor(self, lower: np.ndarray) -> None:
        self._rti.set_floor(lower)

    def _failure(self) -> SolveStatus:
        return SolveStatus.INFEASIBLE if self._rti.infeasible else SolveStatus.FAILED


def make_nmpc(
    vehicle: VehicleConfig, controller: ControllerConfig, solver: str | None = None
) -> Nmpc:
    """Build the NMPC-CBF with the solver ``solver`` (default: ``controller.solver``)."""
    name = solver or controller.solver
    if name == "ipopt":
        return NlpsolNmpc(vehicle, controller, "ipopt")
    if name == "fatrop":
        return NlpsolNmpc(vehicle, controller, "fatrop")
    if name == "rti":
        return RtiNmpc(vehicle, controller)
    if name == "sqp":
        return RtiNmpc(vehicle, controller, iterate=True)
    raise ValueError(f"unknown solver {name!r} (known: {', '.join(SOLVERS)})")


__all__ = ["SOLVERS", "Nmpc", "make_nmpc"]
