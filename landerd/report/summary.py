"""The numbers of a flight: outcome, FPE, closest approach, phases, solver, failsafes, logging.

FPE (final position error) is the one the mission decided touchdown with: the horizontal
distance between the drone estimate and the platform estimate at the tick whose step carries
the ``transition`` event into TOUCHDOWN (the event's own ``fpe`` datum if a recorder ever
writes one). The simulator's truth FPE is not in a flight file; ``landerd bench landing``
reports that one.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from landerd.io.jsonable import to_jsonable
from landerd.report.load import EventRecord, Flight

TOUCHDOWN = "TOUCHDOWN"
ABORT_PHASES = ("ABORT", "FAILSAFE")
# Event kinds that are the normal course of a flight; every other kind is a failure or warning.
ROUTINE_KINDS = frozenset(
    {
        "transition",  # except into ABORT / FAILSAFE
        "command",
        "operator_command",
        "link_up",
        "link_ready",
        "origin_set",
        "worker_ready",
    }
)
MD_EVENTS = 40  # failsafe events listed in summary.md (all are in summary.json)
HANDOVER_ACTIONS = frozenset({"set_mode_land", "set_mode_hold"})


@dataclass(frozen=True, slots=True)
class Touchdown:
    tick: int
    t: float
    fpe: float  # m
    source: str  # where the number comes from
    message: str  # the touchdown event's text


def touchdown(flight: Flight) -> Touchdown | None:
    """The first transition into TOUCHDOWN and its FPE (None: the flight never touched down)."""
    for ev in flight.events:
        if ev.kind != "transition" or ev.data.get("to") != TOUCHDOWN or ev.tick is None:
            continue
        recorded = ev.data.get("fpe")
        if isinstance(recorded, (int, float)) and math.isfinite(recorded):
            return Touchdown(
                ev.tick, ev.t, float(recorded), "touchdown event: data.fpe", ev.message
            )
        x, p = flight.estimate[ev.tick, 0:2], flight.platform[ev.tick, 0:2]
        fpe = float(np.linalg.norm(x - p))
        source = "touchdown tick: |estimate xy - platform estimate xy| (the mission's decision)"
        return Touchdown(ev.tick, ev.t, fpe, source, ev.message)
    return None


def outcome(flight: Flight, td: Touchdown | None) -> str:
    """landed | aborted | incomplete | not flown."""
    phases = set(flight.phase)
    if td is not None:
        return "landed"
    if phases & set(ABORT_PHASES):
        return "aborted"
    if phases <= {"IDLE", ""}:
        return "not flown"
    return "incomplete"


def phase_segments(flight: Flight) -> list[dict[str, Any]]:
    """Consecutive runs of one phase: name, start, end (the next phase's start), duration."""
    segs: list[dict[str, Any]] = []
    t_end = float(flight.t[-1]) + flight.settings.tick
    for i, name in enumerate(flight.phase):
        if segs and segs[-1]["phase"] == name:
            continue
        if segs:
            segs[-1]["end"] = float(flight.t[i])
        segs.append({"phase": name, "start": float(flight.t[i]), "end": t_end})
    for s in segs:
        s["duration"] = s["end"] - s["start"]
    return segs


def clearance(flight: Flight) -> dict[str, Any] | None:
    """Closest approach of the drone estimate (and of any horizon) to an obstacle surface."""
    margin = flight.settings.safety_margin
    best: tuple[float, float, np.ndarray] | None = None  # (clearance, t, obstacle)
    for i, obs in enumerate(flight.obstacles):
        x = flight.estimate[i, 0:2]
        if obs.size == 0 or not np.all(np.isfinite(x)):
            continue
        d = np.linalg.norm(obs[:, 0:2] - x, axis=1) - obs[:, 2]
        j = int(np.argmin(d))
        if best is None or d[j] < best[0]:
            best = (float(d[j]), float(flight.t[i]), obs[j])
    if best is None:
        return None
    predicted = math.inf
    for h in flight.horizons:
        obs = flight.obstacles[h.tick]
        if obs.size == 0:
            continue
        xy = h.x_pred[:, 0:2]
        d = np.linalg.norm(xy[:, None, :] - obs[None, :, 0:2], axis=2) - obs[None, :, 2]
        if np.any(np.isfinite(d)):
            predicted = min(predicted, float(np.nanmin(d)))
    c, t, o = best
    return {
        "min_clearance_m": c,
        "safety_margin_m": margin,
        "margin_kept": c >= margin,
        "clearance_minus_margin_m": c - margin,
        "at_t": t - flight.t0,
        "obstacle": {"x": float(o[0]), "y": float(o[1]), "r": float(o[2])},
        "predicted_min_clearance_m": predicted if math.isfinite(predicted) else None,
    }


def _stats_ms(values: np.ndarray) -> dict[str, float | None]:
    return stats(values[np.isfinite(values)] * 1e3, (50, 90, 99))


def stats(values: np.ndarray, percentiles: tuple[int, ...]) -> dict[str, float | None]:
    """mean, the given percentiles (``p50``...) and max of ``values`` (all None when empty)."""
    keys = ["mean", *(f"p{q}" for q in percentiles), "max"]
    if values.size == 0:
        return dict.fromkeys(keys)
    out: dict[str, float | None] = {"mean": float(np.mean(values))}
    out.update({f"p{q}": float(np.percentile(values, q)) for q in percentiles})
    out["max"] = float(np.max(values))
    return out


def solver_stats(flight: Flight) -> dict[str, Any]:
    st = flight.solve_time
    used = np.isfinite(st)
    deadline = flight.settings.solve_deadline
    it = flight.iterations[np.isfinite(flight.iterations)]
    slack = flight.slack[np.isfinite(flight.slack)]
    failures = [e for e in flight.events if e.kind == "solver_failure"]
    return {
        "solver": sorted({s for s in flight.solver if s}),
        "answers_used": int(used.sum()),
        "status": dict(Counter(s for s in flight.status if s)),
        "solve_ms": _stats_ms(st),
        "deadline_ms": deadline * 1e3,
        "over_deadline": int(np.sum(st[used] > deadline)),
        "iterations": {
            "mean": float(np.mean(it)) if it.size else None,
            "max": int(np.max(it)) if it.size else None,
        },
        "slack_max": float(np.max(slack)) if slack.size else None,
        "solver_failures": len(failures),
        "fallback_ticks": dict(Counter(f for f in flight.fallback if f)),
        "daemon_solve_reasons": dict(flight.solve_reasons),
        "late_answers_latency_ms": _stats_ms(flight.late_latencies),
    }


def is_failsafe(ev: EventRecord) -> bool:
    if ev.kind == "transition":
        return ev.data.get("to") in ABORT_PHASES
    return ev.kind not in ROUTINE_KINDS


def failsafes(flight: Flight) -> dict[str, Any]:
    listed = [e for e in flight.events if is_failsafe(e)]
    return {
        "count": len(listed),
        "by_kind": dict(Counter(e.kind for e in listed)),
        "handovers": [
            {"t": t - flight.t0, "action": a} for t, a in flight.actions if a in HANDOVER_ACTIONS
        ],
        "events": [{"t": e.t - flight.t0, "kind": e.kind, "message": e.message} for e in listed],
        "all_events_by_kind": dict(Counter(e.kind for e in flight.events)),
    }


def logging_stats(flight: Flight) -> dict[str, Any]:
    """What the file says about its own completeness (the recorder's counters are not in it)."""
    gaps = np.diff(flight.t) if flight.ticks > 1 else np.zeros(0)
    tick = flight.settings.tick
    missing = int(np.sum(np.maximum(np.round(gaps / tick) - 1, 0))) if gaps.size else 0
    return {
        "file_complete": flight.read.complete,
        "read_stopped_by": flight.read.stopped_by or None,
        "messages_read": flight.read.messages,
        "step_records": flight.ticks,
        "missing_ticks": missing,
        "longest_gap_s": float(np.max(gaps)) if gaps.size else 0.0,
        "recorder_counters": None,
        "note": "missing_ticks: control ticks absent between recorded steps (dropped records "
        "or a stalled loop); the recorder's own drop counters are not written into the file",
    }


def summarise(flight: Flight) -> dict[str, Any]:
    """Everything summary.json holds."""
    td = touchdown(flight)
    segs = phase_segments(flight)
    durations: dict[str, float] = {}
    for s in segs:
        durations[s["phase"]] = durations.get(s["phase"], 0.0) + s["duration"]
    out: dict[str, Any] = {
        "file": str(flight.path),
        "outcome": outcome(flight, td),
        "final_phase": flight.phase[-1],
        "duration_s": float(flight.t[-1] - flight.t[0]),
        "ticks": flight.ticks,
        "fpe_m": td.fpe if td is not None else None,
        "touchdown": None
        if td is None
        else {
            "t": td.t - flight.t0,
            "fpe_m": td.fpe,
            "fpe_source": td.source,
            "event": td.message,
            "drone_xy": flight.estimate[td.tick, 0:2].tolist(),
            "platform_xy": flight.platform[td.tick, 0:2].tolist(),
            # feet above the deck top and sink rate relative to it, as estimated at that tick
            "feet_height_m": float(
                flight.estimate[td.tick, 2]
                - flight.settings.gear_height
                - flight.platform[td.tick, 2]
            ),
            "vz_rel_m_s": float(flight.estimate[td.tick, 5] - flight.platform_velocity[td.tick, 2]),
        },
        "obstacles": clearance(flight),
        "phases": [
            {"phase": s["phase"], "start_s": s["start"] - flight.t0, "duration_s": s["duration"]}
            for s in segs
        ],
        "phase_durations_s": durations,
        "solver": solver_stats(flight),
        "failsafes": failsafes(flight),
        "logging": logging_stats(flight),
        "config_from_file": flight.settings.from_file,
    }
    return out


def _fmt(v: Any, scale: float = 1.0, unit: str = "", digits: int = 1) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v * scale:.{digits}f}{unit}"


