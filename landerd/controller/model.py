"""The controller's models of the vehicle: the paper's rotor-thrust rigid body and the loop model.

``controller.model`` picks one (:func:`make_model`); the NMPC, the pilot (the estimator's
thrust and ground effect) and the benches' nominal plant all take it from here. Both have the
12 states and 4 inputs of the paper and the same translational dynamics and ground effect; they
differ in what the inputs are and how the body rates move:

* ``loop`` (:class:`LoopModel`, the default): what the NMPC really sends ArduPilot, collective
  thrust and body-rate commands, and the body-rate response ArduPilot's attitude loop gives
  them, identified from flights (``landerd identify``).
* ``paper`` (:class:`QuadModel`, NMPC-Lander section III-A): the four rotor thrusts, mixed into
  torques on the bare rigid body (``vehicle.inertia``), kept for comparison. The simulator's
  truth integrates this one too. (It once had its rotation slowed by a tuned
  ``controller.inertia_scale`` to stand in for ArduPilot's rate loop; the loop model replaced
  that factor, issue 14.)

The paper's model, in detail.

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

import abc
import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from landerd.config import BoundsConfig, ControllerConfig, LoopModelConfig, VehicleConfig
from landerd.controller.straightline import trace
from landerd.types import GRAVITY, NU, NX, RATE, Solution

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
    tanh = staticmethod(math.tanh)

    @staticmethod
    def vertcat(*parts: Any) -> list[float]:
        out: list[float] = []
        for part in parts:
            if part.__class__ is list:
                out.extend(part)
            else:
                out.append(part)
        return out


def ground_effect_ratio(vehicle: VehicleConfig, height: Any, xp: Any = ca) -> Any:
    """T_IGE / T at rotor height ``height`` above the surface (Cheeseman-Bennett, floored)."""
    floor = vehicle.ground_effect_floor
    z = 0.5 * (height + floor + xp.sqrt((height - floor) ** 2 + _SMOOTH**2))
    return 1.0 / (1.0 - (vehicle.rotor_radius / (4.0 * z)) ** 2)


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


def _thrust_acceleration(
    veh: VehicleConfig, thrust: Any, x: Any, p: Any, xp: Any
) -> tuple[Any, tuple[Any, Any, Any, Any]]:
    """World acceleration of a body pushed by ``thrust`` along its z axis, slowed by its air
    drag (``vehicle.drag``, on the velocity: the estimator's a_ext in p[0:3] then carries only
    the wind and what no model has), plus gravity; and (cos, sin) of roll and pitch for the
    Euler rates."""
    roll, pitch, yaw = x[6], x[7], x[8]
    cr, sr = xp.cos(roll), xp.sin(roll)
    cp, sp = xp.cos(pitch), xp.sin(pitch)
    cy, sy = xp.cos(yaw), xp.sin(yaw)
    # third column of R = Rz Ry Rx: the body z axis in the world
    bz = xp.vertcat(cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr)
    a = thrust / veh.mass
    k = veh.drag
    acc = xp.vertcat(
        bz[0] * a + p[0] - k[0] * x[3],
        bz[1] * a + p[1] - k[1] * x[4],
        bz[2] * a + p[2] - k[2] * x[5] - GRAVITY,
    )
    return acc, (cr, sr, cp, sp)


def _euler_rates(w: Any, trig: tuple[Any, Any, Any, Any], xp: Any) -> Any:
    """d(roll, pitch, yaw)/dt from body rates (FLU) for R = Rz Ry Rx."""
    cr, sr, cp, sp = trig
    tp = sp / cp
    return xp.vertcat(
        w[0] + sr * tp * w[1] + cr * tp * w[2],
        cr * w[1] - sr * w[2],
        (sr * w[1] + cr * w[2]) / cp,
    )


class _NumericModel(abc.ABC):
    """What both controller models share: numeric evaluation, RK4 for plants, hover."""

    vehicle: VehicleConfig

    @abc.abstractmethod
    def dynamics(self, x: Any, u: Any, p: Any, xp: Any = ca) -> Any:
        """xdot: CasADi (``xp=ca``) or plain floats (``xp=_Floats``): each model's own."""

    def _build_function(self) -> None:
        x = ca.SX.sym("x", NX)
        u = ca.SX.sym("u", NU)
        p = ca.SX.sym("p", NP)
        object.__setattr__(self, "f", ca.Function("f", [x, u, p], [self.dynamics(x, u, p)]))

    def ground_effect_ratio(self, height: Any, xp: Any = ca) -> Any:
        """T_IGE / T at rotor height ``height`` above the surface."""
        return ground_effect_ratio(self.vehicle, height, xp)

    def f_num(self, x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
        """xdot as a numpy array (the same definition, evaluated on floats)."""
        xl = x.tolist() if isinstance(x, np.ndarray) else list(x)
        ul = u.tolist() if isinstance(u, np.ndarray) else list(u)
        pl = p.tolist() if isinstance(p, np.ndarray) else list(p)
        return np.array(self.dynamics(xl, ul, pl, _Floats))

    def f_floats(self, x: list[float], u: list[float], p: list[float]) -> list[float]:
        """xdot on lists of Python floats, bit for bit :meth:`f_num`'s (the simulator's loop, and
        the nominal plant flying either model): :meth:`dynamics` traced once into straight-line
        code (``straightline.trace``)."""
        traced = self.__dict__.get("_traced")
        if traced is None:
            name = f"{type(self).__name__.lower()}_dynamics"
            traced = trace(self.dynamics, (NX, NU, NP), name=name)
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


@dataclass(frozen=True)
class QuadModel(_NumericModel):
    """Continuous dynamics ``xdot = f(x, u, p)`` plus the mixer, built from one vehicle config."""

    vehicle: VehicleConfig

    def __post_init__(self) -> None:
        self._build_function()
        object.__setattr__(self, "_allocation", self._allocation_matrix())
        object.__setattr__(self, "_allocation_inv", np.linalg.inv(self._allocation))

    # ------------------------------------------------------------------ symbolic core

    def dynamics(self, x: Any, u: Any, p: Any, xp: Any = ca) -> Any:
        """xdot: a CasADi expression (``xp=ca``, SX/MX inputs) or a numpy array (``xp=_Floats``)."""
        veh = self.vehicle
        lx, ly, kt = veh.arm_lx, veh.arm_ly, veh.k_t
        ixx, iyy, izz = veh.inertia
        wx, wy, wz = x[9], x[10], x[11]
        scale = p[P_THRUST_SCALE]
        us = [u[0] * scale, u[1] * scale, u[2] * scale, u[3] * scale]

        thrust = (us[0] + us[1] + us[2] + us[3]) * self.ground_effect_ratio(x[2] - p[P_SURFACE], xp)
        tx = ly * (-us[0] + us[1] + us[2] - us[3])
        ty = lx * (-us[0] + us[1] - us[2] + us[3])
        tz = kt * (us[0] + us[1] - us[2] - us[3])

        acc, trig = _thrust_acceleration(veh, thrust, x, p, xp)
        euler_dot = _euler_rates((wx, wy, wz), trig, xp)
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

    @property
    def u_hover(self) -> np.ndarray:
        return np.full(NU, self.hover_thrust / NU)

    # ------------------------------------------- the controller-model interface (both models)

    def shooting_dynamics(self, x: Any, u: Any, p: Any, dt: float) -> Any:
        """The derivative the OCP's Euler step takes over an interval ``dt``: f itself."""
        return self.dynamics(x, u, p)

    def u_ref(self, thrust_scale: Any) -> Any:
        """The hover input the cost pulls toward (m g / 4 per rotor, thrust error corrected)."""
        return self.vehicle.mass * GRAVITY / (NU * thrust_scale)

    def input_bounds(self, bounds: BoundsConfig) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of one stage's inputs: each rotor within its thrust range."""
        return np.full(NU, self.vehicle.thrust_min), np.full(NU, self.vehicle.thrust_max)

    def collective(self, u: np.ndarray) -> float:
        """Collective thrust of an input, N."""
        return float(np.sum(u))

    def command(self, solution: Solution) -> tuple[np.ndarray, float]:
        """(body rates, collective thrust) to send for a plan: the plan's rates at stage 1 (the
        first the controller chose) and the first control's collective thrust."""
        u0 = _first_control(solution)
        return np.asarray(solution.x_pred[1][RATE], dtype=float).copy(), self.collective(u0)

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


@dataclass(frozen=True)
class LoopModel(_NumericModel):
    """The loop the NMPC drives: collective thrust and body-rate commands through the autopilot.

    Inputs ``u = [T (N), w_cmd (3, rad/s, body FLU)]``: what SET_ATTITUDE_TARGET carries. The
    translational dynamics and the ground effect are the paper's (thrust along body z); the body
    rates follow their commands with ArduPilot's response, per axis

        w_dot = a tanh((w_cmd - w) / (tau a)),

    first order with time constant tau for small errors, the angular acceleration saturating at
    a (ATC_ACCEL_*_MAX) for large ones; the rate limit is the bound on w_cmd (``bounds.rate_max``).
    tau and a are identified from flights (``landerd identify``), not tuned.

    Euler steps at the paper's dt = 0.1 s are unstable for tau < dt / 2 (ArduPilot's is ~0.07 s),
    so :meth:`shooting_dynamics`, the derivative the OCP's Euler step takes, is the one whose
    Euler step is exact for the linear rate response (a zero-order hold over the interval): the
    rates move by (1 - exp(-dt/tau)) of their error, and the attitude turns by the interval's
    mean rate. The acceleration limit caps the rate change at a dt, as it does in flight.
    """

    vehicle: VehicleConfig
    loop: LoopModelConfig

    def __post_init__(self) -> None:
        self._build_function()

    def dynamics(self, x: Any, u: Any, p: Any, xp: Any = ca) -> Any:
        """xdot (continuous): CasADi (``xp=ca``) or plain floats (``xp=_Floats``)."""
        return self._xdot(x, u, p, xp, self.loop.rate_tau, None)

    def shooting_dynamics(self, x: Any, u: Any, p: Any, dt: float) -> Any:
        """The Euler-step derivative over ``dt`` (see the class doc)."""
        taus = [dt / (1.0 - math.exp(-dt / tau)) for tau in self.loop.rate_tau]
        # mean rate over the interval: w_cmd + (w - w_cmd) (tau / dt) (1 - exp(-dt / tau))
        keep = [(tau / dt) * (1.0 - math.exp(-dt / tau)) for tau in self.loop.rate_tau]
        return self._xdot(x, u, p, ca, taus, keep)

    def _xdot(self, x: Any, u: Any, p: Any, xp: Any, taus: Any, keep: list[float] | None) -> Any:
        veh = self.vehicle
        w = [x[9], x[10], x[11]]
        cmd = [u[1], u[2], u[3]]
        thrust = u[0] * p[P_THRUST_SCALE] * ground_effect_ratio(veh, x[2] - p[P_SURFACE], xp)
        acc, trig = _thrust_acceleration(veh, thrust, x, p, xp)
        wm = w if keep is None else [cmd[i] + (w[i] - cmd[i]) * keep[i] for i in range(3)]
        euler_dot = _euler_rates(wm, trig, xp)
        amax = self.loop.rate_accel_max
        w_dot = xp.vertcat(
            *[amax[i] * xp.tanh((cmd[i] - w[i]) / (taus[i] * amax[i])) for i in range(3)]
        )
        return xp.vertcat(x[3], x[4], x[5], acc, euler_dot, w_dot)

    @property
    def u_hover(self) -> np.ndarray:
        return np.array([self.hover_thrust, 0.0, 0.0, 0.0])

    def u_ref(self, thrust_scale: Any) -> Any:
        """The hover input the cost pulls toward: m g (thrust error corrected), zero rates."""
        return ca.vertcat(self.hover_thrust / thrust_scale, 0.0, 0.0, 0.0)

    def input_bounds(self, bounds: BoundsConfig) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper): collective above ``thrust_floor`` m g and below ``thrust_ceiling``
        of the rotors' full collective, rate commands within rate_max."""
        veh = self.vehicle
        floor = max(NU * veh.thrust_min, bounds.thrust_floor * veh.mass * GRAVITY)
        ceiling = max(bounds.thrust_ceiling * NU * veh.thrust_max, floor)
        lower = np.array([floor, -bounds.rate_max, -bounds.rate_max, -bounds.rate_max])
        upper = np.array([ceiling, bounds.rate_max, bounds.rate_max, bounds.rate_max])
        return lower, upper

    def collective(self, u: np.ndarray) -> float:
        return float(u[0])

    def command(self, solution: Solution) -> tuple[np.ndarray, float]:
        """(body rates, collective thrust) to send: the first control itself."""
        u0 = _first_control(solution)
        return u0[1:4].copy(), float(u0[0])


def _first_control(solution: Solution) -> np.ndarray:
    """The plan's u0, or ValueError when it is not one control (a malformed solution)."""
    u0 = np.asarray(solution.u0, dtype=float)
    if u0.shape != (NU,):
        raise ValueError(f"u0 has shape {u0.shape}, not ({NU},)")
    return u0


ControllerModel = QuadModel | LoopModel


def make_model(vehicle: VehicleConfig, controller: ControllerConfig) -> ControllerModel:
    """The model ``controller.model`` names, built from the configs."""
    if controller.model == "loop":
        return LoopModel(vehicle, controller.loop)
    return QuadModel(vehicle)
