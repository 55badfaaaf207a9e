"""The NMPC-CBF optimal control problem of NMPC-Lander (section III), built once, symbolically.

Decision variables are stage-ordered, as structure-exploiting solvers (hpipm, fatrop) need:

    w = [x_0, v_0, x_1, v_1, ..., x_{N-1}, v_{N-1}, x_N],   v_k = [u_k (the model's 4 inputs), s_k]

``s_k`` is the slack of stage k's CBF rows (one per stage in the soft form, none in the hard
form). Constraints are stage-ordered as well: for each k the dynamics gap
``F(x_k, u_k) - x_{k+1} = 0`` (explicit Euler, the paper's discretisation), then one discrete
CBF row per obstacle slot,

    h(x_{k+1}) - (1 - gamma) h(x_k) + s_k >= 0,   h = (x - x_o)^2 + (y - y_o)^2 - r_safe^2.

x_{k+1} in the row is the Euler step of (x_k, u_k), so the row is written on stage k alone
(equal to the paper's on any plan that closes its gaps); that keeps each row inside one stage,
as the OCP-structured QP form requires. An unused slot (r_obs <= 0) turns its row into the
constant ``1 + s_k >= 0``. With ``controller.cbf_braking`` a > 0 the radius in h grows by the
distance to stop from the speed c closing on the pole's axis, ``r_safe + c^2 / (2 a)`` (see
:func:`_barrier`), so every state of the plan is one the drone can still stop from; a = 0 is
the paper's h.

Why soft: the CBF rows of the first stages are fixed, or nearly so, by the measured x_0 (row 0
entirely, rows 1-2 through the collective thrust only), so the hard form is infeasible whenever
the measurement already violates them (the issue measured 6.5 % of solves). The exact penalty
``slack_l1 * s + slack_l2 * s^2`` gives the hard solution whenever one exists (slack_l1 above
the multipliers) and the least violation otherwise. One slack per stage (an L-infinity
relaxation of the stage's rows) keeps the QP small. Stage k's weights are scaled by
``slack_decay^k`` (default 1: the penalty stays exact on every stage; at 0.5 a plan toward a
target beyond a pole went through it). A barrier the plan could not keep at the end of its
horizon (at speed toward a pole, the decay rate asks for more braking than the tilt bound and
the rate bound give) once took over the cost, and the plan spent every input at its bound
(thrust floor, full rates: a dive) on the last stages' slack; the braking radius keeps plans
from getting there.

State bounds are boxes on x_k, k >= 1, except where x_1 is fixed by x_0 (z, roll, pitch) or
only partly controllable (velocity): a bound there cannot change the answer, only make the
problem infeasible, so in the soft form x_1 keeps only its rate bounds — this is the soft tilt
bound of stage 1 (a penalty on a quantity no decision affects is a constant). The hard form
(``cbf: hard``, the paper's) also bounds the tilt of x_1.

Cost: sum_k ||x_k - x_ref,k||^2_Q + ||u_k - u_hover||^2_R + J_pos,k, plus the terminal
||x_N - x_ref,N||^2_Qt + J_pos,N, with J_pos,k = sum_i lambda_i (p_k,i - platform_k,i)^2 toward
the platform's *predicted* position at stage k, and u_hover the model's hover input with the
thrust error corrected (paper: m g / (4 thrust_scale) per rotor; loop: [m g / thrust_scale, 0,
0, 0]). The inputs and the derivative of the Euler step are the model's (``controller.model``,
see :mod:`landerd.controller.model`).

Everything that changes between ticks is in the parameter vector (see :class:`Layout`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from landerd.config import ControllerConfig
from landerd.controller.model import NP, ControllerModel
from landerd.types import NU, NX, ControlProblem

INF = np.inf


@dataclass(frozen=True)
class Layout:
    """Sizes and offsets of the decision vector ``w``, the constraints and the parameters ``P``.

    P = [x0 (12), x_ref ((N+1) x 12), platform ((N+1) x 3), obstacles (M x 3),
         surface_z (N+1), a_ext (3), thrust_scale, q (12), r (4), q_terminal (12), lambdas (3)]
    (matrices row-major, i.e. stage after stage).
    """

    n: int  # horizon N
    m: int  # obstacle slots
    ns: int  # slacks per stage
    nc: int  # path rows per stage

    @cached_property
    def nv(self) -> int:
        return NU + self.ns

    @cached_property
    def stage(self) -> int:
        return NX + self.nv

    @cached_property
    def nw(self) -> int:
        return self.n * self.stage + NX

    @cached_property
    def ng(self) -> int:
        return self.n * (NX + self.nc)

    def x_index(self, k: int) -> int:
        return k * self.stage

    def u_index(self, k: int) -> int:
        return k * self.stage + NX

    # parameter offsets
    @cached_property
    def p_x0(self) -> int:
        return 0

    @cached_property
    def p_xref(self) -> int:
        return NX

    @cached_property
    def p_platform(self) -> int:
        return self.p_xref + (self.n + 1) * NX

    @cached_property
    def p_obstacles(self) -> int:
        return self.p_platform + (self.n + 1) * 3

    @cached_property
    def p_surface(self) -> int:
        return self.p_obstacles + self.m * 3

    @cached_property
    def p_aext(self) -> int:
        return self.p_surface + self.n + 1

    @cached_property
    def p_thrust_scale(self) -> int:
        return self.p_aext + 3

    @cached_property
    def p_q(self) -> int:
        return self.p_thrust_scale + 1

    @cached_property
    def p_r(self) -> int:
        return self.p_q + NX

    @cached_property
    def p_qt(self) -> int:
        return self.p_r + NU

    @cached_property
    def p_lambdas(self) -> int:
        return self.p_qt + NX

    @cached_property
    def np(self) -> int:
        return self.p_lambdas + 3

    def pack(self, problem: ControlProblem, out: np.ndarray) -> None:
        """Write a problem into the preallocated parameter buffer ``out`` (no allocation)."""
        n1 = self.n + 1
        out[0:NX] = problem.x0
        out[self.p_xref : self.p_platform] = np.ravel(problem.x_ref)
        out[self.p_platform : self.p_obstacles] = np.ravel(problem.platform)
        if self.m:
            obs = np.asarray(problem.obstacles, dtype=float).reshape(-1, 3)
            k = min(len(obs), self.m)
            block = out[self.p_obstacles : self.p_surface].reshape(self.m, 3)
            block[:k] = obs[:k]
            block[k:] = (0.0, 0.0, -1.0)  # unused slots
        out[self.p_surface : self.p_surface + n1] = problem.surface_z
        out[self.p_aext : self.p_aext + 3] = problem.disturbance
        out[self.p_thrust_scale] = problem.thrust_scale
        w = problem.weights
        out[self.p_q : self.p_r] = w.q
        out[self.p_r : self.p_qt] = w.r
        out[self.p_qt : self.p_lambdas] = w.q_terminal
        out[self.p_lambdas : self.np] = w.lambdas


class Ocp:
    """The symbolic NLP ``min f(w, P) s.t. g(w, P) in [lbg, ubg], w in [lbw(P), ubw(P)]``."""

    def __init__(self, model: ControllerModel, config: ControllerConfig) -> None:
        self.model = model
        self.config = config
        m = config.max_obstacles
        soft = config.cbf == "soft"
        ns = 1 if soft else 0
        self.soft = soft
        self.layout = lay = Layout(n=config.horizon_steps, m=m, ns=ns, nc=m)
        n, dt = lay.n, config.dt
        b = config.bounds

        w = ca.SX.sym("w", lay.nw)
        p = ca.SX.sym("P", lay.np)
        self.w, self.p = w, p

        xs = [w[lay.x_index(k) : lay.x_index(k) + NX] for k in range(n + 1)]
        us = [w[lay.u_index(k) : lay.u_index(k) + NU] for k in range(n)]
        ss = [w[lay.u_index(k) + NU : lay.u_index(k) + lay.nv] for k in range(n)]

        def seg(start: int, size: int) -> ca.SX:
            return p[start : start + size]

        xref = [seg(lay.p_xref + k * NX, NX) for k in range(n + 1)]
        plat = [seg(lay.p_platform + k * 3, 3) for k in range(n + 1)]
        obstacles = [seg(lay.p_obstacles + j * 3, 3) for j in range(m)]
        surface = [p[lay.p_surface + k] for k in range(n + 1)]
        a_ext = seg(lay.p_aext, 3)
        tscale = p[lay.p_thrust_scale]
        q, r = seg(lay.p_q, NX), seg(lay.p_r, NU)
        qt, lam = seg(lay.p_qt, NX), seg(lay.p_lambdas, 3)
        u_hover = model.u_ref(tscale)

        f = 0
        g = []
        for k in range(n):
            x, u = xs[k], us[k]
            pk = ca.vertcat(a_ext, surface[k], tscale)
            dx = x - xref[k]
            du = u - u_hover
            dp = x[0:3] - plat[k]
            f += ca.dot(q * dx, dx) + ca.dot(r * du, du) + ca.dot(lam * dp, dp)
            if ns:
                wk = config.slack_decay**k
                f += wk * (
                    config.slack_l1 * ca.sum1(ss[k]) + config.slack_l2 * ca.dot(ss[k], ss[k])
                )
            xdot = model.shooting_dynamics(x, u, pk, dt)
            x_next = x + dt * xdot
            g.append(x_next - xs[k + 1])
            # path rows of stage k, all ">= 0"
            for ob in obstacles:
                r_safe = ob[2] + config.safety_margin + config.cbf_buffer
                h_now = _barrier(x, ob, r_safe, config.cbf_braking)
                h_next = _barrier(x_next, ob, r_safe, config.cbf_braking)
                active = ob[2] > 0
                row = active * (h_next - (1 - config.gamma) * h_now) + (1 - active)
                g.append(row + ss[k][0] if ns else row)
        dx = xs[n] - xref[n]
        dp = xs[n][0:3] - plat[n]
        f += ca.dot(qt * dx, dx) + ca.dot(lam * dp, dp)
        self.f = f
        self.g = ca.vertcat(*g)

        # constraint bounds (fixed)
        lbg, ubg = [], []
        for _k in range(n):
            lbg += [0.0] * NX + [0.0] * lay.nc
            ubg += [0.0] * NX + [INF] * lay.nc
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)

        # variable bounds: fixed template, x_0 filled in per tick
        lbw = np.full(lay.nw, -INF)
        ubw = np.full(lay.nw, INF)
        lbu, ubu = model.input_bounds(b)
        for k in range(n + 1):
            i = lay.x_index(k)
            if k >= 1:
                lbw[i + 9 : i + 12], ubw[i + 9 : i + 12] = -b.rate_max, b.rate_max
            if k >= 2 or (k == 1 and not soft):
                lbw[i + 6 : i + 8], ubw[i + 6 : i + 8] = -b.tilt_max, b.tilt_max
            if k >= 2:
                lbw[i + 2], ubw[i + 2] = b.z_min, b.z_max
                lbw[i + 3 : i + 6], ubw[i + 3 : i + 6] = -b.speed_max, b.speed_max
            if k < n:
                j = lay.u_index(k)
                lbw[j : j + NU], ubw[j : j + NU] = lbu, ubu
                lbw[j + NU : j + lay.nv] = 0.0
        self.lbw, self.ubw = lbw, ubw
        # the z entries a per-tick floor raises (ControlProblem.floor_z), and their stages
        self.floor_stages = np.arange(2, n + 1)
        self.floor_w = np.array([lay.x_index(k) + 2 for k in self.floor_stages], dtype=int)
        # index arrays of the plan inside w (one fancy-indexing copy each)
        self._x_idx = np.array(
            [np.arange(lay.x_index(k), lay.x_index(k) + NX) for k in range(n + 1)]
        )
        self._u_idx = np.array([np.arange(lay.u_index(k), lay.u_index(k) + NU) for k in range(n)])
        self._s_idx = np.array(
            [np.arange(lay.u_index(k) + NU, lay.u_index(k) + lay.nv) for k in range(n)], dtype=int
        ).reshape(n, ns)

    # ----------------------------------------------------------------------- helpers

    def lbw_sym(self) -> ca.SX:
        """Variable lower bounds as an expression of P (x_0 = the measurement)."""
        return self._bounds_sym(self.lbw)

    def ubw_sym(self) -> ca.SX:
        return self._bounds_sym(self.ubw)

    def _bounds_sym(self, template: np.ndarray) -> ca.SX:
        big = 1e8  # what hpipm substitutes for infinity anyway
        fixed = ca.DM(np.clip(template[NX:], -big, big))
        return ca.vertcat(self.p[0:NX], fixed)

    def floor_of(self, floor_z: np.ndarray | None) -> np.ndarray:
        """The per-tick lower bounds of ``floor_w``: the floor where it is above z_min."""
        template = self.lbw[self.floor_w]
        if floor_z is None:
            return template.copy()
        floor = np.asarray(floor_z, dtype=float).reshape(self.layout.n + 1)
        if np.any(np.isnan(floor)):
            raise ValueError("floor_z has NaN")
        return np.maximum(template, floor[self.floor_stages])

    def initial_guess(self, x0: np.ndarray) -> np.ndarray:
        """Hover at x0 over the whole horizon (the cold start)."""
        lay = self.layout
        w = np.zeros(lay.nw)
        hover = self.model.u_hover
        for k in range(lay.n + 1):
            i = lay.x_index(k)
            w[i : i + NX] = x0
            w[i + 9 : i + 12] = 0.0
            if k < lay.n:
                w[lay.u_index(k) : lay.u_index(k) + NU] = hover
        return w

    def shift(self, w: np.ndarray, out: np.ndarray) -> None:
        """The previous solution shifted by one stage (last stage repeated) into ``out``."""
        lay = self.layout
        s, nw = lay.stage, lay.nw
        out[: nw - s] = w[s:]
        out[nw - s : nw - NX] = w[nw - NX - lay.nv : nw - NX]
        out[nw - NX :] = w[nw - NX :]

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_pred (N+1, 12), u_pred (N, 4), slacks (N, ns)): copies out of w."""
        return w[self._x_idx], w[self._u_idx], w[self._s_idx]


