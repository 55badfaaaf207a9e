"""``landerd bench landing --plot DIR``: the bench's FPE table as a bar chart beside the paper's.

Ours: mean FPE over the landed runs with a one-sigma bar and the worst run marked; the paper's
Table I (Gazebo) beside it where the scenario is one of its four.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch

OURS = "tab:blue"
PAPER = "0.6"
FILE_NAME = "landing_fpe.png"


def fpe_chart(rows: Sequence[Mapping[str, Any]], paper_cm: Mapping[str, float]) -> Figure:
    """Rows as ``landerd bench landing --json`` prints them (``name``, ``fpe_m``, ...)."""
    fig = Figure(figsize=(max(7.0, 1.6 * len(rows) + 2.0), 4.8), dpi=110, layout="constrained")
    ax = fig.add_subplot()
    x = np.arange(len(rows), dtype=float)
    width = 0.38
    top = 0.0
    for i, row in enumerate(rows):
        f = row.get("fpe_m") or {}
        mean, std, worst = f.get("mean"), f.get("std"), f.get("max")
        paper = paper_cm.get(str(row.get("name")))
        ours_x = x[i] - width / 2 if paper is not None else x[i]
        if mean is not None:
            ax.bar(
                ours_x,
                100 * mean,
                width,
                color=OURS,
                yerr=100 * std if std is not None else None,
                capsize=4,
                gid=f"ours:{row.get('name')}",
            )
            label_y = 100 * max(mean + (std or 0.0), worst if worst is not None else 0.0)
            ax.annotate(
                f"{100 * mean:.1f}",
                (ours_x, label_y),  # above the error bar and the worst-run mark
                xytext=(0, 3),
                textcoords="offset points",
                ha="center",
                fontsize=8,
            )
            top = max(top, 100 * (mean + (std or 0.0)))
            if worst is not None:
                ax.plot(ours_x, 100 * worst, "_", color="k", ms=14, mew=2)
                top = max(top, 100 * worst)
        else:
            ax.text(ours_x, 0.1, "none\nlanded", ha="center", va="bottom", fontsize=8)
        if paper is not None:
            px = x[i] + width / 2
            ax.bar(px, paper, width, color=PAPER, hatch="//", gid=f"paper:{row.get('name')}")
            ax.annotate(
                f"{paper:.1f}",
                (px, paper),
                xytext=(0, 3),
                textcoords="offset points",
                ha="center",
                fontsize=8,
            )
            top = max(top, paper)
    labels = [f"{r.get('name')}\n{r.get('landed', '?')}/{r.get('runs', '?')} landed" for r in rows]
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylim(0.0, max(top * 1.2, 1.0))
    ax.set_ylabel("final position error [cm]")
    ax.set_title("Landing accuracy (FPE): landerd vs the paper", fontsize=11)
    ax.legend(
        handles=[
            Patch(facecolor=OURS, label="landerd, simulated time: mean ± std (—: worst run)"),
            Patch(facecolor=PAPER, hatch="//", label="paper, Table I (Gazebo)"),
        ],
        fontsize=8,
        loc="upper left",
    )
    ax.grid(axis="y", alpha=0.3)
    return fig


def write_fpe_chart(
    rows: Sequence[Mapping[str, Any]], paper_cm: Mapping[str, float], out_dir: str | Path
) -> Path:
    """Draw :func:`fpe_chart` to ``out_dir/landing_fpe.png``; returns the path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / FILE_NAME
    fpe_chart(rows, paper_cm).savefig(path)
    return path
