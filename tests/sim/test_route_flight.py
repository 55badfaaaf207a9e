"""Two poles on the straight way to the deck, too close together to pass between: the carrot's
route goes around them, so the drone lands and never comes inside the 0.30 m margin.

The two flights are runs of a tuning campaign (seed 1414, runs 5 and 34: the gaps are 0.60 and
0.66 m between the surfaces, the barrier needs 2 x 0.30 plus its buffers, in gusty wind on a
dispersed airframe). Straight at the deck the drone wedged between the poles, the barriers'
slack took over the cost and the plan spent thrust against them: it hit a pole or fell."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

from landerd.campaign.draw import DrawnRun, with_values
from landerd.campaign.fly import fly_drawn
from landerd.config import Config
from landerd.sim.scenario import Obstacle, builtin

MARGIN = 0.30  # the spec's safety margin, centre to pole surface

RUNS: dict[str, tuple[int, dict[str, Any], list[list[float]]]] = {
    "run 5": (
        805394245,
        {
            "config.daemon.rate_hz": 10,
            "drone.start": [-0.8531738354479916, 0.7428940800749331, 0.0],
            "drone.yaw": -0.5428100129103792,
            "mocap.latency": 0.031137275560090497,
            "mocap.position_std": 0.001888278078160143,
            "operator.arm": 2.1874148472709685,
            "truth.ground_effect_body": 1.1894433040675227,
            "truth.inertia_scale": 0.714506462922311,
            "truth.mass_scale": 1.00050445553105,
            "truth.motor_scales": [1.0395, 1.0095, 0.9644, 0.9779],
            "truth.motor_tau": 0.027306149010760124,
            "truth.rotor_drag": 0.0022984120604611457,
            "truth.thrust_scale": 0.9930294589163868,
            "wind.gust_std": 0.8417479705314403,
            "wind.mean": [-0.9240520368890953, -0.45162223173987304, 0.0],
        },
        [[0.9983, 0.6252, 0.2258], [0.0905, 0.1607, 0.1919]],
    ),
    "run 34": (
        3516847015,
        {
            "config.daemon.rate_hz": 20,
            "drone.start": [0.675833816885063, -0.5279049725667079, 0.0],
            "drone.yaw": -0.09804980370779592,
            "mocap.latency": 0.027586573603946864,
            "mocap.position_std": 0.0024333706380734437,
            "operator.arm": 2.722733219178197,
            "truth.ground_effect_body": 1.1902706449838851,
            "truth.inertia_scale": 1.3195972258153534,
            "truth.mass_scale": 1.0334884253791106,
            "truth.motor_scales": [1.0374, 0.9645, 0.9786, 0.9886],
            "truth.motor_tau": 0.03935741751676312,
            "truth.rotor_drag": 0.0031751073249152583,
            "truth.thrust_scale": 0.9994763558298554,
            "wind.gust_std": 0.5624163427539145,
            "wind.mean": [-0.573256762983329, 0.39530994771331246, 0.0],
        },
        [[1.5893, -0.8993, 0.1171], [1.7721, 0.0094, 0.1560]],
    ),
}


@pytest.mark.parametrize("name", sorted(RUNS))
def test_a_gap_too_narrow_to_pass_is_flown_around(name: str) -> None:
    seed, values, poles = RUNS[name]
    scenario, config = with_values(builtin("static"), Config(), values)
    obstacles = tuple(Obstacle(position=(x, y), radius=r) for x, y, r in poles)
    scenario = dataclasses.replace(scenario, obstacles=obstacles)
    run = DrawnRun(index=0, scenario=scenario, config=config, seed=seed, drawn={})
    result = fly_drawn(run)
    assert result.outcome == "landed", result.outcome
    assert not result.collided
    assert result.min_clearance is not None and result.min_clearance >= MARGIN, result.min_clearance
