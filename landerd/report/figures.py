"""The report's figures (matplotlib, Agg: no display, no pyplot state).

Predicted against observed like the paper's Fig. 5 (position, velocity) and Fig. 6 (attitude,
body rates): the observed line is the drone estimate the controller started from, and every
``fan_period`` seconds the NMPC's predicted horizon (stage k at t + k dt) is drawn as a short
fan from it. Times are seconds since the first recorded tick.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

from landerd.report.load import Flight, Horizon
from landerd.report.summary import is_failsafe, phase_segments, touchdown

OBSERVED = "black"
PREDICTED = "tab:orange"
PLATFORM = "tab:blue"
AUTOPILOT = "tab:green"
SETPOINT = "tab:purple"
OBSTACLE = "#d62728"  # pole (r_obs)
SAFETY = "#ff9896"  # r_obs + safety margin
DPI = 110

PHASE_COLORS = {
    "IDLE": "#bdbdbd",
    "TAKEOFF": "#9ecae1",
    "HOLD": "#6baed6",
    "IDENTIFY": "#9e9ac8",
    "APPROACH": "#fdae6b",
    "TRACK": "#fd8d3c",
    "DESCEND": "#e6550d",
    "TOUCHDOWN": "#31a354",
    "LANDED": "#006d2c",
    "ABORT": "#de2d26",
    "FAILSAFE": "#a50f15",
}

FIGURES = (
    "fig5_position_velocity",
    "fig6_attitude_rates",
    "top_view",
    "height_above_deck",
    "phases",
    "solve_times",
)


def _rel(flight: Flight, t: np.ndarray | float) -> np.ndarray | float:
    return np.asarray(t) - flight.t0 if isinstance(t, np.ndarray) else t - flight.t0


def fan_horizons(flight: Flight, fan_period: float | None = None) -> list[Horizon]:
    """Horizons at least ``fan_period`` apart (default: ~60 over the flight, >= 0.5 s)."""
    if not flight.horizons:
        return []
    span = float(flight.t[-1] - flight.t[0])
    period = fan_period if fan_period is not None else max(0.5, span / 60.0)
    out, last = [], -math.inf
    for h in flight.horizons:
        if h.t - last >= period - 1e-9:
            out.append(h)
            last = h.t
    return out


def _draw_fans(
    ax: Axes,
    flight: Flight,
    horizons: list[Horizon],
    value: Callable[[Horizon], np.ndarray | None],
) -> None:
    segments = []
    stages = flight.settings.dt * np.arange(max((len(h.x_pred) for h in horizons), default=0))
    for h in horizons:
        v = value(h)
        if v is None:
            continue
        tt = h.t - flight.t0 + stages[: len(v)]
        ok = np.isfinite(v)
        if ok.sum() >= 2:
            segments.append(np.column_stack([tt[ok], v[ok]]))
    if segments:
        ax.add_collection(LineCollection(segments, colors=PREDICTED, linewidths=1.0, alpha=0.7))


def _phase_lines(ax: Axes, flight: Flight, t_from: float = -math.inf) -> None:
    for seg in phase_segments(flight)[1:]:
        if seg["start"] >= t_from:
            ax.axvline(seg["start"] - flight.t0, color="0.6", lw=0.6, ls=":", zorder=0)


def _phase_labels(ax: Axes, flight: Flight, t_from: float = -math.inf) -> None:
    """Phase names above the axes at their start (one too close to the previous is left out)."""
    segs = [s for s in phase_segments(flight) if s["end"] > t_from]
    span = max(segs[-1]["end"] - max(segs[0]["start"], t_from), 1e-9) if segs else 1.0
    last = -math.inf
    for seg in segs:
        start = max(seg["start"], t_from)
        if (start - last) / span < 0.04:
            continue
        last = start
        ax.text(
            start - flight.t0,
            1.02,
            seg["phase"].lower(),
            transform=ax.get_xaxis_transform(),
            fontsize=6,
            rotation=30,
            color="0.35",
        )


def _legend_handles(extra: list[tuple[str, str, str]] | None = None) -> list[Line2D]:
    items = [("observed (estimate)", OBSERVED, "-"), ("predicted horizons", PREDICTED, "-")]
    items += extra or []
    return [Line2D([], [], color=c, ls=ls, label=label) for label, c, ls in items]


def _state_grid(
    flight: Flight,
    title: str,
    rows: list[tuple[int, str, float]],
    extra: Callable[[Axes, int], None],
    legend_extra: list[tuple[str, str, str]],
    fan_period: float | None,
) -> Figure:
    """Two columns of three state components: (state index, axis label, display scale)."""
    fig = Figure(figsize=(12, 8), dpi=DPI, layout="constrained")
    axes = fig.subplots(3, 2, sharex=True)
    fans = fan_horizons(flight, fan_period)
    tt = _rel(flight, flight.t)
    for n, (idx, label, scale) in enumerate(rows):
        ax = axes[n % 3, n // 3]
        ax.plot(tt, flight.estimate[:, idx] * scale, color=OBSERVED, lw=1.2)
        _draw_fans(ax, flight, fans, lambda h, i=idx, s=scale: h.x_pred[:, i] * s)
        extra(ax, idx)
        _phase_lines(ax, flight)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.autoscale_view()
    for ax in axes[-1]:
        ax.set_xlabel("time since first tick [s]")
    _phase_labels(axes[0, 0], flight)
    _phase_labels(axes[0, 1], flight)
    axes[0, 1].legend(handles=_legend_handles(legend_extra), fontsize=7, loc="upper right")
    fig.suptitle(title)
    return fig


def fig5_position_velocity(flight: Flight, fan_period: float | None = None) -> Figure:
    """Predicted vs observed position (left) and velocity (right), the paper's Fig. 5."""
    tt = _rel(flight, flight.t)
    drone_vicon = flight.vicon.get("drone")

    def extra(ax: Axes, idx: int) -> None:
        if idx < 3:
            ax.plot(tt, flight.platform[:, idx], color=PLATFORM, ls="--", lw=1.0)
            if drone_vicon is not None:
                vt, vp = drone_vicon
                ax.plot(_rel(flight, vt), vp[:, idx], ",", color="0.55")
        else:
            ax.plot(tt, flight.platform_velocity[:, idx - 3], color=PLATFORM, ls="--", lw=1.0)

    rows = [
        (0, "x [m]", 1.0),
        (1, "y [m]", 1.0),
        (2, "z [m]", 1.0),
        (3, "vx [m/s]", 1.0),
        (4, "vy [m/s]", 1.0),
        (5, "vz [m/s]", 1.0),
    ]
    return _state_grid(
        flight,
        "Position and velocity: predicted vs observed",
        rows,
        extra,
        [("platform (deck top)", PLATFORM, "--")],
        fan_period,
    )


