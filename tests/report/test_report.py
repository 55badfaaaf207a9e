"""`landerd report` on simulated flights recorded with the real Recorder: landed, aborted, torn."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgb
from matplotlib.image import imread
from matplotlib.patches import Circle

from landerd.cli import main as cli_main
from landerd.io.mcap_files import iter_topic, recover
from landerd.report.figures import FIGURES, OBSTACLE, SAFETY, top_view
from landerd.report.load import load_flight
from landerd.report.summary import summarise
from landerd.sim.scenario import builtin
from tests.report.flights import record_sim_flight

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def landed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    path = tmp_path_factory.mktemp("landed") / "flight.mcap"
    # short chunks (50 ms of wall time) so that a torn copy keeps most of the flight
    result = record_sim_flight("static_obstacle", path, flush_interval=0.05)
    return path, result


@pytest.fixture(scope="module")
def landed_report(landed: tuple[Path, Any]) -> Path:
    out = landed[0].parent / "report"
    assert cli_main(["report", str(landed[0]), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def aborted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The platform's mocap drops out for 1 s mid-approach: the mission aborts; cut at 14 s."""
    path = tmp_path_factory.mktemp("aborted") / "flight.mcap"
    result = record_sim_flight("dropouts", path, time_limit=14.0)
    assert any(phase == "ABORT" for _, phase in result.phases)
    return path


def _summary(out: Path) -> dict[str, Any]:
    return json.loads((out / "summary.json").read_text())


