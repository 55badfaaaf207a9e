"""Real-time iteration (RTI) for the NMPC-CBF: one Gauss-Newton SQP step per tick.

Each tick linearises the OCP of :mod:`landerd.controller.ocp` at the previous plan shifted by one
stage (with x_0 replaced by the measurement), solves the resulting QP and takes the full step.
The cost is a sum of squares in (x, u, s), so its Hessian is exact and diagonal; only the
curvature of the dynamics and of the CBF rows is dropped (Gauss-Newton).

The QP exploits the OCP's stage structure by condensing: with dx_0 = 0 the gaps give
dx_k = G_k dz + e_k (dz = the stacked controls and slacks, 50 numbers), so the QP shrinks from
222 variables and 120 equalities to a dense 50-variable QP with only inequalities, solved by
DAQP (a dual active-set method: a handful of active-set changes per tick). Why not hpipm: the
blasfeo that CasADi's wheel ships is the generic C build (no AVX), measured here at about
90 us per interior-point iteration on this OCP, so ~1 ms per QP; the condensed active-set QP is
several times faster. One symbolic function evaluates all Jacobians in one call; condensing is a
few small numpy products into preallocated buffers.

A cold start (first tick, after reset, after a failure) iterates the same step until the step is
small (full-step SQP), i.e. RTI starts from one converged solve as the issue's prototype did.
"""

from __future__ import annotations

import casadi as ca
import daqp
import numpy as np

from landerd.controller.ocp import Ocp
from landerd.types import NU, NX

_BIG = 1e30  # DAQP's infinity
_FEAS_TOL = 1e-7  # a screened-out row violated by more than this is added back
_SCREEN = 0.25  # box rows within this fraction of their half-width of a bound are kept


