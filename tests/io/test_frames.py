"""The one world/FLU <-> NED/FRD conversion, pinned."""

from __future__ import annotations

import numpy as np
import pytest

from landerd.io import frames
from landerd.types import euler_from_matrix, rotation_matrix


def test_vectors() -> None:
    assert frames.enu_to_ned([1.0, 2.0, 3.0]) == pytest.approx([2.0, 1.0, -3.0])
    assert frames.ned_to_enu(frames.enu_to_ned([1.0, 2.0, 3.0])) == pytest.approx([1.0, 2.0, 3.0])
    assert frames.flu_to_frd([0.1, 0.2, 0.3]) == pytest.approx([0.1, -0.2, -0.3])
    assert frames.frd_to_flu(frames.flu_to_frd([0.1, 0.2, 0.3])) == pytest.approx([0.1, 0.2, 0.3])


def test_headings() -> None:
    # Facing world +x (east) is NED yaw +90 deg; facing +y (north) is NED yaw 0.
    assert frames.euler_enu_to_ned([0, 0, 0])[2] == pytest.approx(np.pi / 2)
    assert frames.euler_enu_to_ned([0, 0, np.pi / 2])[2] == pytest.approx(0.0)
    # Nose up in FLU (negative pitch about +y_left) is nose up in FRD (positive pitch).
    assert frames.euler_enu_to_ned([0, -0.2, 0])[1] == pytest.approx(0.2)


def test_euler_forms_match_the_matrix_definition() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        e = rng.uniform([-1, -1.2, -3], [1, 1.2, 3])
        r_ned = frames.rotation_enu_to_ned(rotation_matrix(*e))
        assert frames.euler_enu_to_ned(e) == pytest.approx(euler_from_matrix(r_ned), abs=1e-9)
        assert frames.euler_ned_to_enu(frames.euler_enu_to_ned(e)) == pytest.approx(e, abs=1e-9)
        q = frames.quaternion_ned_from_enu_euler(e)
        assert frames.euler_enu_from_ned_quaternion(q) == pytest.approx(e, abs=1e-9)


def test_body_vector_maps_consistently() -> None:
    # A body-frame vector rotated to the world then converted equals converting first.
    e = np.array([0.3, -0.2, 1.1])
    v_flu = np.array([0.5, -1.0, 2.0])
    world = rotation_matrix(*e) @ v_flu
    r_ned = frames.rotation_enu_to_ned(rotation_matrix(*e))
    assert r_ned @ frames.flu_to_frd(v_flu) == pytest.approx(frames.enu_to_ned(world))
