"""The way around the poles: a shortest path in the plane that the phase's carrot follows.

The NMPC's barrier is local: it keeps the plan off each pole but cannot see past its one-second
horizon, so a carrot drawn straight at the deck leads it into any pole or gap on the way. Two
poles whose inflated discs overlap leave a gap the barrier cannot pass; there the plan wedges,
both barriers fight, their slack takes over the cost and the solver spends thrust (the only
input the first stages' rows depend on) against them: campaign runs fell to the ground that
way. The route goes around instead.

Each pole is a disc of radius ``r + clearance``. The shortest path around discs runs along
their tangents; it is found on a visibility graph whose nodes are the corners of a polygon
circumscribing each disc (``SIDES`` corners, so every side lies outside its disc) plus the start
and the goal, with an edge wherever a straight segment clears every disc, searched by Dijkstra.
A disc that holds the start shrinks to just inside it: the way out still goes round its pole,
on the side the route needs (dropping it, as this once did, sent a drone that had drifted into
one disc of two overlapping ones straight through their closed gap: tune.yaml run 114). A disc
that holds the goal is left out of the edges to it (a deck next to a pole is still the goal).
No path at all (the goal walled in) gives the straight line, and the barrier stays the safety.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

SIDES = 12
SHRINK = 0.98  # a disc holding the start: this fraction of the start's distance from its centre


def route(start: np.ndarray, goal: np.ndarray, discs: np.ndarray) -> np.ndarray:
    """Polyline (K, 2) from ``start`` to ``goal`` (xy) clear of ``discs`` rows (x, y, radius).

    Rows with radius <= 0 are ignored. The straight segment when it is clear (K = 2).
    """
    a = np.asarray(start, dtype=float)[:2]
    b = np.asarray(goal, dtype=float)[:2]
    d = np.asarray(discs, dtype=float).reshape(-1, 3)
    d = d[d[:, 2] > 0].copy()
    straight = np.stack([a, b])
    if len(d) == 0:
        return straight
    reach = np.hypot(a[0] - d[:, 0], a[1] - d[:, 1])
    d[:, 2] = np.minimum(d[:, 2], SHRINK * reach)
    holds_b = _inside(b, d)
    if _clear(a[None], b[None], d, ~holds_b)[0]:
        return straight
    corners = _corners(d)
    corners = corners[~np.any(_inside_many(corners, d), axis=1)]
    nodes = np.vstack([a, b, corners])
    n = len(nodes)
    i, j = np.triu_indices(n, k=1)
    # which discs each edge must clear: all, but those holding the goal on edges to it
    use = np.ones((len(i), len(d)), dtype=bool)
    use[(i == 1) | (j == 1)] &= ~holds_b
    ok = _clear_each(nodes[i], nodes[j], d, use)
    length = np.hypot(*(nodes[j] - nodes[i]).T)
    adj: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for e in np.flatnonzero(ok):
        adj[i[e]].append((int(j[e]), float(length[e])))
        adj[j[e]].append((int(i[e]), float(length[e])))
    prev = _dijkstra(adj, 0, 1)
    if prev is None:
        return straight
    path = [1]
    while path[-1] != 0:
        path.append(prev[path[-1]])
    return nodes[path[::-1]]


def point_along(path: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (n, 2) at arc lengths ``s`` (clipped to the path) and the unit tangents there."""
    seg = np.diff(path, axis=0)
    seg_len = np.hypot(*seg.T)
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    s = np.clip(np.asarray(s, dtype=float), 0.0, cum[-1])
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    frac = np.where(seg_len[k] > 1e-12, (s - cum[k]) / np.maximum(seg_len[k], 1e-12), 0.0)
    points = path[k] + frac[:, None] * seg[k]
    tangents = seg[k] / np.maximum(seg_len[k], 1e-12)[:, None]
    return points, tangents


def path_length(path: np.ndarray) -> float:
    return float(np.sum(np.hypot(*np.diff(path, axis=0).T)))


def _corners(d: np.ndarray) -> np.ndarray:
    angles = (np.arange(SIDES) + 0.5) * (2 * math.pi / SIDES)
    # circumscribed: the sides touch the disc; a hair more keeps them strictly clear
    reach = d[:, 2] / math.cos(math.pi / SIDES) * (1 + 1e-6)
    xs = d[:, 0:1] + reach[:, None] * np.cos(angles)[None]
    ys = d[:, 1:2] + reach[:, None] * np.sin(angles)[None]
    return np.stack([xs.ravel(), ys.ravel()], axis=1)


