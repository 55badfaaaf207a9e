"""The simulated airframe: the truth's own rigid body, rotor by rotor.

Not the controller's model (``controller/model.py``) on purpose, so that a modelling error
cannot hide by being on both sides. Shared with it are only the vocabulary (state order, frames,
the vehicle's geometry) and Newton. Where they differ:

* **Ground effect per rotor, by another law.** Each rotor's thrust is raised by the ground
  effect of *its own* height above the surface below *it*: a rotor over the deck's edge is out
  of the deck's effect (partial ground effect), and a tilted drone's low side lifts more. The
  law is the multirotor one of Sanchez-Cuevas, Heredia and Ollero (2017, "Characterization of
  the aerodynamic ground effect and its influence in multirotor control", eq. 8): besides the
  single-rotor image term (R/4z)^2, the neighbouring rotors' (spacing d, sqrt(2) d) and the
  body's (``ground_effect_body``, K_b, at the rotor-to-centre distance b) fountain terms.
  The controller models Cheeseman-Bennett on the centre height, with its own floor.
* **Rotor drag**: blade flapping and induced drag, a horizontal body-frame force proportional
  to thrust and to the air-relative velocity (``rotor_drag``, s/m).
* **Unequal motors**: each rotor's thrust scaled by ``motor_scales``.

Rotor order and positions (body FLU) are the mixer's (ArduPilot Quad X): 1 front-right,
2 back-left, 3 front-left, 4 back-right.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from landerd.config import VehicleConfig
from landerd.types import GRAVITY

_HEIGHT_FLOOR = 0.05  # m: a rotor never sits lower (feet and gear are below it)
_RATIO_CAP = 2.0  # the law's fountain terms grow without bound as z -> 0

# The platform's deck, axis-aligned over flat ground: (centre x, centre y, half length, half
# width, top height), m; None: only the ground.
Deck = tuple[float, float, float, float, float] | None


@dataclass(frozen=True)
class AirframeTruth:
    """What the scenario says of the airframe beyond the vehicle config."""

    thrust_scale: float = 1.0
    motor_scales: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    rotor_drag: float = 0.0  # s/m: force = -rotor_drag * thrust * horizontal air velocity
    ground_effect_body: float = 0.0  # K_b of the law's body term


class Airframe:
    """``xdot = f(x, u, env)`` of the simulated airframe on Python floats (the 400 Hz loop)."""

    def __init__(self, vehicle: VehicleConfig, truth: AirframeTruth) -> None:
        v = vehicle
        self.vehicle = v
        self.truth = truth
        lx, ly = v.arm_lx, v.arm_ly
        self.rotors = ((lx, -ly), (-lx, ly), (lx, ly), (-lx, -ly))  # body (x, y), FLU
        self._scales = [truth.thrust_scale * m for m in truth.motor_scales]
        r2 = v.rotor_radius**2
        d = 2.0 * min(lx, ly)  # adjacent rotors
        b = math.hypot(lx, ly)  # rotor to centre
        self._ge = (v.rotor_radius / 4.0, r2, d * d, 2.0 * d * d, b * b, truth.ground_effect_body)

    def ground_effect(self, height: float) -> float:
        """T_IGE / T_OGE of one rotor ``height`` above the surface below it."""
        r4, r2, d2, dd2, b2, kb = self._ge
        z = max(height, _HEIGHT_FLOOR)
        zz = 4.0 * z * z
        loss = (
            (r4 / z) ** 2
            + r2 * z / (d2 + zz) ** 1.5
            + 0.5 * r2 * z / (dd2 + zz) ** 1.5
            + 2.0 * r2 * z * kb / (b2 + zz) ** 1.5
        )
        return min(1.0 / (1.0 - loss), _RATIO_CAP) if loss < 1.0 - 1.0 / _RATIO_CAP else _RATIO_CAP

    def rotor_heights(self, x: list[float], deck: Deck) -> list[float]:
        """Each rotor's height above the surface below it (tilt included)."""
        roll, pitch, yaw = x[6], x[7], x[8]
        cr, sr = math.cos(roll), math.sin(roll)
        cp, sp = math.cos(pitch), math.sin(pitch)
        cy, sy = math.cos(yaw), math.sin(yaw)
        return self._heights(x, cr, sr, cp, sp, cy, sy, deck)

    def _heights(
        self,
        x: list[float],
        cr: float,
        sr: float,
        cp: float,
        sp: float,
        cy: float,
        sy: float,
        deck: Deck,
    ) -> list[float]:
        # body x and y axes in the world (R = Rz Ry Rx)
        bx0, bx1, bx2 = cy * cp, sy * cp, -sp
        by0, by1, by2 = cy * sp * sr - sy * cr, sy * sp * sr + cy * cr, cp * sr
        px, py, pz = x[0], x[1], x[2]
        out = []
        for rx, ry in self.rotors:
            z = pz + rx * bx2 + ry * by2
            if deck is not None:
                cx, cyd, hx, hy, top = deck
                if (
                    abs(px + rx * bx0 + ry * by0 - cx) <= hx
                    and abs(py + rx * bx1 + ry * by1 - cyd) <= hy
                ):
                    z -= top
            out.append(z)
        return out

    def thrusts(self, u: list[float], heights: list[float]) -> list[float]:
        """Rotor thrusts, N: command x scale x ground effect."""
        ge = self.ground_effect
        return [ui * s * ge(h) for ui, s, h in zip(u, self._scales, heights, strict=True)]

    def f(
        self, x: list[float], u: list[float], a_ext: list[float], wind: list[float], deck: Deck
    ) -> list[float]:
        """xdot; ``a_ext``: world acceleration from the air (drag, gusts), ``wind``: m/s,
        ``deck``: the platform's footprint and top (or None: flat ground only)."""
        v = self.vehicle
        roll, pitch, yaw = x[6], x[7], x[8]
        wx, wy, wz = x[9], x[10], x[11]
        cr, sr = math.cos(roll), math.sin(roll)
        cp, sp = math.cos(pitch), math.sin(pitch)
        cy, sy = math.cos(yaw), math.sin(yaw)
        t1, t2, t3, t4 = self.thrusts(u, self._heights(x, cr, sr, cp, sp, cy, sy, deck))
        total = t1 + t2 + t3 + t4
        # torques (body): roll from y offsets, pitch from x offsets, yaw from the rotors' drag
        # torque, which follows the commanded rotor, not its ground effect
        lx, ly = v.arm_lx, v.arm_ly
        tx = ly * (-t1 + t2 + t3 - t4)
        ty = lx * (-t1 + t2 - t3 + t4)
        s1, s2, s3, s4 = self._scales
        tz = v.k_t * (u[0] * s1 + u[1] * s2 - u[2] * s3 - u[3] * s4)
        # body axes in the world
        bx0, bx1, bx2 = cy * cp, sy * cp, -sp
        by0, by1, by2 = cy * sp * sr - sy * cr, sy * sp * sr + cy * cr, cp * sr
        bz0, bz1, bz2 = cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr
        # rotor drag on the air-relative velocity's body x, y components
        ax, ay, az = x[3] - wind[0], x[4] - wind[1], x[5] - wind[2]
        k = -self.truth.rotor_drag * total
        fx = k * (bx0 * ax + bx1 * ay + bx2 * az)
        fy = k * (by0 * ax + by1 * ay + by2 * az)
        m = v.mass
        tp = sp / cp
        ixx, iyy, izz = v.inertia
        return [
            x[3],
            x[4],
            x[5],
            (total * bz0 + fx * bx0 + fy * by0) / m + a_ext[0],
            (total * bz1 + fx * bx1 + fy * by1) / m + a_ext[1],
            (total * bz2 + fx * bx2 + fy * by2) / m + a_ext[2] - GRAVITY,
            wx + sr * tp * wy + cr * tp * wz,
            cr * wy - sr * wz,
            (sr * wy + cr * wz) / cp,
            (tx - (izz - iyy) * wy * wz) / ixx,
            (ty - (ixx - izz) * wx * wz) / iyy,
            (tz - (iyy - ixx) * wx * wy) / izz,
        ]

    def vertical_accel(self, x: list[float], u: list[float], deck: Deck) -> float:
        """Upward acceleration the rotors would give now (does a resting drone lift off?)."""
        total = sum(self.thrusts(u, self.rotor_heights(x, deck)))
        return total * math.cos(x[6]) * math.cos(x[7]) / self.vehicle.mass - GRAVITY
