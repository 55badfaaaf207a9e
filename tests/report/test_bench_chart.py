"""`landerd bench landing --plot DIR`: the FPE table drawn beside the paper's numbers."""

from __future__ import annotations

from pathlib import Path

import pytest
from matplotlib.image import imread

from landerd.bench.landing import PAPER_FPE_CM
from landerd.cli import main as cli_main
from landerd.report.bench_chart import FILE_NAME, fpe_chart, write_fpe_chart


def _row(name: str, mean: float | None, std: float | None, worst: float | None) -> dict:
    return {
        "name": name,
        "runs": 3,
        "landed": 0 if mean is None else 3,
        "fpe_m": {"mean": mean, "std": std, "max": worst},
    }


ROWS = [
    _row("static", 0.009, 0.002, 0.012),
    _row("moving_obstacle", 0.031, 0.01, 0.05),
    _row("gusts", 0.02, 0.005, 0.03),  # not in the paper's table
    _row("circle", None, None, None),  # nothing landed
]


def _bars(fig) -> dict[str, float]:
    ax = fig.axes[0]
    return {p.get_gid(): p.get_height() for p in ax.patches if p.get_gid()}


def test_bars_are_the_table_and_the_paper():
    bars = _bars(fpe_chart(ROWS, PAPER_FPE_CM))
    assert bars == pytest.approx(
        {
            "ours:static": 0.9,
            "paper:static": 2.1,
            "ours:moving_obstacle": 3.1,
            "paper:moving_obstacle": 5.2,
            "ours:gusts": 2.0,
        }
    )
    texts = [t.get_text() for t in fpe_chart(ROWS, PAPER_FPE_CM).axes[0].texts]
    assert "none\nlanded" in texts


def test_written_chart_is_an_image(tmp_path: Path):
    path = write_fpe_chart(ROWS, PAPER_FPE_CM, tmp_path / "plots")
    img = imread(path)
    assert path.name == FILE_NAME and img.shape[0] > 300 and img.shape[1] > 500
    assert (img[..., :3] < 0.9).any(axis=2).mean() > 0.02


@pytest.mark.slow
def test_bench_landing_plot_option(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    out = tmp_path / "plots"
    argv = ["bench", "landing", "--scenarios", "static", "--runs", "1", "--plot", str(out)]
    assert cli_main(argv) == 0
    printed = capsys.readouterr().out
    assert f"chart: {out / FILE_NAME}" in printed
    img = imread(out / FILE_NAME)
    assert (img[..., :3] < 0.9).any(axis=2).mean() > 0.02
