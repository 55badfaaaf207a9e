"""What the barrier must keep beyond the 0.30 m margin, from the tracking error the loop shows.

The plan's discrete barrier, with ``b = distance - R`` (centre to pole surface minus the
barrier's radius ``R``), asks ``b(x_1) >= (1 - gamma) b(x_0)`` over each plan step; near the
boundary the squared form ``h = d^2 - R^2 ~ 2 R b`` asks the same. The loop re-plans every tick
from the estimate, which lands ``delta`` (a vector) away from where the previous plan put it one
tick on: model error, wind, the autopilot's own loop, estimator noise. Only its component
toward the pole, ``delta_n``, lowers ``b``; per tick of length ``T`` the barrier gives

    b_next >= (1 - g) b - delta_n,   g = 1 - (1 - gamma)^(T / dt),

so where the barrier binds, ``b`` is no lower than ``-S`` with ``S_n = (1 - g) S_{n-1} +
delta_n``, the errors toward the pole summed with the barrier's own decay (a bias accumulates
to ``bias / g``; noise partly cancels). The truth is ``eps`` from the estimate, so it keeps

    distance >= radius + safety_margin + cbf_buffer - max S - max eps,

and the margin holds on truth when ``cbf_buffer >= max S + max eps``. ``S`` and ``eps`` are
measured here on every tick where a pole's barrier is within ``NEAR`` of the estimate and the
estimator says it is tracking (a rejected or re-acquired pose makes the next ``HEALTHY_AFTER`` s
the pose failsafes' business, not the barrier's), on the flights of a campaign (the tuning campaign, never a reported one). The bound is as good as the
sample: the note says which campaign and how many ticks.
"""

from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from landerd.campaign.draw import draw_run
from landerd.campaign.fly import fly_drawn
from landerd.campaign.spec import Campaign
from landerd.estimator.pose_gate import REJECTIONS

NEAR = 1.0  # m between the estimate and a pole's barrier radius: the ticks that count
# the estimator's own word that it is not tracking: its ticks, and HEALTHY_AFTER s after, are
# the pose failsafes' (pose_coast_age, pose_abort_age), not the barrier's
UNHEALTHY = frozenset(
    {f"pose_{kind}" for kind in REJECTIONS} | {"pose_reacquired", "estimator_reset"}
)
HEALTHY_AFTER = 0.5
FLOWN = ("APPROACH", "TRACK", "DESCEND", "HOLD", "ABORT")


@dataclass(frozen=True)
class RunErrors:
    index: int
    rate_hz: float
    delta: np.ndarray  # m, |estimate one tick on - where the previous plan put it|
    worst: float  # m, the largest S of the module's docstring over the run (0: none)
    eps: np.ndarray  # m, |estimate - truth|, horizontal


