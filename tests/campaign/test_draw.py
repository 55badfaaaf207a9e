"""Run i is decided by (campaign seed, i) alone, and its values follow the laws."""

from __future__ import annotations

import math

import numpy as np

from landerd.campaign.draw import draw_run
from landerd.campaign.spec import campaign_from_dict
from landerd.sim.world import platform_track


def _campaign(dispersions: dict, scenarios: list[str] | None = None, seed: int = 3):
    return campaign_from_dict(
        {
            "name": "t",
            "seed": seed,
            "scenarios": scenarios or ["static", "moving", "circle"],
            "dispersions": dispersions,
        }
    )


LAWS = {
    "truth.mass_scale": {"uniform": [0.9, 1.1]},
    "wind.mean": {"normal": {"mean": [0.5, 0, 0], "std": [0.3, 0.3, 0]}},
    "drone.start": {"box": [[-1, -1, 0], [1, 1, 0]]},
    "config.daemon.rate_hz": {"choice": [10, 20]},
}


def test_a_run_is_the_same_whatever_was_drawn_before_it() -> None:
    c = _campaign(LAWS)
    forward = [draw_run(c, i).drawn for i in range(20)]
    backward = [draw_run(c, i).drawn for i in reversed(range(20))][::-1]
    assert forward == backward
    assert draw_run(c, 7).seed == draw_run(c, 7).seed
    assert len({draw_run(c, i).seed for i in range(20)}) == 20
    assert len({d["truth.mass_scale"] for d in forward}) == 20
    other = _campaign(LAWS, seed=4)
    assert draw_run(other, 7).drawn != forward[7]


def test_adding_a_dispersion_leaves_the_other_draws_as_they_were() -> None:
    a = _campaign(LAWS)
    b = _campaign({**LAWS, "truth.thrust_scale": {"uniform": [0.9, 1.0]}})
    for i in range(10):
        da, db = draw_run(a, i).drawn, draw_run(b, i).drawn
        assert {k: db[k] for k in da} == da


def test_the_values_follow_the_laws_and_reach_the_scenario_and_the_config() -> None:
    c = _campaign(LAWS)
    runs = [draw_run(c, i) for i in range(300)]
    mass = np.array([r.scenario.truth.mass_scale for r in runs])
    assert mass.min() >= 0.9 and mass.max() <= 1.1 and mass.max() - mass.min() > 0.15
    wind = np.array([r.scenario.wind.mean for r in runs])
    assert abs(wind[:, 0].mean() - 0.5) < 0.06 and abs(wind[:, 0].std() - 0.3) < 0.05
    assert np.all(wind[:, 2] == 0.0)
    start = np.array([r.scenario.drone.start for r in runs])
    assert np.all(np.abs(start[:, :2]) <= 1.0) and np.all(start[:, 2] == 0.0)
    rates = {r.config.daemon.rate_hz for r in runs}
    assert rates == {10.0, 20.0}
    names = [r.scenario.name for r in runs]
    assert {names.count(n) for n in ("static", "moving", "circle")} <= set(range(75, 126))
    for r in runs[:5]:
        assert r.drawn["truth.mass_scale"] == r.scenario.truth.mass_scale


def test_a_normal_is_drawn_again_outside_what_the_field_takes() -> None:
    c = _campaign({"truth.mass_scale": {"normal": {"mean": 0.1, "std": 0.5}}})
    mass = [draw_run(c, i).scenario.truth.mass_scale for i in range(200)]
    assert min(mass) > 0.0  # the field's limit: > 0
    assert sum(m > 0.6 for m in mass) > 10  # and the law's spread is there


def test_the_platform_speed_of_a_line_sets_its_velocity_along_the_line() -> None:
    c = _campaign({"platform.motion.speed": {"uniform": [0.5, 2.0]}}, scenarios=["moving"])
    for i in range(5):
        run = draw_run(c, i)
        vx, vy = run.scenario.platform.motion.velocity
        assert math.isclose(math.hypot(vx, vy), run.drawn["platform.motion.speed"])
        assert vy == 0.0 and vx > 0  # moving.yaml crosses along +x


def test_poles_stand_between_the_start_and_the_deck_and_clear_of_both() -> None:
    c = _campaign(
        {
            "obstacles": {"poles": {"count": [1, 3], "radius": [0.1, 0.3], "clearance": 0.4}},
            "drone.start": {"box": [[-1, -1, 0], [1, 1, 0]]},
        },
        scenarios=["static", "moving", "random"],
    )
    counts = []
    for i in range(12):
        run = draw_run(c, i)
        poles = run.scenario.obstacles
        counts.append(len(poles))
        assert run.drawn["obstacles"] == [[*p.position, p.radius] for p in poles]
        track = platform_track(run.scenario, run.seed)[: round((7.0 + 20.0) / 0.1) + 1]
        start = np.array(run.scenario.drone.start[:2])
        for p in poles:
            centre = np.array(p.position)
            assert 0.1 <= p.radius <= 0.3
            assert np.hypot(*(centre - start)) >= p.radius + 0.25 + 0.4
            deck = np.min(np.hypot(*(track[:, :2] - centre).T))
            assert deck >= p.radius + 0.5 * math.hypot(0.8, 0.8) + 0.4
    # a pushed cart may have just crossed the line to the drone: no place left there then
    assert max(counts) >= 2 and sum(n >= 1 for n in counts) >= 9
