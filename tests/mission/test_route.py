"""The carrot's route around poles: straight when clear, around every disc otherwise, never
through a gap narrower than the discs leave, and the straight line when the goal is walled in."""

from __future__ import annotations

import numpy as np

from landerd.config import Config
from landerd.mission.machine import Mission, Phase
from landerd.mission.reference import carrot, phase_reference
from landerd.mission.route import keep_out, path_length, point_along, route


def _clearance(path: np.ndarray, discs: np.ndarray) -> float:
    """Smallest (distance to centre - radius) over dense points of the path."""
    s = np.linspace(0.0, path_length(path), 2000)
    pts, _ = point_along(path, s)
    d = np.hypot(pts[:, None, 0] - discs[None, :, 0], pts[:, None, 1] - discs[None, :, 1])
    return float(np.min(d - discs[None, :, 2]))


def test_a_clear_way_is_the_straight_line() -> None:
    discs = np.array([[1.0, 2.0, 0.5], [0.0, 0.0, -1.0]])  # off the line, and an unused row
    path = route(np.array([0.0, 0.0]), np.array([3.0, 0.0]), discs)
    np.testing.assert_allclose(path, [[0.0, 0.0], [3.0, 0.0]])


def test_a_pole_on_the_line_is_passed_at_its_disc_and_close_to_the_shortest_way() -> None:
    discs = np.array([[1.5, 0.0, 0.6]])
    path = route(np.array([0.0, 0.0]), np.array([3.0, 0.0]), discs)
    assert len(path) > 2
    assert _clearance(path, discs) >= -1e-6
    # the shortest way round a centred disc: two tangents and the arc between them
    r, h = 0.6, 1.5
    exact = 2 * np.sqrt(h**2 - r**2) + 2 * r * (np.pi / 2 - np.arccos(r / h))
    assert exact < path_length(path) < exact * 1.05  # a 12-gon circumscribes: 3.5 % wider


def test_two_discs_that_overlap_are_one_wall_and_the_route_goes_round_both() -> None:
    discs = np.array([[1.5, 0.4, 0.5], [1.5, -0.4, 0.5]])  # the gap between them is closed
    path = route(np.array([0.0, 0.0]), np.array([3.0, 0.0]), discs)
    assert _clearance(path, discs) >= -1e-6
    assert np.max(np.abs(path[:, 1])) > 0.85  # round the outside of one of them


def test_a_start_inside_one_of_two_overlapping_discs_goes_round_not_through_the_gap() -> None:
    """Drifted into one disc of a closed pair: the way out still goes round, on the outside
    (the disc shrinks to just inside the start; dropping it opened the gap: tune.yaml run 114)."""
    discs = np.array([[1.5, 0.4, 0.5], [1.5, -0.4, 0.5]])
    start = np.array([1.2, 0.1])  # inside the first disc, on the gap's side
    path = route(start, np.array([3.0, 0.0]), discs)
    assert _clearance(path, discs[1:]) >= -1e-6
    shrunk = discs[:1].copy()
    shrunk[0, 2] = 0.98 * np.hypot(*(start - discs[0, 0:2]))
    assert _clearance(path, shrunk) >= -1e-6
    assert path[:, 1].max() > 0.4 + shrunk[0, 2] - 1e-6  # over the top of the first


def test_a_start_inside_a_disc_still_gets_a_route_out() -> None:
    discs = np.array([[0.2, 0.0, 0.5], [1.5, 0.0, 0.4]])
    path = route(np.array([0.0, 0.0]), np.array([3.0, 0.0]), discs)
    np.testing.assert_allclose(path[0], [0.0, 0.0])
    np.testing.assert_allclose(path[-1], [3.0, 0.0])
    assert _clearance(path, discs[1:]) >= -1e-6


def test_a_goal_walled_in_gives_the_straight_line() -> None:
    ring = np.array([[3.0 + np.cos(a), np.sin(a), 0.45] for a in np.linspace(0, 2 * np.pi, 9)])
    path = route(np.array([0.0, 0.0]), np.array([3.0, 0.0]), ring)
    np.testing.assert_allclose(path, [[0.0, 0.0], [3.0, 0.0]])


