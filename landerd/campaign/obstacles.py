"""Poles for a run: on the way from the drone's start to the deck, never on either.

The line runs from the drone's start to where the deck is when the operator asks to land
(``operator.land``): the drone's approach starts there. A pole that would stand within
``clearance`` (beyond both surfaces) of the drone's start, of the deck anywhere on its path
until ``LANDING_WINDOW`` after the land command (the built-ins land within ~15 s of it; a
pushed cart wanders everywhere given a minute), or of another pole is drawn again, up to a
few times; a pole that finds no place is left out, so a run may carry fewer poles than drawn
(its record lists those flown).
"""

from __future__ import annotations

import math

import numpy as np

from landerd.campaign.laws import Poles
from landerd.sim.scenario import Obstacle, Scenario
from landerd.sim.world import platform_track

_TRIES = 50
LANDING_WINDOW = 20.0  # s after operator.land


def draw_poles(
    law: Poles,
    scenario: Scenario,
    world_seed: int,
    drone_radius: float,
    rng: np.random.Generator,
) -> list[Obstacle]:
    count = int(rng.integers(law.count[0], law.count[1], endpoint=True))
    if count == 0:
        return []
    every = 0.1
    until = scenario.operator.land + LANDING_WINDOW
    track = platform_track(scenario, world_seed, every, until)[:, :2]
    aim = track[min(len(track) - 1, round(scenario.operator.land / every))]
    start = np.array(scenario.drone.start[:2], dtype=float)
    line = aim - start
    length = float(np.hypot(*line))
    direction = line / length if length > 1e-9 else np.array([1.0, 0.0])
    side = np.array([-direction[1], direction[0]])
    deck_reach = 0.5 * math.hypot(*scenario.platform.deck.size)
    poles: list[Obstacle] = []
    for _ in range(count):
        for _ in range(_TRIES):
            radius = float(rng.uniform(*law.radius))
            along = float(rng.uniform(*law.along))
            offset = float(rng.uniform(*law.offset))
            centre = start + along * line + offset * side
            if _fits(centre, radius, start, track, poles, drone_radius, deck_reach, law.clearance):
                poles.append(Obstacle(position=(float(centre[0]), float(centre[1])), radius=radius))
                break
    return poles


def _fits(
    centre: np.ndarray,
    radius: float,
    start: np.ndarray,
    track: np.ndarray,
    poles: list[Obstacle],
    drone_radius: float,
    deck_reach: float,
    clearance: float,
) -> bool:
    if float(np.hypot(*(centre - start))) < radius + drone_radius + clearance:
        return False
    if float(np.min(np.hypot(*(track - centre).T))) < radius + deck_reach + clearance:
        return False
    return all(
        math.hypot(centre[0] - p.position[0], centre[1] - p.position[1])
        >= radius + p.radius + clearance
        for p in poles
    )
