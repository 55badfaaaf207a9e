"""The verdict of a campaign: success rate with its exact confidence bound, accuracy, safety.

``success_ci95`` is the Clopper-Pearson interval (exact binomial, two-sided 95 %): the bound a
safety case can cite for "lands with probability at least lo". A run is a success when its
outcome is ``landed``; every other outcome string counts under its own name. ``fpe_m`` is over
landed runs. ``clearance_m`` of a run is the drone centre's closest approach to an obstacle
surface on truth less the 0.30 m safety margin (the controller's ``safety_margin``), so
``margin_violations`` counts runs with a negative one and ``min_clearance_m`` is the least.
``hard_contacts`` counts runs that touched the ground or the deck at more than
``HARD_CONTACT_MPS`` downward (``contact_speed_max_mps``: a dive into the ground the drone
climbed out of counts, though it is no collision and the run may still land).
``landings_per_core_minute`` is runs per minute of the CPU time the runs themselves took
(thread time on their workers); ``wall_s``, ``engine`` and ``workers`` describe the command
that wrote the verdict (a resumed campaign: the last one).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.stats import beta

from landerd.report.summary import stats

WORST = 10  # runs listed under "worst"
# keys that describe how the verdict was computed, not what the runs gave
TIMING_KEYS = ("engine", "workers", "wall_s", "landings_per_core_minute")
# m/s down at a contact beyond which it is an impact, not a landing: twice ArduCopter's own
# LAND_SPEED (0.5 m/s); the paper four touch down at 0.1-0.4 m/s on average
HARD_CONTACT_MPS = 1.0


def clopper_pearson(successes: int, n: int, level: float = 0.95) -> tuple[float, float]:
    if n == 0:
        return 0.0, 1.0
    a = 1.0 - level
    lo = 0.0 if successes == 0 else float(beta.ppf(a / 2, successes, n - successes + 1))
    hi = 1.0 if successes == n else float(beta.ppf(1 - a / 2, successes + 1, n - successes))
    return lo, hi


def verdict(
    records: Sequence[dict[str, Any]], engine: str, workers: int, wall_s: float
) -> dict[str, Any]:
    n = len(records)
    landed = sum(1 for r in records if r["outcome"] == "landed")
    fpes = np.array([r["fpe_m"] for r in records if r["landed"] and r["fpe_m"] is not None])
    clearances = [r["clearance_m"] for r in records if r["clearance_m"] is not None]
    cpu = sum(r.get("timing", {}).get("cpu_s", 0.0) for r in records)
    # records from before the key: no contact known
    contacts = [c for r in records if (c := r.get("contact_speed_max_mps")) is not None]
    lo, hi = clopper_pearson(landed, n)
    return {
        "runs": n,
        "landed": landed,
        "success_rate": landed / n if n else None,
        "success_ci95": [lo, hi],
        "outcomes": dict(sorted(Counter(r["outcome"] for r in records).items())),
        "fpe_m": _stats(fpes),
        "min_clearance_m": min(clearances) if clearances else None,
        "margin_violations": sum(1 for c in clearances if c < 0.0),
        "collisions": sum(1 for r in records if r["collided"]),
        # the stop guard braking instead of the NMPC's command (records before it: none)
        "guard_runs": sum(1 for r in records if (r.get("guard_brakes") or 0) > 0),
        "guard_brakes": sum(r.get("guard_brakes") or 0 for r in records),
        "hard_contacts": sum(1 for c in contacts if c > HARD_CONTACT_MPS),
        "contact_speed_max_mps": max(contacts) if contacts else None,
        "worst": [
            {
                "run": r["run"],
                "scenario": r["scenario"],
                "outcome": r["outcome"],
                "fpe_m": r["fpe_m"],
                "clearance_m": r["clearance_m"],
            }
            for r in sorted(records, key=_badness, reverse=True)[:WORST]
        ],
        "engine": engine,
        "workers": workers,
        "wall_s": wall_s,
        "landings_per_core_minute": 60.0 * n / cpu if cpu > 0 else None,
    }


def _stats(values: np.ndarray) -> dict[str, float | None]:
    return stats(values, (50, 95, 99))


def _badness(r: dict[str, Any]) -> tuple[int, int, int, float, float]:
    """Collisions first, then the runs that did not land, margin violations, then large FPE."""
    clearance = r["clearance_m"]
    return (
        int(r["collided"]),
        int(not r["landed"]),
        int(clearance is not None and clearance < 0.0),
        -(clearance if clearance is not None else np.inf),
        r["fpe_m"] if r["fpe_m"] is not None else 0.0,
    )


def format_verdict(v: dict[str, Any]) -> str:
    def cm(x: float | None) -> str:
        return "-" if x is None else f"{100 * x:.1f} cm"

    f = v["fpe_m"]
    lo, hi = v["success_ci95"]
    rate = "-" if v["success_rate"] is None else f"{100 * v['success_rate']:.1f} %"
    lines = [
        f"runs {v['runs']}  landed {v['landed']}  success {rate}  "
        f"(95 % CI {100 * lo:.1f} .. {100 * hi:.1f} %)",
        "outcomes: " + ", ".join(f"{k} {n}" for k, n in v["outcomes"].items()),
        f"FPE mean {cm(f['mean'])}  p50 {cm(f['p50'])}  p95 {cm(f['p95'])}  "
        f"p99 {cm(f['p99'])}  max {cm(f['max'])}",
        f"closest to an obstacle beyond the margin {cm(v['min_clearance_m'])}  "
        f"margin violations {v['margin_violations']}  collisions {v['collisions']}",
        f"stop guard braked in {v.get('guard_runs', 0)} runs, "
        f"{v.get('guard_brakes', 0)} ticks in all",
    ]
    fastest = v.get("contact_speed_max_mps")
    if fastest is not None:
        lines.append(
            f"contacts faster than {HARD_CONTACT_MPS:.1f} m/s down in {v['hard_contacts']} runs "
            f"(the fastest {fastest:.2f} m/s)"
        )
    worst = [w for w in v["worst"] if w["outcome"] != "landed" or (w["clearance_m"] or 1) < 0]
    for w in worst[:5]:
        lines.append(
            f"  run {w['run']:>5} {w['scenario']:<16} {w['outcome']:<12} FPE {cm(w['fpe_m'])}"
            f"  clearance {cm(w['clearance_m'])}"
        )
    lpm = v["landings_per_core_minute"]
    lines.append(
        f"{v['engine']} engine, {v['workers']} workers, {v['wall_s']:.0f} s wall, "
        f"{'-' if lpm is None else f'{lpm:.1f}'} landings per core-minute"
    )
    return "\n".join(lines)