def test_the_carrot_follows_the_route_and_is_the_straight_one_without_poles() -> None:
    taus = np.linspace(0.0, 1.0, 11)
    targets = np.tile([3.0, 0.0, 1.0], (11, 1))
    p = np.array([0.0, 0.0, 1.0])
    straight, v_straight = carrot(p, targets, np.zeros(3), taus, 1.0, 0.5, 0.3)
    same, v_same = carrot(p, targets, np.zeros(3), taus, 1.0, 0.5, 0.3, np.zeros((0, 3)))
    np.testing.assert_allclose(same, straight)
    np.testing.assert_allclose(v_same, v_straight)
    discs = np.array([[0.9, 0.0, 0.5]])
    pos, vel = carrot(p, targets, np.zeros(3), taus, 1.0, 0.5, 0.3, discs)
    d = np.hypot(pos[:, 0] - 0.9, pos[:, 1])
    assert np.all(d >= 0.5 - 1e-6)  # every stage off the disc
    np.testing.assert_allclose(np.linalg.norm(vel[:, 0:2], axis=1), 1.0)  # at the bounded speed
    assert np.all(np.abs(pos[:, 2] - straight[:, 2]) < 1e-12)  # height as before


def test_the_approach_routes_round_the_barrier_radius_plus_route_clearance() -> None:
    c = Config()
    m = Mission(c.mission, c.vehicle)
    m.phase = Phase.APPROACH
    times = 10.0 + c.controller.dt * np.arange(c.controller.horizon_steps + 1)
    pred = np.tile([3.0, 0.0, 0.3], (len(times), 1))
    x = np.zeros(12)
    x[0:3] = [-0.5, 0.0, 1.3]
    pole = np.array([[0.9, 0.02, 0.2], [0.0, 0.0, -1.0]])
    ref = phase_reference(m, x, times, pred, np.zeros(3), c.controller, pole)
    reach = 0.2 + c.controller.safety_margin + c.controller.cbf_buffer + c.mission.route_clearance
    d = np.hypot(ref.x_ref[:, 0] - 0.9, ref.x_ref[:, 1] - 0.02)
    assert np.all(d >= reach - 1e-6)
    straight = phase_reference(m, x, times, pred, np.zeros(3), c.controller)
    assert np.min(np.hypot(straight.x_ref[:, 0] - 0.9, straight.x_ref[:, 1] - 0.02)) < reach - 0.3


def _union_boundary(discs: np.ndarray, count: int = 20000) -> np.ndarray:
    """Dense points of the boundary of a union of discs (points of each circle in no other)."""
    a = np.linspace(0.0, 2.0 * np.pi, count, endpoint=False)
    pts = np.concatenate(
        [np.column_stack([x + r * np.cos(a), y + r * np.sin(a)]) for x, y, r in discs]
    )
    d = np.hypot(pts[:, None, 0] - discs[None, :, 0], pts[:, None, 1] - discs[None, :, 1])
    return pts[np.all(d >= discs[None, :, 2] * (1 - 1e-9), axis=1)]


def test_keep_out_moves_a_point_to_the_nearest_point_outside_overlapping_discs() -> None:
    """Two overlapping discs (their centres 1.5 m apart, radius 1) and a third apart: each
    point inside goes to the nearest point outside all of them (checked against a dense
    boundary), a point between the two overlapping ones to where their circles cross (pushed
    out of one, it went into the other: envelope run 102), and what of its velocity points
    back in is taken off; points outside stay as they are."""
    discs = np.array([[0.0, 0.0, 1.0], [1.5, 0.0, 1.0], [5.0, 0.0, 0.5]])
    pts = np.array([[0.75, 0.1], [0.2, -0.05], [1.6, 0.3], [5.1, 0.1], [3.0, 3.0], [-0.9, 0.0]])
    vel = np.tile([0.0, -1.0], (len(pts), 1))
    before, vel_before = pts.copy(), vel.copy()
    keep_out(pts, vel, discs)
    boundary = _union_boundary(discs)
    for i, (p, q) in enumerate(zip(before, pts, strict=True)):
        inside = np.any(np.hypot(*(p - discs[:, 0:2]).T) < discs[:, 2])
        if not inside:
            assert np.array_equal(p, q) and np.array_equal(vel[i], vel_before[i])
            continue
        assert np.all(np.hypot(*(q - discs[:, 0:2]).T) >= discs[:, 2] - 1e-9), (i, q)
        nearest = float(np.min(np.hypot(*(boundary - p).T)))
        assert abs(float(np.hypot(*(q - p))) - nearest) < 1e-3, (i, q)
        n = (q - p) / np.hypot(*(q - p))
        assert vel[i] @ n >= -1e-12
    crossing = np.array([0.75, np.sqrt(1.0 - 0.75**2)])
    assert np.allclose(pts[0], crossing) and np.allclose(pts[1], crossing * [1, -1])
    assert np.allclose(pts[5], [-1.0, 0.0])  # the radial push where it reaches no other disc