def fig6_attitude_rates(flight: Flight, fan_period: float | None = None) -> Figure:
    """Predicted vs observed attitude (left) and body rates (right), the paper's Fig. 6."""
    tt = _rel(flight, flight.t)
    deg = 180.0 / math.pi

    def extra(ax: Axes, idx: int) -> None:
        if idx < 9:
            ax.plot(tt, flight.telemetry_euler[:, idx - 6] * deg, color=AUTOPILOT, lw=0.8)
        else:
            ax.plot(tt, flight.telemetry_rates[:, idx - 9] * deg, color=AUTOPILOT, lw=0.8)
            ax.step(tt, flight.rates_sp[:, idx - 9] * deg, color=SETPOINT, lw=0.8, where="post")

    rows = [
        (6, "roll [deg]", deg),
        (7, "pitch [deg]", deg),
        (8, "yaw [deg]", deg),
        (9, "wx [deg/s]", deg),
        (10, "wy [deg/s]", deg),
        (11, "wz [deg/s]", deg),
    ]
    return _state_grid(
        flight,
        "Attitude and body rates: predicted vs observed",
        rows,
        extra,
        [("autopilot telemetry", AUTOPILOT, "-"), ("rate setpoint", SETPOINT, "-")],
        fan_period,
    )


def unique_obstacles(flight: Flight) -> np.ndarray:
    """(M, 3) x, y, r of every obstacle seen (to the centimetre), at most 50."""
    rows = [o for o in flight.obstacles if o.size]
    if not rows:
        return np.zeros((0, 3))
    return np.unique(np.round(np.vstack(rows), 2), axis=0)[:50]