def to_markdown(s: dict[str, Any]) -> str:
    """summary.md: the same numbers for a person."""
    lines = [f"# Flight report: `{Path(s['file']).name}`", ""]
    lines.append(
        f"Outcome **{s['outcome']}** (final phase {s['final_phase']}), "
        f"{s['duration_s']:.1f} s, {s['ticks']} ticks."
    )
    lines.append("")
    td = s["touchdown"]
    if td is not None:
        lines.append(
            f"**FPE {_fmt(td['fpe_m'], 100, ' cm', 2)}** at t = {td['t']:.2f} s "
            f"({td['fpe_source']}), feet {_fmt(td['feet_height_m'], 100, ' cm')} above the "
            f"deck, vertical speed {_fmt(td['vz_rel_m_s'], digits=2)} m/s relative to it. "
            f"Event: {td['event']}"
        )
    else:
        lines.append("**FPE: none** (no touchdown in this file).")
    lines.append("")
    ob = s["obstacles"]
    if ob is not None:
        kept = "kept" if ob["margin_kept"] else "**violated**"
        lines.append(
            f"Closest approach to an obstacle surface: {_fmt(ob['min_clearance_m'], 100, ' cm')} "
            f"at t = {ob['at_t']:.1f} s; safety margin {_fmt(ob['safety_margin_m'], 100, ' cm')} "
            f"{kept} (predicted minimum {_fmt(ob['predicted_min_clearance_m'], 100, ' cm')})."
        )
    else:
        lines.append("No obstacles recorded.")
    lines += ["", "## Phases", "", "| phase | start s | duration s |", "|---|---:|---:|"]
    for p in s["phases"]:
        lines.append(f"| {p['phase']} | {p['start_s']:.2f} | {p['duration_s']:.2f} |")
    sv = s["solver"]
    ms = sv["solve_ms"]
    lines += [
        "",
        "## Solver",
        "",
        f"{', '.join(sv['solver']) or '-'}: {sv['answers_used']} answers used, status "
        f"{sv['status'] or '-'}; solve ms mean/p50/p99/max {_fmt(ms['mean'])}/"
        f"{_fmt(ms['p50'])}/{_fmt(ms['p99'])}/{_fmt(ms['max'])}, deadline "
        f"{sv['deadline_ms']:.0f} ms ({sv['over_deadline']} over); iterations mean "
        f"{_fmt(sv['iterations']['mean'])}, max {sv['iterations']['max']}; "
        f"largest slack {_fmt(sv['slack_max'], digits=3)}; {sv['solver_failures']} failures; "
        f"fallback ticks {sv['fallback_ticks'] or 'none'}.",
    ]
    fs = s["failsafes"]
    lines += ["", "## Failsafes and warnings", ""]
    if not fs["events"] and not fs["handovers"]:
        lines.append("None.")
    if fs["by_kind"]:
        lines += [f"{fs['count']} events: {fs['by_kind']}.", ""]
    for e in fs["events"][:MD_EVENTS]:
        lines.append(f"- t = {e['t']:.2f} s `{e['kind']}`: {e['message']}")
    if len(fs["events"]) > MD_EVENTS:
        lines.append(f"- ... {len(fs['events']) - MD_EVENTS} more in summary.json")
    for h in fs["handovers"]:
        lines.append(f"- t = {h['t']:.2f} s handed to ArduPilot: `{h['action']}`")
    lg = s["logging"]
    lines += [
        "",
        "## Log file",
        "",
        f"{'complete' if lg['file_complete'] else 'torn (read up to the tear)'}"
        + (f", reading stopped by {lg['read_stopped_by']}" if lg["read_stopped_by"] else "")
        + f"; {lg['messages_read']} messages, {lg['step_records']} steps, "
        f"{lg['missing_ticks']} missing ticks (longest gap {lg['longest_gap_s']:.2f} s).",
        "",
    ]
    return "\n".join(lines)


def write_summary(flight: Flight, out_dir: Path) -> dict[str, Any]:
    s = summarise(flight)
    out_dir.mkdir(parents=True, exist_ok=True)
    text = json.dumps(to_jsonable(s), indent=2, allow_nan=False)  # NaN -> null
    (out_dir / "summary.json").write_text(text + "\n")
    (out_dir / "summary.md").write_text(to_markdown(s))
    return s
