"""`landerd bench margin`: the barrier's loss under one-tick errors (a bias adds up to
bias / decay, noise partly cancels), the buffer it asks per loop rate, and the command end to end on
real flights past a pole."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from landerd.campaign.margin import RunErrors, barrier_loss, required_buffer


def test_a_steady_push_toward_the_pole_costs_bias_over_decay() -> None:
    assert abs(barrier_loss(np.full(400, 0.01), 0.4) - 0.01 / 0.4) < 1e-9
    assert abs(barrier_loss(np.full(400, 0.01), 0.225) - 0.01 / 0.225) < 1e-9


def test_noise_partly_cancels_and_errors_away_from_the_pole_cost_nothing() -> None:
    rng = np.random.default_rng(3)
    noise = rng.normal(0.0, 0.01, 2000)
    # the worst case, every tick's error as large as the largest and toward the pole, would
    # cost max / decay (7.7 cm); zero-mean noise costs its running sum's extreme (4.6 cm)
    loss = barrier_loss(noise, 0.4)
    assert 0.01 < loss < 0.75 * float(noise.max()) / 0.4
    assert barrier_loss(np.full(100, -0.05), 0.4) == 0.0


def test_the_buffer_is_the_worst_loss_per_rate_plus_the_largest_estimate_error() -> None:
    runs = [
        RunErrors(0, 10.0, np.array([0.01, 0.02]), 0.015, np.array([0.004, 0.006])),
        RunErrors(1, 20.0, np.array([0.01]), 0.03, np.array([0.002])),
        RunErrors(2, 10.0, np.array([0.03]), 0.02, np.array([0.001])),
    ]
    out = required_buffer(runs)
    assert abs(out["rates"]["10"]["buffer_m"] - (0.02 + 0.006)) < 1e-12
    assert abs(out["rates"]["20"]["buffer_m"] - (0.03 + 0.006)) < 1e-12
    assert abs(out["required_buffer_m"] - 0.036) < 1e-12
    assert out["rates"]["10"]["ticks"] == 3 and out["eps_ticks"] == 4
    assert [w["run"] for w in out["worst_runs"]] == [1, 2, 0]  # 3.2, 2.1, 2.1 cm


CAMPAIGN = """\
name: margin-check
seed: 5
runs: 2
scenarios: [static]
dispersions:
  operator.arm: {uniform: [1.0, 1.5]}
  wind.mean: {normal: {mean: [0, 0, 0], std: [0.4, 0.4, 0]}}
  drone.start: {box: [[0.0, -0.3, 0], [0.4, 0.3, 0]]}
  obstacles: {poles: {count: [1, 1], along: [0.4, 0.6], offset: [-0.1, 0.1], clearance: 0.2}}
"""


def test_the_command_measures_real_flights_past_a_pole(tmp_path: Path) -> None:
    file = tmp_path / "margin.yaml"
    file.write_text(CAMPAIGN)
    done = subprocess.run(
        [sys.executable, "-m", "landerd.cli", "bench", "margin", str(file), "--jobs", "1"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    text = subprocess.run(
        [
            sys.executable,
            "-m",
            "landerd.cli",
            "bench",
            "margin",
            str(file),
            "--runs",
            "1",
            "--jobs",
            "1",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    out = json.loads(text.stdout)
    assert out["runs"] == 1 and out["seed"] == 5
    rate = out["rates"]["10"]
    assert rate["ticks"] > 10  # the flight passed the pole within a metre of its barrier
    # a real loop misses its plan by something, and by far less than the margin
    assert 0.0 < rate["delta_max_m"] < 0.30
    assert 0.0 < out["eps_max_m"] < 0.30
    assert out["required_buffer_m"] == rate["buffer_m"]
    assert "required controller.cbf_buffer" in done.stdout


def test_a_bad_campaign_is_an_error_naming_the_key(tmp_path: Path) -> None:
    file = tmp_path / "bad.yaml"
    file.write_text(CAMPAIGN.replace("runs: 2", "runs: -3"))
    done = subprocess.run(
        [sys.executable, "-m", "landerd.cli", "bench", "margin", str(file)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    assert "runs" in done.stderr
