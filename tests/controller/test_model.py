"""The quadrotor model: hover, ground effect, torque signs, symbolic == numeric."""

from __future__ import annotations

import numpy as np
import pytest

from landerd.config import VehicleConfig
from landerd.controller.model import QuadModel, model_params
from landerd.types import GRAVITY, NX


@pytest.fixture(scope="module")
def model() -> QuadModel:
    return QuadModel(VehicleConfig())


def hover_state(z: float = 20.0) -> np.ndarray:
    x = np.zeros(NX)
    x[2] = z
    return x


def test_hover_equilibrium_out_of_ground_effect(model: QuadModel) -> None:
    assert model.u_hover.sum() == pytest.approx(model.vehicle.mass * GRAVITY)
    xdot = model.f_num(hover_state(20.0), model.u_hover, model_params())
    assert np.abs(xdot).max() < 1e-4


def test_ground_effect_gain(model: QuadModel) -> None:
    near = float(model.ground_effect_ratio(model.vehicle.gear_height))
    assert near > 1.1
    assert float(model.ground_effect_ratio(0.0)) > near  # monotone toward the surface
    assert float(model.ground_effect_ratio(3.0)) == pytest.approx(1.0, abs=1e-3)
    # Finite at and below the singular height r/4.
    assert np.isfinite(float(model.ground_effect_ratio(model.vehicle.rotor_radius / 4)))
    # Over a deck at 0.5 m the surface is the deck: hovering at 0.58 m climbs.
    xdot = model.f_num(
        hover_state(0.5 + model.vehicle.gear_height), model.u_hover, model_params(surface_z=0.5)
    )
    assert xdot[5] > 0.5


def test_torque_signs_and_mixing(model: QuadModel) -> None:
    x = hover_state()
    d = 0.2
    u = model.u_hover + np.array([-d, d, d, -d])  # left rotors (2, 3) up: +roll torque
    assert model.f_num(x, u, model_params())[9] > 0
    u = model.u_hover + np.array([-d, d, -d, d])  # back rotors (2, 4) up: +pitch torque (nose down)
    assert model.f_num(x, u, model_params())[10] > 0
    u = model.u_hover + np.array([d, d, -d, -d])
    assert model.f_num(x, u, model_params())[11] > 0
    # the mixer inverts the wrench
    u = model.mix(14.0, np.array([0.1, -0.05, 0.01]))
    assert model.wrench(u) == pytest.approx([14.0, 0.1, -0.05, 0.01])


def test_tilted_thrust_accelerates_along_body_z(model: QuadModel) -> None:
    x = hover_state()
    x[6] = 0.2  # roll right-side down about +x: body z tilts toward -y
    xdot = model.f_num(x, model.u_hover, model_params())
    assert xdot[4] < 0 and xdot[5] < 0


def test_disturbance_and_thrust_scale(model: QuadModel) -> None:
    x = hover_state()
    xdot = model.f_num(x, model.u_hover, model_params(a_ext=np.array([0.1, -0.2, 0.3])))
    assert xdot[3:6] == pytest.approx([0.1, -0.2, 0.3], abs=1e-4)
    xdot = model.f_num(x, model.u_hover, model_params(thrust_scale=0.95))
    assert xdot[5] == pytest.approx(-0.05 * GRAVITY, rel=1e-3)


def test_symbolic_equals_numeric(model: QuadModel) -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = rng.normal(size=NX) * 0.5
        u = rng.uniform(0.5, 7.5, size=4)
        p = model_params(rng.normal(size=3), float(rng.uniform(0, 1)), float(rng.uniform(0.9, 1.1)))
        assert model.f_num(x, u, p) == pytest.approx(
            np.asarray(model.f(x, u, p)).ravel(), rel=1e-9, abs=1e-9
        )


def test_the_traced_float_dynamics_are_the_model_to_the_last_bit() -> None:
    """The simulator's straight-line copy of dynamics() computes exactly what it computes."""
    from landerd.controller.model import _Floats

    model = QuadModel(VehicleConfig(mass=1.62, inertia=(0.017, 0.016, 0.03)))
    rng = np.random.default_rng(3)
    for _ in range(2000):
        x = rng.normal(0.0, 1.0, 12).tolist()
        x[2] = float(rng.uniform(-0.2, 3.0))  # through the ground-effect floor
        u = rng.uniform(0.0, 8.0, 4).tolist()
        p = [*rng.normal(0.0, 2.0, 3).tolist(), float(rng.uniform(0, 0.5)), 0.97]
        assert model.f_floats(x, u, p) == model.dynamics(x, u, p, _Floats)
    assert "sqrt(" in model.__dict__["_traced"].source  # straight-line code, not a call


def test_the_float_mixer_is_the_mixer_to_rounding() -> None:
    model = QuadModel(VehicleConfig())
    rng = np.random.default_rng(4)
    for _ in range(500):
        thrust, torque = float(rng.uniform(0, 30)), rng.normal(0.0, 0.5, 3)
        got = model.mix_floats(thrust, torque.tolist())
        assert np.allclose(got, model.mix(thrust, torque), rtol=0, atol=1e-12)
