"""Real-time iteration (RTI) for the NMPC-CBF: one Gauss-Newton SQP step per tick.

Each tick linearises the OCP of :mod:`landerd.controller.ocp` at the previous plan shifted by one
stage (x_0 replaced by the measurement), solves the resulting QP and takes the full step. The
cost is a sum of squares in (x, u, s), so its Hessian is exact and diagonal; only the curvature
of the dynamics and of the CBF rows is dropped (Gauss-Newton).

The QP exploits the OCP's stage structure by condensing: with dx_0 = 0 the gaps give
dx_k = G_k [du; 1] (du = the stacked controls, 40 numbers; the last column of G_k is the affine
part), so the QP shrinks from 222 variables and 120 equalities to a dense 40-variable QP with
only inequalities, solved by DAQP (a dual active-set method: a few active-set changes per tick).

Three things keep it small:

* hard QP first. With the exact penalty the soft QP's solution has zero slack whenever the hard
  QP is feasible, so the hard QP (no slack columns, no active slack bounds) is solved first and
  the soft one (40 + N variables) only when the hard one is infeasible.
* constraint screening. Only the state-box rows near their bound at the linearisation point go
  to DAQP; every left-out row is checked at the answer and added back if violated (an answer
  that satisfies the left-out rows solves the full QP, whose feasible set is a subset).
* stage 0's CBF rows depend on x_0 alone: they are checked, not solved for.

The soft QP relaxes the state boxes too, by slacks of their own, one per kind of box (height,
speed, tilt, rate: an L-infinity relaxation of each over the horizon, the barrier's exact
penalty; they live in the QP only, never in w). One slack for all of them let a speed the plan
could not avoid exceeding loosen the height floor by as much, and plans dove 1.4 m below it in
a fast chase (envelope run 728). A measured
state already past a box (a gust, the lagged loop overshooting speed_max in a fast chase) made
the hard boxes infeasible whatever the controls: the solver answered nothing tick after tick
and the hover fallback flew on (campaign collisions). With the exact penalty the relaxed QP
gives the hard answer whenever one exists; a barrier's slack never loosens a box.

Why not hpipm: the blasfeo that CasADi's wheel ships is the generic C build (no AVX), measured
here at about 90 us per interior-point iteration on this OCP, so ~1 ms per QP.

A cold start (first tick, after reset, after a failure) iterates the same step until the step is
small (full-step SQP), i.e. RTI starts from one converged solve as the issue's prototype did.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import daqp
import numpy as np

from landerd.controller.codegen import compiled
from landerd.controller.ocp import Ocp
from landerd.types import NU, NX

_BIG = 1e30  # DAQP's infinity
_FEAS_TOL = 1e-7  # a screened-out row violated by more than this is added back
_SCREEN = 0.25  # box rows within this fraction of their half-width of a bound are kept
_SETTINGS = {"iter_limit": 500, "primal_tol": 1e-7}
# the box slack each state entry's box takes: height, speed, tilt, rate (yaw has no box)
_BOX_KIND = {2: 0, 3: 1, 4: 1, 5: 1, 6: 2, 7: 2, 9: 3, 10: 3, 11: 3}
_NKIND = 4
_DAQP_OPTIMAL = 1
_DAQP_INFEASIBLE = -1

QpSolve = Callable[[np.ndarray], tuple[np.ndarray, bool, int]]


class CondensedRti:
    """The linearise-condense-solve step. Callers fill :attr:`wbar` (linearisation point, x_0 =
    the measurement) and :attr:`p` (packed parameters), then call :meth:`step`."""

    def __init__(self, ocp: Ocp, compile_c: bool = True) -> None:
        self.ocp = ocp
        lay = ocp.layout
        n, m = lay.n, lay.m
        self.n, self.m = n, m
        self.soft = lay.ns > 0
        self.nu = nu = n * NU
        w, p = ocp.w, ocp.p

        # --- one function for every derivative the QP needs
        jac_g = ca.jacobian(ocp.g, w)
        grad_f = ca.gradient(ocp.f, w)
        hess_f = ca.diag(ca.hessian(ocp.f, w)[0])  # the cost is separable: diagonal Hessian
        rows_per_stage = NX + lay.nc
        out = []
        for k in range(n):
            r0 = k * rows_per_stage
            xi, ui = lay.x_index(k), lay.u_index(k)
            out += [ca.vec(jac_g[r0 : r0 + NX, xi : xi + NX].T)]  # A_k, row-major
            out += [ca.vec(jac_g[r0 : r0 + NX, ui : ui + NU].T)]  # B_k
            out += [ocp.g[r0 : r0 + NX]]  # gap_k
            if m:
                out += [ca.vec(jac_g[r0 + NX : r0 + NX + m, xi : xi + NX].T)]  # C_k
                out += [ocp.g[r0 + NX : r0 + NX + m]]  # CBF rows (slack included)
        out += [grad_f, hess_f]
        self.linearise = ca.Function("rti_linearise", [w, p], [ca.densify(ca.vertcat(*out))])
        self.compiled = False
        if compile_c:
            self.linearise, self.compiled = compiled(self.linearise)
        self._per = NX * NX + NX * NU + NX + m * NX + m
        # zero-copy evaluation: the function reads and writes these arrays in place
        self.wbar = np.zeros(lay.nw)
        self.p = np.zeros(lay.np)
        self.lin = np.zeros(n * self._per + 2 * lay.nw)
        self._buf, self._eval = self.linearise.buffer()
        self._buf.set_arg(0, memoryview(self.wbar))
        self._buf.set_arg(1, memoryview(self.p))
        self._buf.set_res(0, memoryview(self.lin))

        # --- indices into w
        self._u_w = np.concatenate(
            [np.arange(lay.u_index(k), lay.u_index(k) + NU) for k in range(n)]
        )
        self._s_w = (
            np.array([lay.u_index(k) + NU for k in range(n)], dtype=int) if self.soft else None
        )
        self._x1_w = np.concatenate(
            [np.arange(lay.x_index(k), lay.x_index(k) + NX) for k in range(1, n + 1)]
        )
        lbw, ubw = ocp.lbw, ocp.ubw
        self._lbu0 = np.clip(lbw[self._u_w], -_BIG, _BIG)
        self._ubu0 = np.clip(ubw[self._u_w], -_BIG, _BIG)

        # --- rows: the state boxes of x_1..x_N, then the CBF rows (stage-major)
        box = [
            (k, i)
            for k in range(1, n + 1)
            for i in range(NX)
            if np.isfinite(lbw[lay.x_index(k) + i]) or np.isfinite(ubw[lay.x_index(k) + i])
        ]
        box_k = np.array([k for k, _ in box], dtype=int)
        box_i = np.array([i for _, i in box], dtype=int)
        self._box_w = np.array([lay.x_index(k) + i for k, i in box], dtype=int)
        self._box_flat = (box_k - 1) * NX + box_i  # rows of the stacked G_1..G_N
        self.nbox = nbox = len(box)
        self._lb_box = np.clip(lbw[self._box_w], -_BIG, _BIG)
        self._lb_tick = self._lb_box.copy()  # with this tick's floor (set_floor)
        where = {int(wi): j for j, wi in enumerate(self._box_w)}
        self._floor_rows = np.array([where[int(wi)] for wi in ocp.floor_w], dtype=int)
        self._ub_box = np.clip(ubw[self._box_w], -_BIG, _BIG)
        half = 0.5 * (ubw[self._box_w] - lbw[self._box_w])
        self._box_margin = _SCREEN * np.where(np.isfinite(half), half, 1.0)
        self._slot_radius = np.array([lay.p_obstacles + 3 * j + 2 for j in range(m)], dtype=int)
        self._row_sets: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

        # --- buffers
        self.gamma = np.zeros((n + 1, NX, nu + 1))  # dx_k = gamma[k] [du; 1]
        self.a_aug = np.zeros((nbox + n * m, nu + 1))  # [row coefficients | affine part]
        self.lba = np.zeros(nbox + n * m)  # lower bounds of the rows, without any slack
        self.uba = np.full(nbox + n * m, _BIG)
        self.hu = np.zeros((nu, nu))
        self.gu = np.zeros(nu)
        self._du1 = np.ones(nu + 1)
        self._diag = np.diag_indices(nu)
        self.infeasible = False  # the last step failed because its QP has no feasible point
        self.box_slack = 0.0  # how far the last step's plan is past its state boxes
        self._box_kind = np.array([_BOX_KIND[i] for i in box_i], dtype=int)
        # per kind (height first): the height box's slack costs height_slack_scale times more
        scale = np.array([ocp.config.height_slack_scale, 1.0, 1.0, 1.0])
        self._box_l1 = ocp.config.slack_l1 * scale
        self._box_l2 = ocp.config.slack_l2 * scale
        # views into the linearisation's output and the condensing buffer, made once
        per, lin, nw = self._per, self.lin, lay.nw
        stages = lin[: n * per].reshape(n, per)
        o = NX * NX
        a_mats = stages[:, :o].reshape(n, NX, NX)
        b_mats = stages[:, o : o + NX * NU].reshape(n, NX, NU)
        o += NX * NU
        gaps = stages[:, o : o + NX]
        o += NX
        self._c_mats = stages[:, o : o + m * NX].reshape(n, m, NX)
        self._c_vals = stages[:, o + m * NX : o + m * NX + m]
        self._grad = lin[n * per : n * per + nw]
        self._hdiag = lin[n * per + nw :]
        gam = self.gamma
        self._loop = [
            (
                a_mats[k],
                gam[k],
                gam[k + 1],
                b_mats[k],
                gam[k + 1, :, k * NU : (k + 1) * NU],
                gaps[k],
                gam[k + 1, :, nu],
            )
            for k in range(n)
        ]

    # ------------------------------------------------------------------------ step

    def step(self) -> tuple[np.ndarray, bool, int]:
        """One Gauss-Newton step from :attr:`wbar`: (new w, ok, QP active-set iterations)."""
        n, m, nu, nbox = self.n, self.m, self.nu, self.nbox
        wbar = self.wbar
        self._eval()
        grad, hdiag, c_mats, c_vals = self._grad, self._hdiag, self._c_mats, self._c_vals

        # condense: dx_{k+1} = A_k dx_k + B_k du_k + gap_k, dx_0 = 0 (views made once)
        for a_k, g_k, g_next, b_k, b_slot, gap_k, gap_slot in self._loop:
            np.matmul(a_k, g_k, out=g_next)
            b_slot[...] = b_k  # A_k G_k is zero there
            gap_slot += gap_k
        gam = self.gamma
        big = gam[1:].reshape(n * NX, nu + 1)  # stages 1..N stacked (a view)
        hx = hdiag[self._x1_w]
        k_mat = big.T @ (hx[:, None] * big)  # [G' h G, G' h e]
        hu, gu = self.hu, self.gu
        hu[:] = k_mat[:nu, :nu]
        hu[self._diag] += hdiag[self._u_w]
        np.matmul(grad[self._x1_w], big[:, :nu], out=gu)
        gu += k_mat[:nu, nu] + grad[self._u_w]

        # rows: state boxes are rows of G; CBF rows are C_k G_k
        a_aug = self.a_aug
        np.take(big, self._box_flat, axis=0, out=a_aug[:nbox])
        xb = wbar[self._box_w] + a_aug[:nbox, nu]
        np.subtract(self._lb_tick, xb, out=self.lba[:nbox])
        np.subtract(self._ub_box, xb, out=self.uba[:nbox])
        s_bar = wbar[self._s_w] if self.soft else np.zeros(n)
        if m:
            np.matmul(c_mats, gam[:n], out=a_aug[nbox:].reshape(n, m, nu + 1))
            # c_vals includes the current slack s_bar: the rows without it
            self.lba[nbox:] = (s_bar[:, None] - c_vals).ravel() - a_aug[nbox:, nu]
        lbu = self._lbu0 - wbar[self._u_w]
        ubu = self._ubu0 - wbar[self._u_w]

        rows0, rows_hard, rows_all = self._rows()
        du, ds, ok, iterations = None, None, False, 0
        self.box_slack = 0.0
        # hard form with stage 0's rows violated: infeasible whatever the controls (the paper's)
        self.infeasible = not self.soft and not np.all(self.lba[rows0] <= 1e-9)
        # stage 0's CBF rows: fixed by x_0; if they hold, the hard QP decides. After a tick that
        # needed slack the soft QP goes first (the hard one is likely still infeasible, and
        # finding that out costs a solve); its slack is zero again once the hard one is feasible.
        if np.all(self.lba[rows0] <= 1e-9) and not (self.soft and s_bar.max() > 1e-9):
            du, ok, iterations = self._screened(rows_hard, self._hard_qp(lbu, ubu))
            ds = -s_bar  # the slacks go to zero
        if not ok and self.soft:
            solve = self._soft_qp(lbu, ubu, s_bar, hdiag, grad)
            x, ok, it = self._screened(rows_all, solve, soft_boxes=True)
            iterations += it
            du, ds = x[:nu], x[nu : nu + n]
            self.box_slack = max(0.0, float(x[nu + n :].max())) if ok else 0.0
        if du is None:
            return wbar.copy(), False, iterations
        w = wbar.copy()
        w[self._u_w] += du
        if self.soft:
            w[self._s_w] += ds
        du1 = self._du1
        du1[:nu] = du
        w[self._x1_w] += big @ du1
        return w, ok, iterations

    def set_floor(self, lower: np.ndarray) -> None:
        """This tick's lower bounds of z at stages 2..N (Ocp.floor_of)."""
        self._lb_tick[self._floor_rows] = np.clip(lower, -_BIG, _BIG)

    # ----------------------------------------------------------------- the QPs

    def _rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CBF rows of the used obstacle slots: (stage 0, stages 1.., all), cached per mask."""
        mask = self.p[self._slot_radius] > 0.0
        key = mask.tobytes()
        sets = self._row_sets.get(key)
        if sets is None:
            slots = np.flatnonzero(mask)
            cbf = self.nbox + (np.arange(self.n)[:, None] * self.m + slots[None, :])
            sets = (cbf[0].copy(), cbf[1:].ravel(), cbf.ravel())
            self._row_sets[key] = sets
        return sets

    def _hard_qp(self, lbu: np.ndarray, ubu: np.ndarray) -> QpSolve:
        def solve(rows: np.ndarray) -> tuple[np.ndarray, bool, int]:
            lower = np.concatenate((lbu, self.lba[rows]))
            upper = np.concatenate((ubu, self.uba[rows]))
            return self._daqp(self.hu, self.gu, self.a_aug[rows, : self.nu], upper, lower)

        return solve

    def _soft_qp(
        self,
        lbu: np.ndarray,
        ubu: np.ndarray,
        s_bar: np.ndarray,
        hdiag: np.ndarray,
        grad: np.ndarray,
    ) -> QpSolve:
        """The soft QP in [du; ds; sb]: CBF row (k, j) gets the slack of stage k; each box row
        splits into its two sides, each relaxed by the box slack of its kind (sb, 4 of them)."""
        n, nu, nbox, m = self.n, self.nu, self.nbox, self.m
        nz = nu + n + _NKIND
        h = np.zeros((nz, nz))
        h[:nu, :nu] = self.hu
        h[np.arange(nu, nu + n), np.arange(nu, nu + n)] = hdiag[self._s_w]
        sb = np.arange(nu + n, nz)
        h[sb, sb] = 2.0 * self._box_l2
        g = np.concatenate((self.gu, grad[self._s_w], self._box_l1))
        lbz = np.concatenate((lbu, -s_bar, np.zeros(_NKIND)))  # s = s_bar + ds >= 0, sb >= 0
        ubz = np.concatenate((ubu, np.full(n + _NKIND, _BIG)))
        kind = self._box_kind
        stage_of_cbf = np.repeat(np.arange(n), m)
        shift = np.repeat(s_bar, m)

        def solve(rows: np.ndarray) -> tuple[np.ndarray, bool, int]:
            box, cbf = rows[rows < nbox], rows[rows >= nbox]
            nb = box.size
            ordered = np.concatenate((box, box, cbf))
            a = np.zeros((ordered.size, nz))
            a[:, :nu] = self.a_aug[ordered, :nu]
            column = nu + n + kind[box]
            a[np.arange(nb), column] = 1.0  # lower side: x + sb >= lb
            a[np.arange(nb, 2 * nb), column] = -1.0  # upper side: x - sb <= ub
            a[np.arange(2 * nb, ordered.size), nu + stage_of_cbf[cbf - nbox]] = 1.0
            lower = np.concatenate(
                (self.lba[box], np.full(nb, -_BIG), self.lba[cbf] - shift[cbf - nbox])
            )
            upper = np.concatenate((np.full(nb, _BIG), self.uba[box], self.uba[cbf]))
            return self._daqp(h, g, a, np.concatenate((ubz, upper)), np.concatenate((lbz, lower)))

        return solve

    def _screened(
        self, rows_always: np.ndarray, solve: QpSolve, soft_boxes: bool = False
    ) -> tuple[np.ndarray, bool, int]:
        """Solve with ``rows_always`` and the state-box rows near their bound; add back any
        left-out box row the answer violates until none is (exact, see the module doc).
        ``soft_boxes``: the answer ends with the box slacks (each kind's boxes give that much)."""
        nbox, nu = self.nbox, self.nu
        lba, uba = self.lba[:nbox], self.uba[:nbox]
        kept = (lba > -self._box_margin) | (uba < self._box_margin)
        iterations = 0
        for _round in range(4):
            x, ok, it = solve(np.concatenate((np.flatnonzero(kept), rows_always)))
            iterations += it
            if not ok:
                return x, False, iterations
            values = self.a_aug[:nbox, :nu] @ x[:nu]
            give = np.maximum(x[-_NKIND:], 0.0)[self._box_kind] if soft_boxes else 0.0
            bad = ((values < lba - give - _FEAS_TOL) | (values > uba + give + _FEAS_TOL)) & ~kept
            if not bad.any():
                return x, True, iterations
            kept |= bad
        x, ok, it = solve(np.concatenate((np.arange(nbox), rows_always)))
        return x, ok, iterations + it

    def _daqp(
        self, h: np.ndarray, g: np.ndarray, a: np.ndarray, upper: np.ndarray, lower: np.ndarray
    ) -> tuple[np.ndarray, bool, int]:
        """DAQP: simple bounds on every variable first in ``upper``/``lower``, then the rows of
        a. Notes whether an unsuccessful QP was infeasible (the hard form's failure)."""
        sense = np.zeros(lower.size, dtype=np.intc)
        x, _fval, flag, info = daqp.solve(h, g, a, upper, lower, sense, **_SETTINGS)
        x = np.asarray(x)
        ok = flag == _DAQP_OPTIMAL and bool(np.isfinite(x).all())
        if not ok and not self.soft:
            self.infeasible = flag == _DAQP_INFEASIBLE
        return x, ok, int(info["iterations"])
