"""The one quadrotor model (NMPC-Lander, section III-A), for the controller and the simulator.

One CasADi definition, evaluated symbolically (the OCP) and numerically (simulator, tests,
fallback). State ``[p(3), v(3), euler(3), w(3)]`` in the world frame (z up) and body FLU;
inputs: the four rotor thrusts in newtons, mixed by the paper's torque matrix

    [Tx]   [-ly  ly  ly -ly]
    [Ty] = [-lx  lx -lx  lx] u,    F = u1 + u2 + u3 + u4,
    [Tz]   [ kt  kt -kt -kt]

so rotor 1 is front-right, 2 back-left, 3 front-left, 4 back-right (ArduPilot's Quad X order).

Ground effect. The paper writes T_IGE = T (1 - (r / 4(z + eps))^2), which *lowers* thrust near
the ground although its text says the drone must counteract *increased* lift. We use the
Cheeseman-Bennett ratio instead,

    T_IGE / T = 1 / (1 - (r / (4 z_r))^2),

which is > 1 near the surface and -> 1 far from it. It is singular at z_r = r/4, so z_r (the
rotor height above the surface below: the deck top when over the platform, else the ground)
passes through a smooth maximum with ``ground_effect_floor`` first.

Parameters ``p = [a_ext(3), surface_z, thrust_scale]``: an external acceleration in the world
frame (the estimator's disturbance estimate for the controller; drag and wind in the
simulator), the height of the surface below, and a multiplicative thrust error.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from landerd.config import ControllerConfig, VehicleConfig
from landerd.controller.straightline import trace
from landerd.types import GRAVITY, NU, NX

NP = 5  # model parameters: a_ext (3), surface_z, thrust_scale
P_AEXT = slice(0, 3)
P_SURFACE = 3
P_THRUST_SCALE = 4

_SMOOTH = 0.02  # m, rounding of the ground-effect floor


class _Floats:
    """The few operations the dynamics use, on Python floats (CasADi offers the same names).

    Plain floats, not numpy scalars: a simulator step calls this thousands of times a second.
    """

    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    sqrt = staticmethod(math.sqrt)

    @staticmethod
    def vertcat(*parts: Any) -> list[float]:
        out: list[float] = []
        for part in parts:
            if part.__class__ is list:
                out.extend(part)
            else:
                out.append(part)
        return out


def model_params(
    a_ext: np.ndarray | None = None, surface_z: float = 0.0, thrust_scale: float = 1.0
) -> np.ndarray:
    """Pack the model's parameter vector."""
    p = np.zeros(NP)
    if a_ext is not None:
        p[P_AEXT] = a_ext
    p[P_SURFACE] = surface_z
    p[P_THRUST_SCALE] = thrust_scale
    return p


def controller_vehicle(vehicle: VehicleConfig, controller: ControllerConfig) -> VehicleConfig:
    """The airframe as the NMPC models it: rotation slowed by ``controller.inertia_scale``.

    The autopilot's rate loop, not the bare inertia, sets how fast the body rates we send are
    reached; a plant that *is* the controller's model (the nominal bench) uses this too.
    """
    if controller.inertia_scale == 1.0:
        return vehicle
    inertia = tuple(i * controller.inertia_scale for i in vehicle.inertia)
    return dataclasses.replace(vehicle, inertia=inertia)