def keep_out(points: np.ndarray, velocities: np.ndarray, discs: np.ndarray) -> None:
    """Move ``points`` (n, 2) lying inside ``discs`` rows (x, y, radius) to the nearest point
    outside all of them, and take from their ``velocities`` (n, 2) what points back in; both
    in place.

    The nearest point outside a union of discs is either a point's radial projection onto one
    circle or a crossing of two circles, whichever lies in no other disc. Pushed out of each
    disc in turn instead, a point between two overlapping discs went from one into the other
    (envelope run 102 hit a pole in APPROACH that way)."""
    d = np.asarray(discs, dtype=float).reshape(-1, 3)
    d = d[d[:, 2] > 0]
    if len(d) == 0 or len(points) == 0:
        return
    inside = np.any(_inside_many(points, d), axis=1)
    if not inside.any():
        return
    crossings = _crossings(d)
    for i in np.flatnonzero(inside):
        p = points[i].copy()
        off = p - d[:, 0:2]
        dist = np.maximum(np.hypot(off[:, 0], off[:, 1]), 1e-9)
        radial = d[:, 0:2] + (d[:, 2] / dist)[:, None] * off
        candidates = np.concatenate([radial, crossings])
        free = ~np.any(_inside_many(candidates, d), axis=1)
        if not free.any():
            continue  # walled in: left where it is, the barrier decides
        candidates = candidates[free]
        best = candidates[np.argmin(np.hypot(*(candidates - p).T))]
        points[i] = best
        step = best - p
        norm = float(np.hypot(*step))
        if norm > 1e-12:
            n = step / norm  # outward at the point it went to
            velocities[i] -= min(float(velocities[i] @ n), 0.0) * n


def _crossings(d: np.ndarray) -> np.ndarray:
    """The points (k, 2) where two circles of ``d`` (rows x, y, radius) cross."""
    out = []
    for a in range(len(d)):
        for b in range(a + 1, len(d)):
            c = d[b, 0:2] - d[a, 0:2]
            dist = float(np.hypot(*c))
            ra, rb = d[a, 2], d[b, 2]
            if dist < 1e-12 or dist >= ra + rb or dist <= abs(ra - rb):
                continue
            along = (dist * dist + ra * ra - rb * rb) / (2.0 * dist)
            half = math.sqrt(max(ra * ra - along * along, 0.0))
            u = c / dist
            mid = d[a, 0:2] + along * u
            perp = np.array([-u[1], u[0]])
            out += [mid + half * perp, mid - half * perp]
    return np.array(out).reshape(-1, 2)


def _inside(p: np.ndarray, d: np.ndarray) -> np.ndarray:
    return np.hypot(p[0] - d[:, 0], p[1] - d[:, 1]) < d[:, 2]


def _inside_many(points: np.ndarray, d: np.ndarray) -> np.ndarray:
    dist = np.hypot(points[:, None, 0] - d[None, :, 0], points[:, None, 1] - d[None, :, 1])
    return dist < d[None, :, 2] * (1 - 1e-9)


def _clear(a: np.ndarray, b: np.ndarray, d: np.ndarray, use: np.ndarray) -> np.ndarray:
    return _clear_each(a, b, d, np.broadcast_to(use, (len(a), len(d))))


def _clear_each(a: np.ndarray, b: np.ndarray, d: np.ndarray, use: np.ndarray) -> np.ndarray:
    """Per segment a->b: True when its distance to every used disc's centre >= the radius."""
    ab = (b - a)[:, None, :]  # (E, 1, 2)
    ac = d[None, :, 0:2] - a[:, None, :]  # (E, M, 2)
    den = np.maximum(np.sum(ab * ab, axis=2), 1e-18)
    t = np.clip(np.sum(ac * ab, axis=2) / den, 0.0, 1.0)
    closest = a[:, None, :] + t[..., None] * ab
    dist = np.hypot(*(closest - d[None, :, 0:2]).transpose(2, 0, 1))
    blocked = (dist < d[None, :, 2] * (1 - 1e-9)) & use
    return ~np.any(blocked, axis=1)


def _dijkstra(adj: list[list[tuple[int, float]]], src: int, dst: int) -> list[int] | None:
    dist = [math.inf] * len(adj)
    prev = [-1] * len(adj)
    dist[src] = 0.0
    heap = [(0.0, src)]
    while heap:
        du, u = heapq.heappop(heap)
        if u == dst:
            return prev
        if du > dist[u]:
            continue
        for v, w in adj[u]:
            if du + w < dist[v]:
                dist[v], prev[v] = du + w, u
                heapq.heappush(heap, (du + w, v))
    return None
