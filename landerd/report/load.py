"""A recorded flight (MCAP, complete or torn) as numpy arrays, one row per control tick.

Everything comes from the file alone (the daemon need not run): the ``/landerd/step`` records
(estimate, platform estimate and prediction, horizon, setpoint, phase, events, what was
observed), the raw ``/vicon/<name>`` poses, the daemon's ``/landerd/events``, ``/landerd/solve``
and ``/landerd/actions`` records, and the configuration the recorder put in the file's
``landerd`` metadata (defaults where a flight carries none). A value the recorder wrote as
``null`` (NaN, or absent) is NaN here.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from landerd.config import Config, to_dict
from landerd.io import flight_topics as ft
from landerd.io.mcap_files import ReadResult, file_metadata, iter_messages
from landerd.types import NX

TOPIC_EVENTS = "/landerd/events"  # the daemon's own events (also those of each step)
TOPIC_SOLVE = "/landerd/solve"  # the daemon's late / failed worker answers
TOPIC_ACTIONS = "/landerd/actions"  # the daemon's results of carrying out actions


class FlightReadError(ValueError):
    """The file holds no control step the report could use."""


@dataclass(frozen=True, slots=True)
class EventRecord:
    t: float
    kind: str
    message: str
    data: dict[str, Any]
    tick: int | None  # index of the step that carried it (None: daemon-only event)


@dataclass(frozen=True, slots=True)
class Horizon:
    """One NMPC answer: predicted states from tick ``tick`` on, stage k at ``t + k dt``."""

    tick: int
    t: float
    x_pred: np.ndarray  # (N+1, 12)
    platform: np.ndarray | None  # (N+1, 3) the platform prediction the NMPC was given


@dataclass(frozen=True, slots=True)
class Settings:
    """The configuration values the report needs (from the file's metadata, else defaults)."""

    dt: float  # s, shooting interval (stage spacing of a horizon)
    safety_margin: float  # m, added to each obstacle radius by the CBF
    solve_deadline: float  # s, the daemon's solve budget per tick
    tick: float  # s, control period
    gear_height: float  # m, rotor plane above the feet
    touchdown_height: float  # m, feet above the deck that count as touchdown
    from_file: bool  # False: the file had no config metadata (defaults used)


@dataclass
class Flight:
    path: Path
    settings: Settings
    read: ReadResult
    t: np.ndarray  # (K,) s, landerd's monotonic clock
    phase: list[str]
    estimate: np.ndarray  # (K, 12)
    platform: np.ndarray  # (K, 3) deck-top centre estimate
    platform_velocity: np.ndarray  # (K, 3)
    rates_sp: np.ndarray  # (K, 3) body-rate setpoint, FLU
    thrust_sp: np.ndarray  # (K,) normalised thrust setpoint
    telemetry_euler: np.ndarray  # (K, 3) the autopilot's attitude, as observed
    telemetry_rates: np.ndarray  # (K, 3)
    solve_time: np.ndarray  # (K,) s, NaN where no NMPC answer was used
    iterations: np.ndarray  # (K,)
    slack: np.ndarray  # (K,)
    status: list[str]  # "" where no answer
    solver: list[str]
    fallback: list[str]
    actions: list[tuple[float, str]]
    obstacles: list[np.ndarray]  # per tick (M, 3): x, y, r
    horizons: list[Horizon]
    events: list[EventRecord]
    vicon: dict[str, tuple[np.ndarray, np.ndarray]]  # name -> (t (n,), position (n, 3))
    solve_reasons: Counter[str] = field(default_factory=Counter)  # daemon: late/failed answers
    late_latencies: np.ndarray = field(default_factory=lambda: np.zeros(0))  # s, late answers
    action_results: list[dict[str, Any]] = field(default_factory=list)
    metadata: dict[str, str] = field(default_factory=dict)

    @property
    def ticks(self) -> int:
        return len(self.t)

    @property
    def t0(self) -> float:
        return float(self.t[0])


def _vec(value: Any, n: int) -> np.ndarray:
    """(n,) float array with NaN for null/missing/wrong-length values."""
    out = np.full(n, np.nan)
    if isinstance(value, list) and len(value) == n:
        out[:] = [v if isinstance(v, (int, float)) else np.nan for v in value]
    return out


def _mat(value: Any, cols: int) -> np.ndarray | None:
    if not isinstance(value, list) or not value:
        return None
    rows = [_vec(r, cols) for r in value]
    return np.vstack(rows)


def _num(value: Any) -> float:
    return (
        float(value)
        if isinstance(value, (int, float)) and not isinstance(value, bool)
        else math.nan
    )


def _dig(tree: dict[str, Any], dotted: str, default: float) -> float:
    """The number at a dotted key of a nested dict, else ``default``."""
    node: Any = tree
    for key in dotted.split("."):
        if not isinstance(node, dict) or key not in node:
            return default
        node = node[key]
    value = _num(node)
    return value if math.isfinite(value) else default


def settings_from_metadata(metadata: dict[str, str]) -> Settings:
    """Report settings from the recorder's ``config`` metadata; defaults key by key."""
    defaults = to_dict(Config())
    raw = metadata.get("config")
    cfg: dict[str, Any] = {}
    if raw:
        try:
            loaded = json.loads(raw)
            cfg = loaded if isinstance(loaded, dict) else {}
        except ValueError:
            cfg = {}

    def get(dotted: str) -> float:
        return float(_dig(cfg, dotted, _dig(defaults, dotted, 0.0)))

    rate = get("daemon.rate_hz")
    tick = 1.0 / rate if rate > 0 else 0.1
    return Settings(
        dt=get("controller.dt"),
        safety_margin=get("controller.safety_margin"),
        solve_deadline=get("daemon.solve_budget") * tick,
        tick=tick,
        gear_height=get("vehicle.gear_height"),
        touchdown_height=get("mission.touchdown_height"),
        from_file=bool(cfg),
    )


def _obstacles(observed: Any) -> np.ndarray:
    rows = []
    if isinstance(observed, dict):
        for o in observed.get("obstacles") or []:
            if not isinstance(o, dict):
                continue
            p = _vec((o.get("position") or [None, None])[:2], 2)
            r = _num(o.get("radius"))
            if np.all(np.isfinite(p)) and math.isfinite(r):
                rows.append((p[0], p[1], r))
    return np.array(rows, dtype=float).reshape(-1, 3)


def _scene_obstacles(scene: dict[str, Any]) -> np.ndarray:
    """Obstacle cylinders of a /scene SceneUpdate (for steps recorded without observations)."""
    rows = []
    for entity in scene.get("entities") or []:
        if not str(entity.get("id", "")).startswith("obstacle"):
            continue
        for cyl in entity.get("cylinders") or []:
            pos = (cyl.get("pose") or {}).get("position") or {}
            size = cyl.get("size") or {}
            x, y, d = _num(pos.get("x")), _num(pos.get("y")), _num(size.get("x"))
            if all(math.isfinite(v) for v in (x, y, d)):
                rows.append((x, y, d / 2.0))
    return np.array(rows, dtype=float).reshape(-1, 3)


@dataclass
class _Raw:
    """The records of one front-to-back read, before they become arrays."""

    steps: list[dict[str, Any]] = field(default_factory=list)
    step_times: list[int] = field(default_factory=list)  # log time ns of each step
    scenes: list[tuple[int, np.ndarray]] = field(default_factory=list)  # (log time ns, obstacles)
    vicon: dict[str, list[tuple[float, np.ndarray]]] = field(default_factory=dict)
    daemon_events: list[dict[str, Any]] = field(default_factory=list)
    solve_reasons: Counter[str] = field(default_factory=Counter)
    late: list[float] = field(default_factory=list)  # s, submit to answer, worker included
    action_results: list[dict[str, Any]] = field(default_factory=list)

    def add(self, topic: str, log_time: int, data: Any) -> None:
        if not isinstance(data, dict):
            return
        if topic == ft.TOPIC_STEP and math.isfinite(_num(data.get("t"))):
            self.steps.append(data)
            self.step_times.append(log_time)
        elif topic == ft.TOPIC_SCENE:
            self.scenes.append((log_time, _scene_obstacles(data)))
        elif topic.startswith("/vicon/"):
            pose = (_num(data.get("t")), _vec(data.get("position"), 3))
            self.vicon.setdefault(topic.removeprefix("/vicon/"), []).append(pose)
        elif topic == TOPIC_EVENTS:
            self.daemon_events.append({**data, "log_time": log_time})
        elif topic == TOPIC_SOLVE:
            self.solve_reasons[str(data.get("reason", "?"))] += 1
            if data.get("reason") == "late" and math.isfinite(_num(data.get("latency"))):
                self.late.append(_num(data.get("latency")))
        elif topic == TOPIC_ACTIONS:
            self.action_results.append(data)


def load_flight(path: str | Path) -> Flight:
    """Read a flight file; raises :class:`FlightReadError` if it has no control step."""
    path = Path(path)
    if not path.is_file():
        raise FlightReadError(f"{path}: no such file")
    metadata = file_metadata(path)
    read = ReadResult()
    raw = _Raw()
    for msg in iter_messages(path, result=read):
        raw.add(msg.topic, msg.log_time, msg.data)
    if not raw.steps:
        why = f" (reading stopped: {read.stopped_by})" if read.stopped_by else ""
        raise FlightReadError(f"{path}: no /landerd/step records{why}")
    return _build(path, settings_from_metadata(metadata), read, metadata, raw)


def _build(
    path: Path, settings: Settings, read: ReadResult, metadata: dict[str, str], raw: _Raw
) -> Flight:
    steps, step_times, scenes = raw.steps, raw.step_times, raw.scenes
    k = len(steps)
    t = np.array([_num(s.get("t")) for s in steps])
    est = np.vstack([_vec(s.get("estimate"), NX) for s in steps])
    plat = np.vstack([_vec(s.get("platform_position"), 3) for s in steps])
    plat_v = np.vstack([_vec(s.get("platform_velocity"), 3) for s in steps])
    rates_sp = np.full((k, 3), np.nan)
    thrust_sp = np.full(k, np.nan)
    tel_euler = np.full((k, 3), np.nan)
    tel_rates = np.full((k, 3), np.nan)
    solve_time = np.full(k, np.nan)
    iterations = np.full(k, np.nan)
    slack = np.full(k, np.nan)
    status = [""] * k
    solver = [""] * k
    actions: list[tuple[float, str]] = []
    obstacles: list[np.ndarray] = []
    horizons: list[Horizon] = []
    events: list[EventRecord] = []
    seen_events: set[tuple[float, str, str]] = set()
    scene_i, scene_obs = 0, np.zeros((0, 3))
    for i, s in enumerate(steps):
        sp = s.get("setpoint")
        if isinstance(sp, dict):
            rates_sp[i] = _vec(sp.get("body_rates"), 3)
            thrust_sp[i] = _num(sp.get("thrust_norm"))
        observed = s.get("observed")
        tel = observed.get("telemetry") if isinstance(observed, dict) else None
        if isinstance(tel, dict):
            tel_euler[i] = _vec(tel.get("euler"), 3)
            tel_rates[i] = _vec(tel.get("body_rates"), 3)
        sol = s.get("solution")
        if isinstance(sol, dict):
            solve_time[i] = _num(sol.get("solve_time"))
            iterations[i] = _num(sol.get("iterations"))
            slack[i] = _num(sol.get("slack_max"))
            status[i] = str(sol.get("status", ""))
            solver[i] = str(sol.get("solver", ""))
            x_pred = _mat(sol.get("x_pred"), NX)
            if x_pred is not None:
                horizons.append(
                    Horizon(i, float(t[i]), x_pred, _mat(s.get("platform_prediction"), 3))
                )
        for a in s.get("actions") or []:
            actions.append((float(t[i]), str(a)))
        if isinstance(observed, dict):
            obstacles.append(_obstacles(observed))
        else:  # steps recorded without observations: the newest scene at this tick
            while scene_i < len(scenes) and scenes[scene_i][0] <= step_times[i]:
                scene_obs = scenes[scene_i][1]
                scene_i += 1
            obstacles.append(scene_obs)
        for e in s.get("events") or []:
            if not isinstance(e, dict):
                continue
            rec = EventRecord(
                _num(e.get("t")),
                str(e.get("kind", "")),
                str(e.get("message", "")),
                e.get("data") if isinstance(e.get("data"), dict) else {},
                i,
            )
            events.append(rec)
            seen_events.add((round(rec.t, 6), rec.kind, rec.message))
    offset_ns = round(_clock_offset(metadata) * 1e9)  # as the recorder stamps: exact in ns
    for e in raw.daemon_events:  # the daemon also logs each step's events: keep only its own
        kind, message = str(e.get("kind", "")), str(e.get("message", ""))
        data = e.get("data") if isinstance(e.get("data"), dict) else {}
        t_e = (e["log_time"] - offset_ns) / 1e9
        if (round(t_e, 6), kind, message) not in seen_events:
            events.append(EventRecord(t_e, kind, message, data, None))
    events.sort(key=lambda ev: ev.t)
    vicon = {
        name: (np.array([p[0] for p in poses]), np.vstack([p[1] for p in poses]))
        for name, poses in raw.vicon.items()
    }
    return Flight(
        path=path,
        settings=settings,
        read=read,
        t=t,
        phase=[str(s.get("phase", "")) for s in steps],
        estimate=est,
        platform=plat,
        platform_velocity=plat_v,
        rates_sp=rates_sp,
        thrust_sp=thrust_sp,
        telemetry_euler=tel_euler,
        telemetry_rates=tel_rates,
        solve_time=solve_time,
        iterations=iterations,
        slack=slack,
        status=status,
        solver=solver,
        fallback=[str(s.get("fallback", "")) for s in steps],
        actions=actions,
        obstacles=obstacles,
        horizons=horizons,
        events=events,
        vicon=vicon,
        solve_reasons=raw.solve_reasons,
        action_results=raw.action_results,
        late_latencies=np.array(raw.late),
        metadata=metadata,
    )


def _clock_offset(metadata: dict[str, str]) -> float:
    """The file's monotonic-to-epoch offset (MCAP log time = t + offset); 0 if unknown."""
    try:
        offset = float(metadata.get("clock_offset", "0"))
    except ValueError:
        return 0.0
    return offset if math.isfinite(offset) else 0.0
