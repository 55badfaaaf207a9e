"""One run's record (campaign/fly.py run_record): what each field means, from a real result."""

from __future__ import annotations

import pytest

from landerd.campaign.draw import draw_run
from landerd.campaign.fly import run_record
from landerd.campaign.spec import campaign_from_dict
from landerd.sim.runner import RunResult
from landerd.sim.world import Touchdown


def _run():
    c = campaign_from_dict(
        {"name": "t", "seed": 5, "scenarios": ["static"], "dispersions": {}, "runs": 1}
    )
    return draw_run(c, 0)


def _landed(seed: int, min_clearance: float, touchdowns: list[Touchdown]) -> RunResult:
    return RunResult(
        scenario="static",
        seed=seed,
        outcome="landed",
        fpe=0.012,
        min_clearance=min_clearance,
        collided=False,
        touchdown_speed=0.3,
        touchdowns=touchdowns,
    )


def test_the_clearance_is_beyond_the_spec_margin_and_the_contacts_are_the_fastest() -> None:
    run = _run()
    margin = run.config.controller.safety_margin
    assert margin == pytest.approx(0.30)  # the spec's margin, which the verdict counts against
    result = _landed(
        run.seed,
        min_clearance=0.75,  # drone centre to the pole's surface
        touchdowns=[
            Touchdown(t=3.0, where="ground", fpe=2.0, speed=1.4),  # a dive, climbed out of
            Touchdown(t=9.0, where="deck", fpe=0.012, speed=0.3),
        ],
    )
    record = run_record(run, result, "landed")
    assert record["clearance_m"] == pytest.approx(0.75 - margin)
    assert record["landed"] and record["fpe_m"] == pytest.approx(0.012)
    assert record["contact_speed_max_mps"] == pytest.approx(1.4)
    inside = _landed(run.seed, min_clearance=margin - 0.02, touchdowns=[])
    assert run_record(run, inside, "landed")["clearance_m"] == pytest.approx(-0.02)
    assert run_record(run, None, "failed: boom")["clearance_m"] is None