def _top_view_size(flight: Flight, obstacles: np.ndarray, margin: float) -> tuple[float, float]:
    """Figure size with the data's aspect (equal axes), 10 in wide, 4..10 in high."""
    xy = [flight.estimate[:, 0:2], flight.platform[:, 0:2]]
    for x, y, r in obstacles:
        xy.append(np.array([[x - r - margin, y - r - margin], [x + r + margin, y + r + margin]]))
    pts = np.vstack(xy)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        return 8.0, 8.0
    dx, dy = np.ptp(pts, axis=0) + 1.0
    return 10.0, float(np.clip(10.0 * dy / dx + 1.0, 4.0, 10.0))


def top_view(flight: Flight, fan_period: float | None = None) -> Figure:
    """x-y: drone and platform paths, horizons, obstacles with safety circles, touchdown."""
    margin = flight.settings.safety_margin
    obstacles = unique_obstacles(flight)
    fig = Figure(figsize=_top_view_size(flight, obstacles, margin), dpi=DPI, layout="constrained")
    ax = fig.add_subplot()
    ax.set_axisbelow(True)  # grid under the obstacle discs
    for x, y, r in obstacles:
        ax.add_patch(
            Circle((x, y), r + margin, facecolor=SAFETY, edgecolor=OBSTACLE, ls="--", alpha=0.45)
        )
        ax.add_patch(Circle((x, y), r, facecolor=OBSTACLE, edgecolor=OBSTACLE, alpha=1.0))
    est = flight.estimate
    ax.plot(flight.platform[:, 0], flight.platform[:, 1], color=PLATFORM, ls="--", lw=1.2)
    segments = [h.x_pred[:, 0:2] for h in fan_horizons(flight, fan_period)]
    if segments:
        ax.add_collection(LineCollection(segments, colors=PREDICTED, linewidths=0.9, alpha=0.7))
    ax.plot(est[:, 0], est[:, 1], color=OBSERVED, lw=1.3)
    first = np.flatnonzero(np.all(np.isfinite(est[:, 0:2]), axis=1))
    if first.size:
        ax.plot(*est[first[0], 0:2], "o", color="tab:green", ms=7)
    td = touchdown(flight)
    handles: list[Line2D | Patch] = [
        Line2D([], [], color=OBSERVED, label="drone (estimate)"),
        Line2D([], [], color=PREDICTED, label="predicted horizons"),
        Line2D([], [], color=PLATFORM, ls="--", label="platform path"),
        Line2D([], [], color="tab:green", marker="o", ls="", label="start"),
    ]
    if td is not None:
        ax.plot(*flight.platform[td.tick, 0:2], "s", mfc="none", mec=PLATFORM, ms=12, mew=2)
        ax.plot(*est[td.tick, 0:2], "*", color="gold", mec="k", ms=16)
        handles += [
            Line2D([], [], color="gold", mec="k", marker="*", ls="", ms=12, label="touchdown"),
            Line2D([], [], color=PLATFORM, marker="s", mfc="none", ls="", label="deck centre then"),
        ]
        ax.set_title(f"Top view: touchdown FPE {100 * td.fpe:.1f} cm")
    else:
        ax.set_title("Top view: no touchdown")
    if len(obstacles):
        handles += [
            Patch(facecolor=OBSTACLE, label="obstacle (r_obs)"),
            Patch(facecolor=SAFETY, edgecolor=OBSTACLE, ls="--", label=f"r_obs + {margin:.2f} m"),
        ]
    ax.legend(handles=handles, fontsize=8, loc="best")
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    return fig


