"""The campaign file: what loads, and bad input as an error naming the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from landerd.campaign.laws import Box, Choice, Normal, Poles, Uniform
from landerd.campaign.spec import campaign_from_dict, load_campaign
from landerd.config import ConfigError

CAMPAIGNS = Path(__file__).resolve().parents[2] / "configs" / "campaigns"


def _campaign(dispersions: dict, **top: object) -> dict:
    return {
        "name": "t",
        "seed": 1,
        "runs": 3,
        "scenarios": ["static"],
        **top,
        "dispersions": dispersions,
    }


def test_the_shipped_campaigns_load() -> None:
    paper = load_campaign(CAMPAIGNS / "paper.yaml")
    assert [s.name for s in paper.scenarios] == [
        "static",
        "static_obstacle",
        "moving",
        "moving_obstacle",
    ]
    envelope = load_campaign(CAMPAIGNS / "envelope.yaml")
    motions = {s.platform.motion.type for s in envelope.scenarios}
    assert motions == {"static", "line", "circle", "waypoints", "random"}
    keys = {d.key for d in envelope.dispersions}
    assert {"obstacles", "wind.mean", "drone.start", "config.daemon.rate_hz"} <= keys
    # issue 14: the truth's own airframe and both delays, drawn per run
    truth = {"truth.ground_effect_body", "truth.rotor_drag", "truth.motor_scales"}
    assert truth | {"mocap.latency", "truth.command_delay"} <= keys
    assert envelope.runs == 2000


def test_every_law_parses_onto_its_field() -> None:
    c = campaign_from_dict(
        _campaign(
            {
                "truth.mass_scale": {"uniform": [0.95, 1.1]},
                "wind.mean": {"normal": {"mean": [0, 0, 0], "std": [0.5, 0.5, 0]}},
                "wind.gust_std": {"normal": {"mean": 0.3, "std": 0.1}},
                "drone.start": {"box": [[-1, -1, 0], [1, 1, 0]]},
                "config.daemon.rate_hz": {"choice": [10, 20]},
                "operator.land_retries": {"uniform": [0, 3]},
                "obstacles": {"poles": {"count": [0, 3]}},
            }
        )
    )
    laws = {d.key: d.law for d in c.dispersions}
    assert isinstance(laws["truth.mass_scale"], Uniform)
    assert isinstance(laws["wind.mean"], Normal) and laws["wind.mean"].vector
    assert isinstance(laws["wind.gust_std"], Normal) and not laws["wind.gust_std"].vector
    assert isinstance(laws["drone.start"], Box)
    assert isinstance(laws["config.daemon.rate_hz"], Choice)
    retries = laws["operator.land_retries"]
    assert isinstance(retries, Uniform) and retries.integer  # an integer field draws integers
    assert isinstance(laws["obstacles"], Poles) and laws["obstacles"].count == (0, 3)


@pytest.mark.parametrize(
    ("dispersions", "top", "key", "words"),
    [
        ({}, {"seeds": 3}, "seeds", "unknown key"),
        ({}, {"runs": 0}, "runs", ">= 1"),
        ({}, {"scenarios": ["no_such_scenario"]}, "scenarios", "no built-in scenario"),
        ({"truth.mass_scael": {"uniform": [1, 2]}}, {}, "dispersions.truth.mass_scael", "no such"),
        ({"config.daemon.rate": {"choice": [10]}}, {}, "dispersions.config.daemon.rate", "no such"),
        (
            {"truth.mass_scale": {"gauss": [1, 2]}},
            {},
            "dispersions.truth.mass_scale",
            "unknown law",
        ),
        (
            {"truth.mass_scale": {"uniform": [1.2, 1.0]}},
            {},
            "dispersions.truth.mass_scale.uniform",
            "lo must be <= hi",
        ),
        (
            {"truth.mass_scale": {"uniform": [-0.5, 1.0]}},
            {},
            "dispersions.truth.mass_scale",
            "impossible",
        ),
        (
            {"truth.mass_scale": {"box": [[1], [2]]}},
            {},
            "dispersions.truth.mass_scale",
            "scalar field",
        ),
        ({"drone.start": {"uniform": [0, 1]}}, {}, "dispersions.drone.start", "vector field"),
        ({"drone.start": {"box": [[0, 0], [1, 1]]}}, {}, "dispersions.drone.start", "3 elements"),
        (
            {"wind.mean": {"normal": {"mean": [0, 0, 0], "std": [1, 1]}}},
            {},
            "dispersions.wind.mean.normal",
            "same shape",
        ),
        (
            {"wind.gust_std": {"normal": {"mean": 0.1, "std": -1}}},
            {},
            "dispersions.wind.gust_std.normal.std",
            ">= 0",
        ),
        (
            {"config.daemon.rate_hz": {"choice": [10, 0]}},
            {},
            "dispersions.config.daemon.rate_hz",
            "impossible",
        ),
        ({"operator.land": {"uniform": [5, 70]}}, {}, "dispersions.operator.land", "time_limit"),
        ({"obstacles": {"uniform": [0, 3]}}, {}, "dispersions.obstacles", "poles"),
        (
            {"obstacles": {"poles": {"count": [0, 3], "size": 1}}},
            {},
            "dispersions.obstacles.poles.size",
            "unknown key",
        ),
        ({"truth.mass_scale": {"poles": {}}}, {}, "dispersions.truth.mass_scale", "obstacles"),
    ],
)
def test_bad_input_is_an_error_naming_the_key(
    dispersions: dict, top: dict, key: str, words: str
) -> None:
    with pytest.raises(ConfigError) as err:
        campaign_from_dict(_campaign(dispersions, **top), file="c.yaml")
    assert err.value.key == key, str(err.value)
    assert words in str(err.value)


def test_the_fingerprint_follows_what_decides_a_run_and_not_the_run_count() -> None:
    a = campaign_from_dict(_campaign({"truth.mass_scale": {"uniform": [1, 1.1]}}))
    b = campaign_from_dict(_campaign({"truth.mass_scale": {"uniform": [1, 1.1]}}, runs=50))
    c = campaign_from_dict(_campaign({"truth.mass_scale": {"uniform": [1, 1.2]}}))
    d = campaign_from_dict(_campaign({"truth.mass_scale": {"uniform": [1, 1.1]}}, seed=2))
    assert a.fingerprint() == b.fingerprint()
    assert len({a.fingerprint(), c.fingerprint(), d.fingerprint()}) == 3
