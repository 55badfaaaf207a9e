"""`landerd campaign` end to end: a LocalCluster, a loopback Dask cluster of real `dask
scheduler` / `dask worker` processes, Ctrl-C and resume, and the replay of one run.

A few short landings (static deck a metre and a half away) keep this under a minute or so.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from landerd.campaign.verdict import TIMING_KEYS

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]
RUNS = 4
CAMPAIGN = """\
name: short
seed: 21
runs: 4
scenarios: [static]
dispersions:
  operator.arm: {uniform: [1.0, 1.5]}
  truth.mass_scale: {uniform: [0.97, 1.06]}
  wind.mean: {normal: {mean: [0, 0, 0], std: [0.3, 0.3, 0]}}
  drone.start: {box: [[1.2, -0.3, 0], [1.6, 0.3, 0]]}
  obstacles: {poles: {count: [0, 1], along: [0.2, 0.3], offset: [-0.3, 0.3], clearance: 0.2}}
"""


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}  # workers import this checkout


def _campaign(out: Path, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "landerd.cli", "campaign", *args, "--out", str(out), "--json"],
        capture_output=True,
        text=True,
        env=_env(),
        cwd=out.parent,
        timeout=timeout,
    )


def _runs(out: Path) -> dict[int, dict]:
    """Per-run results without their wall-clock and CPU measurements."""
    lines = (out / "runs.jsonl").read_text().splitlines()
    return {r["run"]: {k: v for k, v in r.items() if k != "timing"} for r in map(json.loads, lines)}


def _verdict(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in TIMING_KEYS}


@pytest.fixture(scope="module")
def local(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict]:
    """The campaign flown once on a LocalCluster of two workers: (file, OUT, summary)."""
    base = tmp_path_factory.mktemp("campaign")
    file = base / "short.yaml"
    file.write_text(CAMPAIGN)
    out = base / "local"
    proc = _campaign(out, str(file), "--workers", "2")
    assert proc.returncode == 0, proc.stderr
    return file, out, json.loads(proc.stdout)


def test_a_local_cluster_flies_the_campaign_into_a_verdict(local: tuple[Path, Path, dict]) -> None:
    _file, out, summary = local
    assert summary == json.loads((out / "summary.json").read_text())
    assert summary["runs"] == RUNS and summary["engine"] == "local" and summary["workers"] == 2
    assert summary["landed"] == summary["outcomes"].get("landed", 0)
    assert sum(summary["outcomes"].values()) == RUNS
    assert summary["landed"] >= 3  # a short static landing in mild dispersions
    lo, hi = summary["success_ci95"]
    assert 0.0 <= lo <= summary["success_rate"] <= hi <= 1.0
    assert summary["fpe_m"]["max"] < 0.10
    assert summary["landings_per_core_minute"] > 0
    runs = _runs(out)
    assert sorted(runs) == list(range(RUNS))
    for r in runs.values():
        assert r["drawn"]["scenario"] == "static"
        assert 0.97 <= r["drawn"]["truth.mass_scale"] <= 1.06
        assert r["solves"] > 50
    for name in ("fpe_cdf.png", "outcomes.png"):
        assert (out / name).stat().st_size > 1000


@pytest.fixture
def loopback_cluster(tmp_path: Path) -> Iterator[str]:
    """A real Dask cluster on 127.0.0.1: one `dask scheduler`, one `dask worker` of two."""
    sched_file = tmp_path / "scheduler.json"
    loopback = ["--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0"]
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "dask",
                "scheduler",
                "--port",
                "0",
                *loopback,
                "--scheduler-file",
                str(sched_file),
            ],
            env=_env(),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert sched_file.exists(), "the scheduler did not start"
        procs.append(
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "dask",
                    "worker",
                    *loopback,
                    "--scheduler-file",
                    str(sched_file),
                    "--nworkers",
                    "2",
                    "--nthreads",
                    "1",
                ],
                env=_env(),
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        time.sleep(0.5)
        yield json.loads(sched_file.read_text())["address"]
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_a_loopback_scheduler_gives_the_same_runs(
    local: tuple[Path, Path, dict], loopback_cluster: str, tmp_path: Path
) -> None:
    file, local_out, local_summary = local
    assert loopback_cluster.startswith("tcp://127.0.0.1:")
    out = tmp_path / "cluster"
    proc = _campaign(out, str(file), "--scheduler", loopback_cluster)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["engine"] == "dask" and summary["workers"] == 2
    assert _runs(out) == _runs(local_out)
    assert _verdict(summary) == _verdict(local_summary)


def test_a_campaign_stopped_by_ctrl_c_resumes_to_the_same_summary(
    local: tuple[Path, Path, dict], tmp_path: Path
) -> None:
    file, local_out, local_summary = local
    out = tmp_path / "resumed"
    cmd = [
        sys.executable,
        "-m",
        "landerd.cli",
        "campaign",
        str(file),
        "--out",
        str(out),
        "--workers",
        "1",
        "--json",
    ]
    # Ctrl-C's default action, whatever this test inherited: started in the background of a
    # shell without job control (nohup, `cmd &` in a script) SIGINT is ignored, the child
    # inherits that, and Python then never raises KeyboardInterrupt
    proc = subprocess.Popen(
        cmd,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    runs_file = out / "runs.jsonl"
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and proc.poll() is None:
        if runs_file.exists() and runs_file.read_text().count("\n") >= 1:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    kept = _runs(out)
    assert 1 <= len(kept) < RUNS, "stopped halfway"
    assert all(kept[i] == _runs(local_out)[i] for i in kept)

    again = _campaign(out, str(file), "--workers", "1")
    assert again.returncode == 0, again.stderr
    assert _runs(out) == _runs(local_out)
    assert _verdict(json.loads(again.stdout)) == _verdict(local_summary)


def test_a_replayed_run_is_the_same_run_in_a_flight_file_the_report_draws(
    local: tuple[Path, Path, dict], tmp_path: Path
) -> None:
    _file, out, _summary = local
    flight = tmp_path / "run1.mcap"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "landerd.cli",
            "campaign",
            "replay",
            str(out),
            "1",
            "--mcap",
            str(flight),
            "--json",
        ],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    replayed = json.loads(proc.stdout)
    assert replayed.pop("mcap") == str(flight)
    assert replayed == _runs(out)[1]  # the same run, to the last digit

    from landerd.report.load import load_flight

    loaded = load_flight(flight)
    assert loaded.read.complete
    report = tmp_path / "report"
    proc = subprocess.run(
        [sys.executable, "-m", "landerd.cli", "report", str(flight), "--out", str(report)],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((report / "summary.json").read_text())
    assert summary["ticks"] >= replayed["solves"]
    assert any(report.glob("*.png"))
