"""The verdict: exact binomial bounds, outcomes as they come, the safety counts, the worst runs."""

from __future__ import annotations

import pytest

from landerd.campaign.verdict import HARD_CONTACT_MPS, clopper_pearson, format_verdict, verdict


def _rec(
    run: int, outcome: str = "landed", fpe: float | None = 0.02, clearance=None, guard=0
) -> dict:
    return {
        "guard_brakes": guard,
        "run": run,
        "scenario": "static",
        "outcome": outcome,
        "landed": outcome == "landed",
        "fpe_m": fpe if outcome == "landed" else None,
        "clearance_m": clearance,
        "collided": outcome == "collided",
        "timing": {"cpu_s": 1.5},
    }


@pytest.mark.parametrize(
    ("k", "n", "lo", "hi"),
    [  # reference values of the exact (Clopper-Pearson) interval
        (0, 10, 0.0, 0.30850),
        (10, 10, 0.69150, 1.0),
        (5, 10, 0.18709, 0.81291),
        (95, 100, 0.88716, 0.98357),
    ],
)
def test_clopper_pearson(k: int, n: int, lo: float, hi: float) -> None:
    got = clopper_pearson(k, n)
    assert got == pytest.approx((lo, hi), abs=1e-5)


def test_a_hard_contact_counts_though_the_run_landed() -> None:
    """A dive into the ground at 3 m/s that the drone climbed out of and then landed: landed,
    no collision, one hard contact; a landing at the threshold is not one."""
    records = [_rec(i) for i in range(3)]
    records[0]["contact_speed_max_mps"] = 3.4
    records[1]["contact_speed_max_mps"] = HARD_CONTACT_MPS
    v = verdict(records, engine="local", workers=1, wall_s=1.0)
    assert v["landed"] == 3 and v["collisions"] == 0
    assert v["hard_contacts"] == 1 and v["contact_speed_max_mps"] == pytest.approx(3.4)
    assert "faster than 1.0 m/s down in 1 runs (the fastest 3.40 m/s)" in format_verdict(v)


def test_the_verdict_counts_every_outcome_and_the_safety_margin() -> None:
    records = [_rec(i, fpe=0.01 * (i + 1)) for i in range(6)]
    records += [
        _rec(6, "arm refused: PreArm: EKF not ready", clearance=0.4),
        _rec(7, "timed out in TRACK"),
        _rec(8, "collided", clearance=-0.08),
        _rec(9, "landed", fpe=0.2, clearance=-0.02, guard=3),  # landed, but inside the margin
    ]
    records[0]["guard_brakes"] = 2
    del records[1]["guard_brakes"]  # a record from before the guard
    v = verdict(records, engine="local", workers=2, wall_s=12.0)
    assert v["runs"] == 10 and v["landed"] == 7 and v["success_rate"] == pytest.approx(0.7)
    assert v["success_ci95"] == pytest.approx(clopper_pearson(7, 10))
    assert v["outcomes"] == {
        "arm refused: PreArm: EKF not ready": 1,
        "collided": 1,
        "landed": 7,
        "timed out in TRACK": 1,
    }
    assert v["fpe_m"]["max"] == pytest.approx(0.2)
    assert v["fpe_m"]["mean"] == pytest.approx((0.21 + 0.2) / 7)
    assert v["min_clearance_m"] == pytest.approx(-0.08)
    assert v["margin_violations"] == 2 and v["collisions"] == 1
    assert v["guard_runs"] == 2 and v["guard_brakes"] == 5
    assert v["hard_contacts"] == 0 and v["contact_speed_max_mps"] is None  # none recorded
    worst = [w["run"] for w in v["worst"]]
    assert worst[0] == 8  # the collision first
    assert set(worst[1:3]) == {6, 7}  # then what did not land
    assert worst[3] == 9  # then the margin violation
    assert v["landings_per_core_minute"] == pytest.approx(60 * 10 / 15.0)
    assert set(v["worst"][0]) == {"run", "scenario", "outcome", "fpe_m", "clearance_m"}
    assert (v["engine"], v["workers"], v["wall_s"]) == ("local", 2, 12.0)