def _landing_window(flight: Flight) -> np.ndarray:
    """Tick mask from one second before the descent (else the approach) to the end."""
    for phase in ("DESCEND", "TRACK", "APPROACH"):
        idx = [i for i, p in enumerate(flight.phase) if p == phase]
        if idx:
            return flight.t >= flight.t[idx[0]] - 1.0
    return np.ones(flight.ticks, dtype=bool)


def height_above_deck(flight: Flight, fan_period: float | None = None) -> Figure:
    """Feet above the deck top and horizontal offset from its centre, over the descent."""
    fig = Figure(figsize=(10, 6), dpi=DPI, layout="constrained")
    ax_h, ax_d = fig.subplots(2, 1, sharex=True)
    s = flight.settings
    win = _landing_window(flight)
    tt = _rel(flight, flight.t)
    feet = flight.estimate[:, 2] - s.gear_height - flight.platform[:, 2]
    offset = np.linalg.norm(flight.estimate[:, 0:2] - flight.platform[:, 0:2], axis=1)
    ax_h.plot(tt[win], feet[win], color=OBSERVED, lw=1.3)
    ax_d.plot(tt[win], offset[win], color=OBSERVED, lw=1.3)
    t_lo = flight.t[win][0] if win.any() else flight.t[0]
    fans = [h for h in fan_horizons(flight, fan_period or 0.3) if h.t >= t_lo]

    def feet_pred(h: Horizon) -> np.ndarray | None:
        if h.platform is None or len(h.platform) != len(h.x_pred):
            return None
        return h.x_pred[:, 2] - s.gear_height - h.platform[:, 2]

    def offset_pred(h: Horizon) -> np.ndarray | None:
        if h.platform is None or len(h.platform) != len(h.x_pred):
            return None
        return np.linalg.norm(h.x_pred[:, 0:2] - h.platform[:, 0:2], axis=1)

    _draw_fans(ax_h, flight, fans, feet_pred)
    _draw_fans(ax_d, flight, fans, offset_pred)
    ax_h.axhline(0.0, color=PLATFORM, lw=1.0)
    ax_h.axhline(s.touchdown_height, color="tab:green", ls="--", lw=0.8)
    td = touchdown(flight)
    if td is not None:
        for ax in (ax_h, ax_d):
            ax.axvline(td.t - flight.t0, color="tab:green", lw=0.8)
        ax_d.plot(td.t - flight.t0, td.fpe, "*", color="gold", mec="k", ms=14)
        ax_d.annotate(
            f"FPE {100 * td.fpe:.1f} cm",
            (td.t - flight.t0, td.fpe),
            xytext=(8, 8),
            textcoords="offset points",
            fontsize=8,
        )
    t_end = float(flight.t[-1])
    if fans:  # the last fan's end
        t_end = max(t_end, fans[-1].t + s.dt * (len(fans[-1].x_pred) - 1))
    for ax in (ax_h, ax_d):
        _phase_lines(ax, flight, t_lo)
        ax.grid(alpha=0.3)
        ax.autoscale_view()
        ax.set_xlim(t_lo - flight.t0, t_end - flight.t0 + 0.1)
    _phase_labels(ax_h, flight, t_lo)
    ax_h.set_ylabel("feet above deck top [m]")
    ax_d.set_ylabel("horizontal offset from deck centre [m]")
    ax_d.set_xlabel("time since first tick [s]")
    ax_h.legend(
        handles=[
            *_legend_handles(),
            Line2D([], [], color=PLATFORM, label="deck top"),
            Line2D([], [], color="tab:green", ls="--", label="touchdown height"),
        ],
        fontsize=7,
        loc="upper right",
    )
    fig.suptitle("Height above the deck during the descent")
    return fig