def _barrier(x: ca.SX, ob: ca.SX, r_safe: ca.SX, braking: float) -> ca.SX:
    """h = d^2 - (r_safe + c^2 / (2 a))^2, c the speed toward the pole's axis, a = braking.

    With braking 0 it is the paper's h = d^2 - r_safe^2. Otherwise the radius a state must keep
    grows by the distance the drone needs to stop from its closing speed: the plan's 1 s horizon
    cannot see a braking manoeuvre that starts with a tilt reversal at the rate bound, so a plan
    that ended closing fast on a pole left the next plans nothing but the slack (or a thrust
    cut that dives). A state with h >= 0 can still stop short of r_safe.
    """
    rel = x[0:2] - ob[0:2]
    d2 = ca.sumsqr(rel)
    if braking <= 0:
        return d2 - r_safe**2
    closing = ca.fmax(0, -ca.dot(rel, x[3:5]) / ca.sqrt(d2 + 1e-6))
    reach = r_safe + closing**2 / (2 * braking)
    return d2 - reach**2


def stage_params(problem: ControlProblem, k: int) -> np.ndarray:
    """The model parameter vector of stage k (for plants and checks)."""
    out = np.zeros(NP)
    out[0:3] = problem.disturbance
    out[3] = problem.surface_z[k]
    out[4] = problem.thrust_scale
    return out
