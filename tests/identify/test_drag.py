"""`landerd identify` fits the air drag from a landerd flight file (a real stand-in flight)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from landerd.config import load_config
from landerd.identify.drag import fit_drag
from landerd.sim.scenario import resolve_scenarios
from tests.landerd_cli import run_landerd


def test_identify_fits_the_drag_of_a_landing_on_a_fast_platform(tmp_path: Path) -> None:
    """The stand-in's airframe: linear drag 0.25 1/s and rotor drag 0.01 s/m * T (0.1 1/s at
    hover thrust). The fit reads it off the estimator's disturbance against the speed, through
    a model flown without drag (``vehicle.drag: 0``), so that the flight's own estimate holds
    all of it; it must come out between the linear drag alone and both together."""
    cfg = tmp_path / "nodrag.yaml"
    cfg.write_text("vehicle: {drag: [0.0, 0.0, 0.0]}\n")
    run = run_landerd(
        "sim",
        "--scenario",
        "moving_fast",
        "--config",
        str(cfg),
        "--log-dir",
        str(tmp_path),
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    (flight,) = tmp_path.glob("*.mcap")
    out = tmp_path / "identified.yaml"
    ident = run_landerd("identify", str(flight), "--json", "--out", str(out), timeout=300)
    assert ident.returncode == 0, ident.stderr[-3000:]
    drag = json.loads(ident.stdout)["drag"]
    truth = resolve_scenarios(["moving_fast"])[0].truth
    linear, rotor = truth.drag[0], truth.rotor_drag * 9.81
    assert 0.8 * linear < drag["k"] < 1.1 * (linear + rotor), drag
    assert drag["k_model"] == 0.0
    assert drag["rms"] < 0.7 * drag["rms_zero"], drag  # the speed explains the push
    assert load_config(out).vehicle.drag == pytest.approx((drag["k"], drag["k"], 0.0), abs=1e-4)


def test_a_log_without_the_estimators_disturbance_gives_no_drag(tmp_path: Path) -> None:
    bogus = tmp_path / "x.tlog"
    bogus.write_bytes(b"\xfe\x09" + bytes(40))
    assert fit_drag(bogus) is None
