"""The landing bench's table: FPE, clearance, solve times and outcomes per scenario, and the
paper's Table I beside ours when all four of its scenarios ran."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from landerd.bench.landing import PAPER_FPE_CM


def format_table(
    rows: Sequence[dict[str, Any]],
    solver: str = "",
    extras: dict[str, dict[str, Any]] | None = None,
) -> str:
    """Table I of the paper (FPE) beside ours, with the extra columns."""

    def cm(v: float | None) -> str:
        return "-" if v is None else f"{100 * v:.1f}"

    def ms(v: float | None) -> str:
        return "-" if v is None else f"{v:.1f}"

    head = (
        f"{'scenario':<16} {'landed':>7} {'FPE cm mean':>11} {'std':>5} {'max':>5} "
        f"{'paper':>5} {'clear cm':>8} {'coll':>4} {'solve ms p50/p99/max':>20} "
        f"{'fails':>5} {'dur s':>6} {'retry':>5} {'late':>4} {'bad':>4} {'v_td':>5}  outcomes"
    )
    lines = [f"landing bench ({solver})" if solver else "landing bench", head, "-" * len(head)]
    for r in rows:
        f, s = r["fpe_m"], r["solve_ms"]
        paper = PAPER_FPE_CM.get(r["name"])
        solve = f"{ms(s['p50'])}/{ms(s['p99'])}/{ms(s['max'])}"
        dur = r["duration_s"]["mean"]
        lines.append(
            f"{r['name']:<16} {r['landed']:>3}/{r['runs']:<3} {cm(f['mean']):>11} "
            f"{cm(f['std']):>5} {cm(f['max']):>5} {('-' if paper is None else paper):>5} "
            f"{cm(r['min_clearance_m']):>8} {r['collisions']:>4} {solve:>20} "
            f"{r['failsafes']:>5} {('-' if dur is None else f'{dur:.1f}'):>6} "
            f"{r.get('land_retries', 0):>5}"
            + _extra(extras.get(r["name"]) if extras else None)
            + f"  {_outcomes(r.get('outcomes', {}))}"
        )
    lines += _table_one(rows)
    lines.append(
        "FPE over landed runs; paper = Table I (Gazebo); clear = min distance to an obstacle "
        "surface minus the safety margin; dur = land command to touchdown; retry = 'land' asked "
        "again after an abort; late = solves over the daemon's budget (--timing measured); bad = "
        "unusable solves; v_td = touchdown m/s; outcomes = runs per outcome (landed: on the deck, "
        "mission LANDED, motors off). Scenario time starts when the autopilot is ready to arm."
    )
    return "\n".join(lines)


def _table_one(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The paper's own layout (static / moving x without / with obstacle), when all four ran."""
    fpe = {r["name"]: r["fpe_m"]["mean"] for r in rows}
    if not all(name in fpe for name in PAPER_FPE_CM):
        return []

    def cell(name: str) -> str:
        ours = "-" if fpe[name] is None else f"{100 * fpe[name]:.1f}"
        return f"{ours:>6} {PAPER_FPE_CM[name]:>6}"

    return [
        "",
        f"{'Table I, FPE cm':<18} {'static platform':^13}   {'moving 1 m/s':^13}",
        f"{'':<18} {'ours':>6} {'paper':>6}   {'ours':>6} {'paper':>6}",
        f"{'without obstacle':<18} {cell('static')}   {cell('moving')}",
        f"{'with obstacle':<18} {cell('static_obstacle')}   {cell('moving_obstacle')}",
        "",
    ]


def _outcomes(counts: dict[str, int]) -> str:
    return ", ".join(f"{name} {n}" for name, n in counts.items()) or "-"


def _extra(e: dict[str, Any] | None) -> str:
    if e is None:
        return ""
    td = "-" if e["touchdown"] is None else f"{e['touchdown']:.2f}"
    return f" {e['late']:>4} {e['failed']:>4} {td:>5}"