@dataclass(frozen=True)
class QuadModel:
    """Continuous dynamics ``xdot = f(x, u, p)`` plus the mixer, built from one vehicle config."""

    vehicle: VehicleConfig

    def __post_init__(self) -> None:
        x = ca.SX.sym("x", NX)
        u = ca.SX.sym("u", NU)
        p = ca.SX.sym("p", NP)
        object.__setattr__(self, "f", ca.Function("f", [x, u, p], [self.dynamics(x, u, p)]))
        object.__setattr__(self, "_allocation", self._allocation_matrix())
        object.__setattr__(self, "_allocation_inv", np.linalg.inv(self._allocation))

    # ------------------------------------------------------------------ symbolic core

    def ground_effect_ratio(self, height: Any, xp: Any = ca) -> Any:
        """T_IGE / T at rotor height ``height`` above the surface."""
        floor = self.vehicle.ground_effect_floor
        z = 0.5 * (height + floor + xp.sqrt((height - floor) ** 2 + _SMOOTH**2))
        return 1.0 / (1.0 - (self.vehicle.rotor_radius / (4.0 * z)) ** 2)

    def dynamics(self, x: Any, u: Any, p: Any, xp: Any = ca) -> Any:
        """xdot: a CasADi expression (``xp=ca``, SX/MX inputs) or a numpy array (``xp=_Floats``)."""
        veh = self.vehicle
        lx, ly, kt = veh.arm_lx, veh.arm_ly, veh.k_t
        ixx, iyy, izz = veh.inertia
        roll, pitch, yaw = x[6], x[7], x[8]
        wx, wy, wz = x[9], x[10], x[11]
        scale = p[P_THRUST_SCALE]
        us = [u[0] * scale, u[1] * scale, u[2] * scale, u[3] * scale]

        thrust = (us[0] + us[1] + us[2] + us[3]) * self.ground_effect_ratio(x[2] - p[P_SURFACE], xp)
        tx = ly * (-us[0] + us[1] + us[2] - us[3])
        ty = lx * (-us[0] + us[1] - us[2] + us[3])
        tz = kt * (us[0] + us[1] - us[2] - us[3])

        cr, sr = xp.cos(roll), xp.sin(roll)
        cp, sp = xp.cos(pitch), xp.sin(pitch)
        cy, sy = xp.cos(yaw), xp.sin(yaw)
        # third column of R = Rz Ry Rx: the body z axis in the world
        bz = xp.vertcat(cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr)
        a = thrust / veh.mass
        acc = xp.vertcat(bz[0] * a + p[0], bz[1] * a + p[1], bz[2] * a + p[2] - GRAVITY)

        tp = sp / cp
        euler_dot = xp.vertcat(
            wx + sr * tp * wy + cr * tp * wz,
            cr * wy - sr * wz,
            (sr * wy + cr * wz) / cp,
        )
        w_dot = xp.vertcat(
            (tx - (izz - iyy) * wy * wz) / ixx,
            (ty - (ixx - izz) * wx * wz) / iyy,
            (tz - (iyy - ixx) * wx * wy) / izz,
        )
        return xp.vertcat(x[3], x[4], x[5], acc, euler_dot, w_dot)

    def euler_step(self, x: Any, u: Any, p: Any, dt: float) -> Any:
        """One explicit Euler step (the paper's discretisation), symbolic."""
        return x + dt * self.dynamics(x, u, p)

    # ----------------------------------------------------------------------- numeric

    def f_num(self, x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
        """xdot as a numpy array (the same definition, evaluated on floats)."""
        xl = x.tolist() if isinstance(x, np.ndarray) else list(x)
        ul = u.tolist() if isinstance(u, np.ndarray) else list(u)
        pl = p.tolist() if isinstance(p, np.ndarray) else list(p)
        return np.array(self.dynamics(xl, ul, pl, _Floats))

    def f_floats(self, x: list[float], u: list[float], p: list[float]) -> list[float]:
        """xdot on lists of Python floats, bit for bit :meth:`f_num`'s (simulator loop):
        :meth:`dynamics` traced once into straight-line code (``straightline.trace``)."""
        traced = self.__dict__.get("_traced")
        if traced is None:
            traced = trace(self.dynamics, (NX, NU, NP), name="quad_dynamics")
            object.__setattr__(self, "_traced", traced)
        return traced(x, u, p)

    def rk4(self, x: np.ndarray, u: np.ndarray, p: np.ndarray, dt: float) -> np.ndarray:
        """One RK4 step with u and p held (plants and tests)."""
        k1 = self.f_num(x, u, p)
        k2 = self.f_num(x + 0.5 * dt * k1, u, p)
        k3 = self.f_num(x + 0.5 * dt * k2, u, p)
        k4 = self.f_num(x + dt * k3, u, p)
        return x + (dt / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)

    @property
    def hover_thrust(self) -> float:
        """Collective thrust that holds hover out of ground effect, N."""
        return self.vehicle.mass * GRAVITY

    @property
    def u_hover(self) -> np.ndarray:
        return np.full(NU, self.hover_thrust / NU)

    def _allocation_matrix(self) -> np.ndarray:
        veh = self.vehicle
        lx, ly, kt = veh.arm_lx, veh.arm_ly, veh.k_t
        return np.array(
            [
                [1.0, 1.0, 1.0, 1.0],
                [-ly, ly, ly, -ly],
                [-lx, lx, -lx, lx],
                [kt, kt, -kt, -kt],
            ]
        )

    def wrench(self, u: np.ndarray) -> np.ndarray:
        """[F, Tx, Ty, Tz] from rotor thrusts (no ground effect, no thrust error)."""
        return self._allocation @ np.asarray(u, dtype=float)

    def mix(self, thrust: float, torque: np.ndarray) -> np.ndarray:
        """Rotor thrusts for a collective thrust and body torque, clipped to the rotor limits."""
        u = self._allocation_inv @ np.concatenate(([thrust], np.asarray(torque, dtype=float)))
        return np.clip(u, self.vehicle.thrust_min, self.vehicle.thrust_max)

    def mix_floats(self, thrust: float, torque: list[float]) -> list[float]:
        """:meth:`mix` on Python floats (the simulator's 400 Hz rate loop): the same product
        summed in order, where numpy's BLAS may fuse multiply-adds (last bits differ)."""
        inv = self.__dict__.get("_allocation_inv_rows")
        if inv is None:
            inv = self._allocation_inv.tolist()
            object.__setattr__(self, "_allocation_inv_rows", inv)
        w0, (w1, w2, w3) = thrust, torque
        lo, hi = self.vehicle.thrust_min, self.vehicle.thrust_max
        return [min(max(r[0] * w0 + r[1] * w1 + r[2] * w2 + r[3] * w3, lo), hi) for r in inv]
