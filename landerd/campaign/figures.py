"""Figures of a campaign (matplotlib, Agg): FPE CDF, outcomes, and success / FPE / clearance
against the dispersions that matter most.

"Matter most": the largest absolute Spearman rank correlation between a drawn value (each
component of a vector on its own, the number of poles for ``obstacles``) and whether the run
landed (drawn as the share landed per bin), its FPE (landed runs) or its clearance (runs with
obstacles). The ranking is also written to
``sensitivity.json``.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

TOP = 3  # dispersions drawn per measure
MIN_RUNS = 5  # fewer runs with a measure: no correlation is drawn for it


def features(records: Sequence[dict[str, Any]]) -> dict[str, np.ndarray]:
    """Drawn values as numeric columns (NaN where a run has none), constant ones left out."""
    cols: dict[str, list[float]] = {}
    for i, r in enumerate(records):
        for key, value in r["drawn"].items():
            if key == "scenario":
                continue
            if key == "obstacles":
                items = {"obstacles (count)": float(len(value))}
            elif isinstance(value, list):
                items = {f"{key}[{j}]": float(v) for j, v in enumerate(value)}
            elif isinstance(value, (int, float)) and not isinstance(value, bool):
                items = {key: float(value)}
            else:
                continue
            for name, v in items.items():
                cols.setdefault(name, [np.nan] * len(records))[i] = v
    out = {}
    for name, col in cols.items():
        arr = np.array(col)
        finite = arr[np.isfinite(arr)]
        if finite.size and np.ptp(finite) > 0:
            out[name] = arr
    return out


def spearman(x: np.ndarray, y: np.ndarray) -> float | None:
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < MIN_RUNS:
        return None
    rx, ry = _ranks(x[ok]), _ranks(y[ok])
    if np.std(rx) == 0 or np.std(ry) == 0:
        return None
    return float(np.corrcoef(rx, ry)[0, 1])


def _ranks(a: np.ndarray) -> np.ndarray:
    """Average ranks (ties share their mean rank)."""
    order = np.argsort(a, kind="stable")
    ranks = np.empty(len(a))
    ranks[order] = np.arange(len(a), dtype=float)
    for value in np.unique(a):
        tie = a == value
        if tie.sum() > 1:
            ranks[tie] = ranks[tie].mean()
    return ranks


def sensitivity(records: Sequence[dict[str, Any]]) -> dict[str, list[tuple[str, float]]]:
    feats = features(records)
    measures = _measures(records)
    out: dict[str, list[tuple[str, float]]] = {}
    for measure, y in measures.items():
        ranked = [(name, spearman(x, y)) for name, x in feats.items()]
        kept = [(n, rho) for n, rho in ranked if rho is not None]
        out[measure] = sorted(kept, key=lambda item: -abs(item[1]))
    return out


def _measures(records: Sequence[dict[str, Any]]) -> dict[str, np.ndarray]:
    def col(key: str, landed_only: bool) -> np.ndarray:
        return np.array(
            [
                r[key] if r[key] is not None and (r["landed"] or not landed_only) else np.nan
                for r in records
            ],
            dtype=float,
        )

    landed = np.array([1.0 if r["landed"] else 0.0 for r in records])
    return {
        "landed": landed,
        "fpe_m": col("fpe_m", True),
        "clearance_m": col("clearance_m", False),
    }


def write_figures(records: Sequence[dict[str, Any]], out: str | Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    written = []
    fpes = np.sort([r["fpe_m"] for r in records if r["landed"] and r["fpe_m"] is not None])

    fig, ax = plt.subplots(figsize=(6, 4))
    if fpes.size:
        ax.step(100 * fpes, np.arange(1, fpes.size + 1) / fpes.size, where="post")
    ax.set_xlabel("final position error, cm (landed runs)")
    ax.set_ylabel("fraction of landed runs")
    ax.set_title(f"FPE CDF ({fpes.size} landed of {len(records)})")
    ax.grid(alpha=0.3)
    written.append(_save(fig, out / "fpe_cdf.png"))

    fig, ax = plt.subplots(figsize=(7, 4))
    by = Counter(r["outcome"] for r in records)
    names = sorted(by, key=lambda k: -by[k])
    ax.barh([n[:40] for n in names], [by[n] for n in names])
    ax.invert_yaxis()
    ax.set_xlabel("runs")
    ax.set_title("outcomes")
    written.append(_save(fig, out / "outcomes.png"))

    ranking = sensitivity(records)
    feats, measures = features(records), _measures(records)
    rows = [(m, items[:TOP]) for m, items in ranking.items() if items]
    if rows:
        fig, axes = plt.subplots(
            len(rows), TOP, figsize=(3.4 * TOP, 3.0 * len(rows)), squeeze=False
        )
        for row, (measure, items) in zip(axes, rows, strict=True):
            for ax in row[len(items) :]:
                ax.set_visible(False)
            for ax, (name, rho) in zip(row, items, strict=False):
                x, y = feats[name], measures[measure]
                ok = np.isfinite(x) & np.isfinite(y)
                if measure == "landed":
                    _success_by_bin(ax, x[ok], y[ok])
                else:
                    ax.scatter(x[ok], 100 * y[ok], s=6, alpha=0.6)
                    ax.set_ylabel(_LABELS[measure])
                ax.set_xlabel(name)
                ax.set_title(f"Spearman rho {rho:+.2f}", fontsize=9)
                if measure == "clearance_m":
                    ax.axhline(0.0, color="r", lw=0.8)
                    top = float(np.max(100 * y[ok])) if ok.any() else 1.0
                    ax.set_ylim(top=min(top, 150.0) + 5.0)  # the near misses, not the far
        fig.tight_layout()
        written.append(_save(fig, out / "sensitivity.png"))
    (out / "sensitivity.json").write_text(
        json.dumps(
            {m: [{"dispersion": n, "spearman": r} for n, r in v] for m, v in ranking.items()},
            indent=1,
        )
    )
    return written


_LABELS = {"fpe_m": "FPE, cm", "clearance_m": "clearance beyond margin, cm"}
BINS = 8


def _success_by_bin(ax: Any, x: np.ndarray, landed: np.ndarray) -> None:
    """Share of landed runs in equal-width bins of the drawn value (run count over each bar)."""
    edges = np.linspace(x.min(), x.max(), BINS + 1)
    which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, BINS - 1)
    centres = 0.5 * (edges[:-1] + edges[1:])
    for b in range(BINS):
        n = int(np.sum(which == b))
        if n:
            rate = float(np.mean(landed[which == b]))
            ax.bar(centres[b], 100 * rate, width=0.9 * (edges[1] - edges[0]), color="C2")
            ax.text(centres[b], 100 * rate + 1, str(n), ha="center", fontsize=6)
    ax.set_ylim(0, 110)
    ax.set_ylabel("landed, % of runs")


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=110, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path
