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
        self.gamma = np.zeros((n + 1, NX, nz))  # dx_k = gamma[k] dz + e[k]
        self.e = np.zeros((n + 1, NX))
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
        self.a = np.zeros((na, nz))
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
        self.x_index = np.concatenate(
            [np.arange(lay.x_index(k), lay.x_index(k) + NX) for k in range(n + 1)]
        )

        # DAQP's bound vectors: simple bounds on dz first, then the rows of a
        self.upper = np.empty(nz + na)
        self.lower = np.empty(nz + na)
        self.sense = np.zeros(nz + na, dtype=np.intc)
        self.settings = {"iter_limit": 500, "primal_tol": 1e-7}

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

        # condense: dx_{k+1} = A_k dx_k + B_k du_k + gap_k, dx_0 = 0
        gamma, e = self.gamma, self.e
        for k in range(n):
            np.matmul(a_mats[k], gamma[k], out=gamma[k + 1])
            gamma[k + 1][:, k * nv : k * nv + NU] += b_mats[k]
            e[k + 1] = a_mats[k] @ e[k] + gaps[k]

        hx = hdiag[self.x_index].reshape(n + 1, NX)
        gx = grad[self.x_index].reshape(n + 1, NX) + hx * e
        g_flat = gamma[1:].reshape(n * NX, nz)
        h_flat = hx[1:].reshape(n * NX, 1)
        np.matmul(g_flat.T, h_flat * g_flat, out=self.hz)
        self.hz[np.diag_indices(nz)] += hdiag[self.z_index]
        np.matmul(gx[1:].reshape(1, n * NX), g_flat, out=self.gz[None, :])
        self.gz += grad[self.z_index]

        # constraints
        nbox = self.nbox
        a = self.a
        a[:nbox] = gamma[self.box_k, self.box_i]
        xb = wbar[self.box_w] + e[self.box_k, self.box_i]
        self.lba[:nbox] = self.lb_box - xb
        self.uba[:nbox] = self.ub_box - xb
        if m:
            # rows c_k + C_k (G_k dz + e_k) + s_k >= 0 (slack column already in a)
            a_cbf = a[nbox:].reshape(n, m, nz)  # a view into a
            np.matmul(c_mats, gamma[:n], out=a_cbf)
            if self.ocp.layout.ns:
                a_cbf[self._stages, :, self._slack_cols] = 1.0
            self.lba[nbox:] = (-c_vals - np.einsum("kmi,ki->km", c_mats, e[:n])).ravel()
        zbar = wbar[self.z_index]
        np.subtract(self.lbz0, zbar, out=self.lower[:nz])
        np.subtract(self.ubz0, zbar, out=self.upper[:nz])
        self.lower[nz:] = self.lba
        self.upper[nz:] = self.uba
        self.sense[:] = 0  # DAQP writes its active set here; start each QP afresh
        dz, _fval, flag, info = daqp.solve(
            self.hz, self.gz, a, self.upper, self.lower, self.sense, **self.settings
        )
        dz = np.asarray(dz)
        ok = flag == 1 and bool(np.all(np.isfinite(dz)))
        iterations = int(info["iterations"])
        w = wbar.copy()
        w[self.z_index] += dz
        dx = (np.matmul(gamma, dz) + e).ravel()
        w[self.x_index] += dx
        return w, ok, iterations