def _touchdown_step(path: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """The raw step record carrying the transition into TOUCHDOWN, and that event."""
    for step in iter_topic(path, "/landerd/step"):
        for ev in step["events"]:
            if ev["kind"] == "transition" and ev["data"].get("to") == "TOUCHDOWN":
                return step, ev
    raise AssertionError("no touchdown event recorded")


def test_summary_fpe_is_the_touchdown_events(landed: tuple[Path, Any], landed_report: Path):
    path, run = landed
    s = _summary(landed_report)
    step, event = _touchdown_step(path)
    # the event's own number (the mission formats it into its reason) ...
    said = float(re.search(r"([0-9.]+) m off centre", event["message"]).group(1))
    assert s["fpe_m"] == pytest.approx(said, abs=5e-4)
    # ... is |estimate - platform estimate| of the step that carries it
    fpe = np.linalg.norm(np.subtract(step["estimate"][0:2], step["platform_position"][0:2]))
    assert s["fpe_m"] == pytest.approx(fpe, abs=1e-12)
    assert s["touchdown"]["event"] == event["message"]
    assert s["outcome"] == "landed"
    assert run.fpe is not None and abs(s["fpe_m"] - run.fpe) < 0.03  # estimate vs the world's truth
    md = (landed_report / "summary.md").read_text()
    assert f"FPE {100 * s['fpe_m']:.2f} cm" in md


def test_summary_numbers_match_the_run(landed: tuple[Path, Any], landed_report: Path):
    _, run = landed
    s = _summary(landed_report)
    assert [p["phase"] for p in s["phases"]] == [name for _, name in run.phases]
    assert s["solver"]["answers_used"] == len(run.solve_times) - run.solver_failures
    assert s["solver"]["solve_ms"]["max"] == pytest.approx(1e3 * max(run.solve_times))
    assert s["solver"]["deadline_ms"] == pytest.approx(60.0)  # 0.6 of a 10 Hz tick
    ob = s["obstacles"]
    assert ob["safety_margin_m"] == pytest.approx(0.30)
    # drawn from the estimate; the world measures the truth: within the mocap noise and a tick
    assert ob["min_clearance_m"] == pytest.approx(run.min_clearance, abs=0.05)
    # the truth kept the margin, so the report must say so
    assert run.min_clearance >= 0.30, run.min_clearance
    assert ob["margin_kept"] is True
    assert s["logging"]["file_complete"] is True
    assert s["logging"]["missing_ticks"] == 0
    assert s["failsafes"]["count"] == 0


def _assert_real_image(path: Path) -> None:
    img = imread(path)
    h, w = img.shape[:2]
    assert h >= 300 and w >= 400, (path.name, img.shape)
    rgb = img[..., :3]
    inked = np.any(rgb < 0.9, axis=2).mean()
    packed = (rgb * 255).astype(np.uint32) @ np.array([1 << 16, 1 << 8, 1], dtype=np.uint32)
    colours = len(np.unique(packed))
    assert inked > 0.01, (path.name, inked)  # not blank
    assert colours > 20, (path.name, colours)  # lines, fans, text: not one flat colour


def test_figures_are_real_images(landed_report: Path):
    for name in FIGURES:
        _assert_real_image(landed_report / f"{name}.png")
    assert json.loads((landed_report / "foxglove_layout.json").read_text())["configById"]


def test_top_view_draws_the_obstacle_and_its_safety_circle(landed: tuple[Path, Any]):
    flight = load_flight(landed[0])
    (obstacle,) = builtin("static_obstacle").obstacles
    (ox, oy), r = obstacle.position, obstacle.radius
    margin = flight.settings.safety_margin
    fig = top_view(flight)
    ax = fig.axes[0]
    circles = [(p.center, p.radius) for p in ax.patches if isinstance(p, Circle)]
    for radius in (r, r + margin):
        assert any(
            np.allclose(c, (ox, oy), atol=0.01) and abs(rad - radius) < 1e-9 for c, rad in circles
        ), (radius, circles)
    # and on the image: the pole's colour at its centre, the safety zone's between r and r+margin
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    img = np.asarray(canvas.buffer_rgba())[..., :3] / 255.0

    def pixel(x: float, y: float) -> np.ndarray:
        px, py = ax.transData.transform((x, y))
        return img[round(float(img.shape[0] - py)), round(float(px))]

    assert np.allclose(pixel(ox, oy), to_rgb(OBSTACLE), atol=0.04)
    d = r + margin / 2  # inside the ring, away from the path (which passes below it)
    ring = pixel(ox + d * np.cos(1.1), oy + d * np.sin(1.1))
    alpha = 0.45
    assert np.allclose(ring, alpha * np.array(to_rgb(SAFETY)) + (1 - alpha), atol=0.06), ring
    outside = pixel(ox + (r + margin + 0.1) * np.cos(1.1), oy + (r + margin + 0.1) * np.sin(1.1))
    assert np.all(outside > 0.9)  # white beyond the safety circle


def test_torn_file(landed: tuple[Path, Any], tmp_path: Path):
    path, _ = landed
    torn = tmp_path / "torn.mcap"
    shutil.copyfile(path, torn)
    full = sum(1 for _ in iter_topic(path, "/landerd/step"))
    with open(torn, "r+b") as f:
        f.truncate(int(path.stat().st_size * 0.6))  # killed mid-flight: no summary, no footer
    out = tmp_path / "torn-report"
    assert cli_main(["report", str(torn), "--out", str(out)]) == 0
    s = _summary(out)
    assert s["logging"]["file_complete"] is False
    assert s["logging"]["read_stopped_by"]
    assert 0 < s["ticks"] < full
    for name in FIGURES:
        _assert_real_image(out / f"{name}.png")
    # the recovered file reads the same steps, and completely
    fixed = tmp_path / "recovered.mcap"
    recover(torn, fixed)
    s2 = summarise(load_flight(fixed))
    assert s2["logging"]["file_complete"] is True
    assert s2["ticks"] == s["ticks"]


def test_aborted_flight(aborted: Path, tmp_path: Path):
    out = tmp_path / "report"
    assert cli_main(["report", str(aborted), "--out", str(out)]) == 0
    s = _summary(out)
    assert s["outcome"] == "aborted"
    assert s["fpe_m"] is None and s["touchdown"] is None
    assert "ABORT" in s["phase_durations_s"]
    kinds = [e["kind"] for e in s["failsafes"]["events"]]
    assert "transition" in kinds  # the transition into ABORT, with its reason
    assert any("ABORT" in e["message"] for e in s["failsafes"]["events"])
    assert s["obstacles"] is None  # the scenario has none
    for name in FIGURES:
        _assert_real_image(out / f"{name}.png")
    assert "FPE: none" in (out / "summary.md").read_text()


def test_unreadable_files_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    assert cli_main(["report", str(junk)]) == 2
    assert cli_main(["report", str(tmp_path / "missing.mcap")]) == 2
    assert "error:" in capsys.readouterr().err