def run_errors(campaign: Campaign, index: int) -> RunErrors:
    """Fly run ``index`` of the campaign and keep its near-pole tick errors."""
    run = draw_run(campaign, index)
    cfg = run.config.controller
    dt = cfg.dt
    poles = np.array([[*o.position, o.radius] for o in run.scenario.obstacles], dtype=float)
    radius = cfg.safety_margin + cfg.cbf_buffer
    decay = 1.0 - (1.0 - cfg.gamma) ** (1.0 / (run.config.daemon.rate_hz * dt))
    delta: list[float] = []
    eps: list[float] = []
    prev: dict[str, Any] = {}
    toward_pole: list[float] = []  # this stretch of ticks near a pole
    worst = [0.0]
    unhealthy_t = [-math.inf]

    def end_stretch() -> None:
        if toward_pole:
            worst[0] = max(worst[0], barrier_loss(np.array(toward_pole), decay))
            toward_pole.clear()

    def on_step(world: Any, step: Any) -> None:
        est, sol = step.estimate, step.solution
        if any(e.kind in UNHEALTHY for e in step.events):
            unhealthy_t[0] = step.t
        healthy = step.t - unhealthy_t[0] > HEALTHY_AFTER
        if len(poles) == 0 or est is None or step.phase not in FLOWN or not healthy:
            end_stretch()
            prev.clear()
            return
        p = np.asarray(est[0:2], dtype=float)
        gap = np.hypot(*(poles[:, 0:2] - p).T) - poles[:, 2] - radius
        j = int(np.argmin(gap))
        if gap[j] < NEAR:
            eps.append(float(np.hypot(*(p - world.truth[0:2]))))
            tau = step.t - prev["t"] if prev else math.inf
            if 0.0 < tau <= dt + 1e-9:  # where the last plan put the drone now (stages 0-1)
                x0, x1 = prev["plan"][0, 0:2], prev["plan"][1, 0:2]
                miss = p - (x0 + (tau / dt) * (x1 - x0))
                toward = poles[j, 0:2] - p
                toward /= max(float(np.hypot(*toward)), 1e-9)
                delta.append(float(np.hypot(*miss)))
                toward_pole.append(float(miss @ toward))
            else:
                end_stretch()
        else:
            end_stretch()
        prev.clear()
        if sol is not None and step.fallback == "":
            prev.update(t=step.t, plan=np.asarray(sol.x_pred, dtype=float))

    fly_drawn(run, on_step=on_step)
    end_stretch()
    rate = float(run.config.daemon.rate_hz)
    return RunErrors(index, rate, np.array(delta), worst[0], np.array(eps))


def barrier_loss(toward_pole: np.ndarray, decay: float) -> float:
    """max_n S_n, ``S_n = (1 - decay) S_{n-1} + toward_pole[n]``, ``S_{-1} = 0``: how far below
    its radius a binding barrier lets the estimate go under these one-tick errors."""
    s, worst = 0.0, 0.0
    for d in toward_pole:
        s = (1.0 - decay) * s + float(d)
        worst = max(worst, s)
    return worst


def measure(campaign: Campaign, runs: int, jobs: int) -> list[RunErrors]:
    indices = range(runs)
    if jobs <= 1:
        return [run_errors(campaign, i) for i in indices]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(run_errors, [campaign] * runs, indices))


def required_buffer(results: list[RunErrors]) -> dict[str, Any]:
    """Per loop rate: the error quantiles, max S and the buffer the inequality above asks."""
    out: dict[str, Any] = {"rates": {}}
    eps_all = np.concatenate([r.eps for r in results]) if results else np.zeros(0)
    eps_max = float(eps_all.max()) if eps_all.size else math.nan
    need = -math.inf
    for rate in sorted({r.rate_hz for r in results}):
        d = np.concatenate([r.delta for r in results if r.rate_hz == rate])
        if d.size == 0:
            continue
        worst = max(r.worst for r in results if r.rate_hz == rate)
        buffer = worst + eps_max
        need = max(need, buffer)
        out["rates"][f"{rate:g}"] = {
            "ticks": int(d.size),
            "delta_p99_m": float(np.percentile(d, 99)),
            "delta_max_m": float(d.max()),
            "worst_sum_m": worst,
            "buffer_m": buffer,
        }
    out["eps_ticks"] = int(eps_all.size)
    out["eps_p99_m"] = float(np.percentile(eps_all, 99)) if eps_all.size else math.nan
    out["eps_max_m"] = eps_max
    out["required_buffer_m"] = need if math.isfinite(need) else math.nan
    # the runs that set the bound, to replay (`landerd campaign replay`)
    ranked = sorted(results, key=lambda r: r.worst + (r.eps.max() if r.eps.size else 0.0))
    out["worst_runs"] = [
        {
            "run": r.index,
            "rate_hz": r.rate_hz,
            "worst_sum_m": r.worst,
            "eps_max_m": float(r.eps.max()) if r.eps.size else 0.0,
            "delta_max_m": float(r.delta.max()) if r.delta.size else 0.0,
        }
        for r in ranked[::-1][:5]
    ]
    return out