class CondensedRti:
    """The linearise-condense-solve step; no state beyond its buffers."""

    def __init__(self, ocp: Ocp) -> None:
        self.ocp = ocp
        lay = ocp.layout
        n, nv, m = lay.n, lay.nv, lay.m
        self.n, self.nv, self.m = n, nv, m
        self.nz = n * nv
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
            a_k = jac_g[r0 : r0 + NX, xi : xi + NX]
            b_k = jac_g[r0 : r0 + NX, ui : ui + NU]
            out += [ca.vec(a_k.T), ca.vec(b_k.T), ocp.g[r0 : r0 + NX]]
            if m:
                c_k = jac_g[r0 + NX : r0 + NX + m, xi : xi + NX]
                out += [ca.vec(c_k.T), ocp.g[r0 + NX : r0 + NX + m]]
        out += [grad_f, hess_f]
        self.linearise = ca.Function("rti_linearise", [w, p], [ca.densify(ca.vertcat(*out))])
        self._offsets(n, m, lay.nw)
        # zero-copy evaluation: the function reads and writes these arrays in place
        self.wbar = np.zeros(lay.nw)
        self.p = np.zeros(lay.np)
        self.lin = np.zeros(self._n_lin)
        self._buf, self._eval = self.linearise.buffer()
        self._buf.set_arg(0, memoryview(self.wbar))
        self._buf.set_arg(1, memoryview(self.p))
        self._buf.set_res(0, memoryview(self.lin))

        # --- buffers
        nz = self.nz
        self.gamma = np.zeros((n + 1, NX, nz + 1))  # dx_k = gamma[k] [dz; 1]
        self._dz1 = np.ones(nz + 1)
        self._diag = np.diag_indices(nz)
        self.hz = np.zeros((nz, nz))
        self.gz = np.zeros(nz)

        # --- constraint rows of the condensed QP: state boxes of x_1..x_N, then CBF rows
        box_rows = []  # (stage k, state index i)
        lbw, ubw = ocp.lbw, ocp.ubw
        for k in range(1, n + 1):
            xi = lay.x_index(k)
            for i in range(NX):
                if np.isfinite(lbw[xi + i]) or np.isfinite(ubw[xi + i]):
                    box_rows.append((k, i))
        self.box_k = np.array([k for k, _ in box_rows], dtype=int)
        self.box_i = np.array([i for _, i in box_rows], dtype=int)
        self.box_w = np.array([lay.x_index(k) + i for k, i in box_rows], dtype=int)
        nbox = len(box_rows)
        self.nbox = nbox
        self.ncbf = n * m
        na = nbox + self.ncbf
        self.na = na
        self.a_aug = np.zeros((na, nz + 1))  # [rows of the QP | their affine part]
        self.a = self.a_aug[:, :nz]  # a view
        self.lba = np.zeros(na)
        self.uba = np.full(na, _BIG)
        self.lb_box = np.clip(lbw[self.box_w], -_BIG, _BIG)
        self.ub_box = np.clip(ubw[self.box_w], -_BIG, _BIG)
        self._stages = np.arange(n)
        self._slack_cols = np.arange(n) * nv + NU  # the slack of stage k in dz
        # simple bounds on dz = [u_0, s_0, u_1, s_1, ...]
        zi = np.concatenate([np.arange(lay.u_index(k), lay.u_index(k) + nv) for k in range(n)])
        self.z_index = zi
        self.lbz0 = np.clip(lbw[zi], -_BIG, _BIG)
        self.ubz0 = np.clip(ubw[zi], -_BIG, _BIG)
        self._box_flat = (self.box_k - 1) * NX + self.box_i  # rows of the stacked G_1..G_N
        self.x_index = np.concatenate(
            [np.arange(lay.x_index(k), lay.x_index(k) + NX) for k in range(n + 1)]
        )

        self._x1_index = self.x_index[NX:]
        half = 0.5 * (ubw[self.box_w] - lbw[self.box_w])
        self._box_margin = _SCREEN * np.where(np.isfinite(half), half, 1.0)
        self._slack_w = np.array([lay.u_index(k) + NU for k in range(n)], dtype=int)
        self._slot_radius = np.array([lay.p_obstacles + 3 * j + 2 for j in range(m)], dtype=int)
        self.settings = {"iter_limit": 500, "primal_tol": 1e-7}

    def _solve_condensed(
        self, wbar: np.ndarray, lbz: np.ndarray, ubz: np.ndarray
    ) -> tuple[np.ndarray, bool, int]:
        """The condensed QP: (dz, ok, active-set iterations).

        Soft form: the hard QP (no slacks) first. With the exact penalty its solution is the soft
        QP's whenever it is feasible, and it is smaller (no slack columns, no active slack
        bounds); only when it is infeasible is the soft QP solved.
        """
        m, nbox = self.m, self.nbox
        slots = np.flatnonzero(self.p[self._slot_radius] > 0.0)
        cbf = nbox + (self._stages[:, None] * m + slots[None, :])  # (n, active) rows of a
        if self.ocp.layout.ns == 0:
            return self._screened(False, cbf.ravel(), lbz, ubz, None, None)
        s_bar = wbar[self._slack_w]
        shift = np.zeros(self.na)
        shift[nbox:] = np.repeat(s_bar, m)  # the rows without their slack
        # stage 0's CBF rows depend on x_0 alone: satisfied or not, nothing can change them
        if np.all(self.lba[cbf[0]] + shift[cbf[0]] <= 1e-9):
            dz, ok, it = self._screened(True, cbf[1:].ravel(), lbz, ubz, shift, s_bar)
            if ok:
                return dz, True, it
        return self._screened(False, cbf.ravel(), lbz, ubz, None, None)

    def _screened(
        self,
        hard: bool,
        cbf_rows: np.ndarray,
        lbz: np.ndarray,
        ubz: np.ndarray,
        shift: np.ndarray | None,
        s_bar: np.ndarray | None,
    ) -> tuple[np.ndarray, bool, int]:
        """Constraint screening: solve with the CBF rows and only those state-box rows that are
        near their bound at the linearisation point, then check every box row at the answer and
        add the violated ones until none is. A QP answer that satisfies the rows left out is the
        answer of the full QP (its feasible set is a subset of the relaxed one), so this is
        exact; it only saves DAQP's setup work on rows that cannot be active."""
        nbox = self.nbox
        lba, uba = self.lba[:nbox], self.uba[:nbox]
        near = np.flatnonzero((-lba < self._box_margin) | (uba < self._box_margin))
        rows = np.concatenate((near, cbf_rows))
        iterations = 0
        for _round in range(4):
            x, ok, it = self._daqp(hard, rows, lbz, ubz, shift)
            iterations += it
            if not ok:
                return x, False, iterations
            if hard:
                dz = np.empty((self.n, self.nv))
                dz[:, :NU] = x.reshape(self.n, NU)
                dz[:, NU:] = -s_bar[:, None]  # slacks to zero
                dz = dz.ravel()
            else:
                dz = x
            values = self.a[:nbox] @ dz
            bad = np.flatnonzero((values < lba - _FEAS_TOL) | (values > uba + _FEAS_TOL))
            if bad.size == 0:
                return dz, True, iterations
            rows = np.union1d(rows, bad)
        rows = np.concatenate((np.arange(nbox), cbf_rows))
        x, ok, it = self._daqp(hard, rows, lbz, ubz, shift)
        if ok and hard:
            dz = np.empty((self.n, self.nv))
            dz[:, :NU] = x.reshape(self.n, NU)
            dz[:, NU:] = -s_bar[:, None]
            x = dz.ravel()
        return x, ok, iterations + it

    def _daqp(
        self,
        hard: bool,
        rows: np.ndarray,
        lbz: np.ndarray,
        ubz: np.ndarray,
        shift: np.ndarray | None,
    ) -> tuple[np.ndarray, bool, int]:
        """DAQP on the rows ``rows`` of the QP; ``hard``: without the slack columns."""
        n, nv = self.n, self.nv
        if hard:  # drop the slack column of every stage (a strided copy, no fancy indexing)
            h = self.hz.reshape(n, nv, n, nv)[:, :NU, :, :NU].reshape(n * NU, n * NU)
            a = self.a[rows].reshape(rows.size, n, nv)[:, :, :NU].reshape(rows.size, n * NU)
            g = self.gz.reshape(n, nv)[:, :NU].ravel()
            lb = lbz.reshape(n, nv)[:, :NU].ravel()
            ub = ubz.reshape(n, nv)[:, :NU].ravel()
        else:
            h, a, g, lb, ub = self.hz, self.a[rows], self.gz, lbz, ubz
        lba = self.lba[rows] if shift is None else self.lba[rows] + shift[rows]
        lower = np.concatenate((lb, lba))
        upper = np.concatenate((ub, self.uba[rows]))
        sense = np.zeros(lower.size, dtype=np.intc)
        x, _fval, flag, info = daqp.solve(h, g, a, upper, lower, sense, **self.settings)
        x = np.asarray(x)
        return x, flag == 1 and bool(np.all(np.isfinite(x))), int(info["iterations"])

    def _offsets(self, n: int, m: int, nw: int) -> None:
        per = NX * NX + NX * NU + NX + (m * NX + m)
        self._per = per
        self._n_lin = n * per + 2 * nw

    def step(self) -> tuple[np.ndarray, bool, int]:
        """One Gauss-Newton step from ``self.wbar`` with parameters ``self.p`` (both filled in
        by the caller; x_0 in wbar already the measurement): (new w, ok, QP iterations)."""
        n, nv, m, nz = self.n, self.nv, self.m, self.nz
        wbar = self.wbar
        self._eval()
        lin = self.lin
        per = self._per
        stages = lin[: n * per].reshape(n, per)
        nw = wbar.size
        grad = lin[n * per : n * per + nw]
        hdiag = lin[n * per + nw :]
        a_mats = stages[:, : NX * NX].reshape(n, NX, NX)
        o = NX * NX
        b_mats = stages[:, o : o + NX * NU].reshape(n, NX, NU)
        o += NX * NU
        gaps = stages[:, o : o + NX]
        o += NX
        c_mats = stages[:, o : o + m * NX].reshape(n, m, NX)
        o += m * NX
        c_vals = stages[:, o : o + m]

        # condense: dx_{k+1} = A_k dx_k + B_k du_k + gap_k, dx_0 = 0, as dx_k = G_k [dz; 1]
        # (the last column of G_k is the affine part e_k, so one product carries both)
        gam = self.gamma
        for k in range(n):
            np.matmul(a_mats[k], gam[k], out=gam[k + 1])
            gam[k + 1, :, k * nv : k * nv + NU] = b_mats[k]  # A_k G_k is zero there
            gam[k + 1, :, nz] += gaps[k]
        big = gam[1:].reshape(n * NX, nz + 1)  # stages 1..N stacked (a view)
        hx = hdiag[self._x1_index]  # (n*12,) diagonal state weights of stages 1..N
        k_mat = big.T @ (hx[:, None] * big)  # [G' h G, G' h e]
        hz = self.hz
        hz[:] = k_mat[:nz, :nz]
        hz[self._diag] += hdiag[self.z_index]
        gz = self.gz
        gz[:] = grad[self._x1_index] @ big[:, :nz]
        gz += k_mat[:nz, nz] + grad[self.z_index]

        # constraints: state-box rows are rows of G; CBF rows are C_k G_k (+ the slack column)
        nbox = self.nbox
        a_aug = self.a_aug
        np.take(big, self._box_flat, axis=0, out=a_aug[:nbox])
        xb = wbar[self.box_w] + a_aug[:nbox, nz]
        np.subtract(self.lb_box, xb, out=self.lba[:nbox])
        np.subtract(self.ub_box, xb, out=self.uba[:nbox])
        if m:
            a_cbf = a_aug[nbox:].reshape(n, m, nz + 1)  # a view into a_aug
            np.matmul(c_mats, gam[:n], out=a_cbf)
            self.lba[nbox:] = -c_vals.ravel() - a_aug[nbox:, nz]
            if self.ocp.layout.ns:
                a_cbf[self._stages, :, self._slack_cols] = 1.0
        zbar = wbar[self.z_index]
        lbz = self.lbz0 - zbar
        ubz = self.ubz0 - zbar
        dz, ok, iterations = self._solve_condensed(wbar, lbz, ubz)
        w = wbar.copy()
        w[self.z_index] += dz
        dz1 = self._dz1
        dz1[:nz] = dz
        w[self.x_index[NX:]] += big @ dz1
        return w, ok, iterations
