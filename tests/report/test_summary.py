"""The summary's arithmetic on a flight of hand-made StepResults written by the real Recorder."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from landerd.config import Config, to_dict
from landerd.io.recorder import Recorder
from landerd.report.load import load_flight
from landerd.report.summary import summarise
from landerd.types import (
    NX,
    Event,
    Observations,
    ObstacleObs,
    Setpoint,
    Solution,
    SolveStatus,
    StepResult,
)

T0 = 2038.9861234  # a monotonic clock: neither 0 nor round (daemon copies must still match)
TICK = 0.1
MISSING = (12, 13)  # ticks never recorded (dropped)
TOUCHDOWN_TICK = 20
SLOW_TICK = 8  # its solve took longer than the deadline
FAILED_TICK = 3  # no answer: the shifted plan flew
MARGIN = 0.25  # not the default 0.30: must come from the file's config
CLOCK_OFFSET = 1.765e9 + 0.123456789  # wall minus monotonic, as a daemon has it


def _phase(i: int) -> str:
    if i < 5:
        return "HOLD"
    if i < TOUCHDOWN_TICK:
        return "DESCEND"
    return "TOUCHDOWN" if i == TOUCHDOWN_TICK else "LANDED"


def _xy(i: int) -> tuple[float, float]:
    if i == 7:
        return 1.0, 2.45  # closest to the pole at (1, 3), r 0.2: clearance 0.35
    if i == TOUCHDOWN_TICK:
        return 1.03, 2.04  # 5 cm from the deck centre (1, 2)
    return 1.0 + 0.001 * i, 2.0 - 0.002 * i


def _touchdown_event(t: float, fpe: float | None) -> Event:
    data = {"from": "DESCEND", "to": "TOUCHDOWN", "reason": "on the deck"}
    if fpe is not None:
        data["fpe"] = fpe
    return Event(
        t, "transition", "DESCEND -> TOUCHDOWN: on the deck (0.010 m, 0.050 m off centre)", data
    )


def _record(path: Path, event_fpe: float | None = None) -> None:
    config = Config()
    config = dataclasses.replace(
        config, controller=dataclasses.replace(config.controller, safety_margin=MARGIN)
    )
    rec_cfg = dataclasses.replace(config.recorder, log_dir=str(path.parent), fsync=False)
    obs = Observations(obstacles=(ObstacleObs(np.array([1.0, 3.0]), 0.2),))
    n = config.controller.horizon_steps
    with Recorder(rec_cfg, {"config": to_dict(config)}, path, clock_offset=CLOCK_OFFSET) as rec:
        for i in range(26):
            if i in MISSING:
                continue
            t = T0 + i * TICK
            x = np.zeros(NX)
            x[0:2] = _xy(i)
            x[2] = max(0.38, 1.0 - 0.04 * i)
            events: tuple[Event, ...] = ()
            solution = None
            fallback = ""
            if i == FAILED_TICK:
                events = (Event(t, "solver_failure", "solve failed (no answer), 1 in a row"),)
                fallback = "shifted_plan"
                # what the daemon writes for a worker answer that came after the deadline
                rec.record("/landerd/solve", t, {"reason": "late", "latency": 0.071})
                rec.record("/landerd/solve", t, {"reason": "busy", "latency": 0.0})
            elif i < TOUCHDOWN_TICK:
                solve_time = 0.08 if i == SLOW_TICK else 0.001 * (i + 1)
                solution = Solution(
                    np.full(4, 2.0),
                    np.tile(x, (n + 1, 1)),
                    np.full((n, 4), 2.0),
                    SolveStatus.OK,
                    2,
                    solve_time,
                    solver="rti",
                )
            if i == TOUCHDOWN_TICK:
                events = (_touchdown_event(t, event_fpe),)
                # the daemon logs each step's events again, and some of its own
                rec.record(
                    "/landerd/events",
                    t,
                    {"kind": "transition", "message": events[0].message, "data": events[0].data},
                )
                rec.record(
                    "/landerd/events",
                    t,
                    {"kind": "prepare_failed", "message": "ValueError: x", "data": {}},
                )
            setpoint = Setpoint(t, np.zeros(3), 5.0, 0.4)
            step = StepResult(
                t=t,
                phase=_phase(i),
                setpoint=setpoint,
                events=events,
                estimate=x,
                platform_position=np.array([1.0, 2.0, 0.3]),
                platform_velocity=np.zeros(3),
                platform_prediction=np.tile([1.0, 2.0, 0.3], (n + 1, 1)),
                solution=solution,
                fallback=fallback,
            )
            rec.record_step(step, obs)


@pytest.fixture()
def summary(tmp_path: Path) -> dict:
    path = tmp_path / "made.mcap"
    _record(path)
    return summarise(load_flight(path))


def test_fpe_is_the_touchdown_ticks_offset(summary: dict):
    assert summary["outcome"] == "landed"
    assert summary["fpe_m"] == pytest.approx(0.05, abs=1e-12)
    td = summary["touchdown"]
    assert td["t"] == pytest.approx(TOUCHDOWN_TICK * TICK)
    assert td["drone_xy"] == pytest.approx([1.03, 2.04])
    gear = Config().vehicle.gear_height
    assert td["feet_height_m"] == pytest.approx(0.38 - gear - 0.3)
    assert td["vz_rel_m_s"] == pytest.approx(0.0)
    assert "estimate" in td["fpe_source"]


def test_fpe_recorded_in_the_event_wins(tmp_path: Path):
    path = tmp_path / "made.mcap"
    _record(path, event_fpe=0.042)
    s = summarise(load_flight(path))
    assert s["fpe_m"] == pytest.approx(0.042)
    assert s["touchdown"]["fpe_source"] == "touchdown event: data.fpe"


def test_phases_solver_clearance_failsafes_logging(summary: dict):
    phases = [(p["phase"], round(p["duration_s"], 6)) for p in summary["phases"]]
    assert phases == [("HOLD", 0.5), ("DESCEND", 1.5), ("TOUCHDOWN", 0.1), ("LANDED", 0.5)]
    sv = summary["solver"]
    solves = [0.08 if i == SLOW_TICK else 0.001 * (i + 1) for i in range(TOUCHDOWN_TICK)]
    solves = [s for i, s in enumerate(solves) if i != FAILED_TICK and i not in MISSING]
    assert sv["answers_used"] == len(solves)
    assert sv["over_deadline"] == 1
    assert sv["solve_ms"]["max"] == pytest.approx(80.0)
    assert sv["solve_ms"]["p50"] == pytest.approx(1e3 * float(np.median(solves)))
    assert sv["solver_failures"] == 1
    assert sv["fallback_ticks"] == {"shifted_plan": 1}
    assert sv["status"] == {"ok": len(solves)}
    assert sv["daemon_solve_reasons"] == {"late": 1, "busy": 1}
    assert sv["late_answers_latency_ms"]["max"] == pytest.approx(71.0)
    ob = summary["obstacles"]
    assert ob["safety_margin_m"] == MARGIN
    assert ob["min_clearance_m"] == pytest.approx(0.35)
    assert ob["at_t"] == pytest.approx(0.7)
    assert ob["margin_kept"] is True
    assert ob["predicted_min_clearance_m"] == pytest.approx(0.35)
    fs = summary["failsafes"]
    assert fs["by_kind"] == {"solver_failure": 1, "prepare_failed": 1}
    daemon = next(e for e in fs["events"] if e["kind"] == "prepare_failed")
    assert daemon["t"] == pytest.approx(TOUCHDOWN_TICK * TICK)  # log time minus clock offset
    lg = summary["logging"]
    assert lg["missing_ticks"] == len(MISSING)
    assert lg["longest_gap_s"] == pytest.approx(3 * TICK)
    assert lg["file_complete"] is True
    assert summary["config_from_file"] is True


def test_daemon_copies_of_step_events_are_not_counted_twice(tmp_path: Path):
    path = tmp_path / "made.mcap"
    _record(path)
    flight = load_flight(path)
    touchdowns = [e for e in flight.events if e.data.get("to") == "TOUCHDOWN"]
    assert len(touchdowns) == 1 and touchdowns[0].tick is not None
    assert [e.kind for e in flight.events if e.tick is None] == ["prepare_failed"]


def test_a_flight_that_never_flew_still_reports(tmp_path: Path):
    """No pose, no platform, no solve (the daemon ran idle): every figure and the summary."""
    from landerd.cli import main as cli_main
    from landerd.report.figures import FIGURES

    path = tmp_path / "idle.mcap"
    rec_cfg = dataclasses.replace(Config().recorder, log_dir=str(tmp_path), fsync=False)
    with Recorder(rec_cfg, path=path, clock_offset=CLOCK_OFFSET) as rec:
        for i in range(5):
            rec.record_step(StepResult(t=T0 + i * TICK, phase="IDLE", setpoint=None))
    out = tmp_path / "report"
    assert cli_main(["report", str(path), "--out", str(out)]) == 0
    s = summarise(load_flight(path))
    assert s["outcome"] == "not flown" and s["fpe_m"] is None and s["obstacles"] is None
    assert s["solver"]["answers_used"] == 0 and s["config_from_file"] is False
    assert all((out / f"{name}.png").stat().st_size > 5000 for name in FIGURES)