def phases(flight: Flight) -> Figure:
    """The mission phase timeline, with failures, fallbacks and hand-overs beneath it."""
    fig = Figure(figsize=(12, 3.2), dpi=DPI, layout="constrained")
    ax = fig.add_subplot()
    segs = phase_segments(flight)
    seen: dict[str, str] = {}
    for seg in segs:
        color = PHASE_COLORS.get(seg["phase"], "#969696")
        seen[seg["phase"]] = color
        ax.broken_barh([(seg["start"] - flight.t0, seg["duration"])], (2.0, 0.8), color=color)
    tt = _rel(flight, flight.t)
    fb = np.array([f != "" for f in flight.fallback])
    if fb.any():
        ax.plot(tt[fb], np.full(fb.sum(), 1.4), "|", color="tab:brown", ms=10)
    bad = [e for e in flight.events if is_failsafe(e)]
    if bad:
        ax.plot([e.t - flight.t0 for e in bad], [0.7] * len(bad), "x", color="tab:red", ms=7)
    ax.set_yticks([0.7, 1.4, 2.4], ["failures", "fallback", "phase"])
    ax.set_ylim(0.2, 3.1)
    ax.set_xlim(0.0, max(float(tt[-1]) + flight.settings.tick, 1e-3))
    ax.set_xlabel("time since first tick [s]")
    ax.grid(axis="x", alpha=0.3)
    ax.legend(
        handles=[Patch(color=c, label=p) for p, c in seen.items()],
        ncols=min(len(seen), 10),
        fontsize=7,
        loc="upper center",
        bbox_to_anchor=(0.5, 1.25),
    )
    return fig


def solve_times(flight: Flight) -> Figure:
    """Histogram of the NMPC solve times with the daemon's deadline marked."""
    fig = Figure(figsize=(8, 4.5), dpi=DPI, layout="constrained")
    ax = fig.add_subplot()
    st = flight.solve_time[np.isfinite(flight.solve_time)] * 1e3
    late = flight.late_latencies * 1e3
    deadline = flight.settings.solve_deadline * 1e3
    if st.size:
        top = max(float(st.max()), float(late.max(initial=0.0)), deadline) * 1.1
        bins = np.linspace(0.0, top, 50)
        ax.hist(
            st, bins=bins, color="tab:blue", alpha=0.8, label="answers used (solver time)", log=True
        )
        if late.size:
            label = f"{late.size} late answers, discarded (submit to answer)"
            ax.hist(late, bins=bins, color="tab:red", alpha=0.8, label=label, log=True)
        p50, p99 = np.percentile(st, [50, 99])
        over = int(np.sum(st > deadline))
        ax.set_title(
            f"{st.size} solves: p50 {p50:.1f} ms, p99 {p99:.1f} ms, max {st.max():.1f} ms, "
            f"{over} over the deadline" + (f", {late.size} late" if late.size else "")
        )
    else:
        ax.text(0.5, 0.5, "no solves recorded", transform=ax.transAxes, ha="center")
    ax.axvline(deadline, color="tab:red", ls="--", lw=1.5, label=f"deadline {deadline:.0f} ms")
    ax.set_xlabel("solve time [ms]")
    ax.set_ylabel("solves (log scale)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def draw(flight: Flight, name: str, fan_period: float | None = None) -> Figure:
    makers: dict[str, Callable[[], Figure]] = {
        "fig5_position_velocity": lambda: fig5_position_velocity(flight, fan_period),
        "fig6_attitude_rates": lambda: fig6_attitude_rates(flight, fan_period),
        "top_view": lambda: top_view(flight, fan_period),
        "height_above_deck": lambda: height_above_deck(flight, fan_period),
        "phases": lambda: phases(flight),
        "solve_times": lambda: solve_times(flight),
    }
    return makers[name]()


def write_figures(
    flight: Flight, out_dir: Path, fan_period: float | None = None
) -> dict[str, Path]:
    """Every figure as ``out_dir/<name>.png``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name in FIGURES:
        fig = draw(flight, name, fan_period)
        path = out_dir / f"{name}.png"
        fig.savefig(path, dpi=DPI)
        paths[name] = path
    return paths
