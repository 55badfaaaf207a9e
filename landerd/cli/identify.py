"""``landerd identify LOG [--out FILE]``: the loop model's constants from a flight log.

``landerd identify --fly [--then hold|land] [--out FILE]`` flies the log first: through the
running daemon (``--socket`` / ``--config``), or with ``--sim [SCENARIO]`` through a daemon it
starts on a simulated world as ``landerd sim`` does (``--autopilot ardupilot``: a real
ArduCopter SITL, in a loopback-only namespace): arm, HOLD, ``identify`` (the daemon's IDENTIFY
phase: rate and thrust doublets around the hold point, :mod:`landerd.identify.fly`), then land
or stay in HOLD; the flight file is then fitted as any log.

Reads a landerd MCAP flight file, an ArduPilot tlog or a DataFlash .BIN
(:mod:`landerd.identify.series`), fits the rate response per axis and the thrust curve
(:mod:`landerd.identify.fit`), prints each fit with its residuals, and writes the ``vehicle`` /
``controller`` values as YAML that ``landerd check-config`` accepts (``--out``; a value that
could not be fitted is left out, so the file's loader keeps its default). ``--json`` prints one
object ``{"source", "axes": {axis: {tau_s, accel_max, accel_fitted, rms, rms_zero, windows,
samples}}, "thrust": {hover_throttle, exponent, hover_linear, rms, rms_linear, samples}}``
(an entry null when the log could not support it).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "log", type=Path, nargs="?", help="MCAP flight file, ArduPilot tlog or .BIN (not --fly)"
    )
    parser.add_argument("--fly", action="store_true", help="fly the steps through the daemon")
    parser.add_argument(
        "--then",
        choices=("hold", "land"),
        default="land",
        help="--fly: after the steps, land on the platform or stay in HOLD (default land)",
    )
    parser.add_argument("--socket", metavar="PATH", help="--fly: the running daemon's socket")
    parser.add_argument(
        "--sim",
        nargs="?",
        const="static",
        metavar="SCENARIO",
        help="--fly: start a simulated world and a daemon (built-in name or YAML; bare: static)",
    )
    parser.add_argument(
        "--autopilot",
        choices=("builtin", "ardupilot"),
        default="builtin",
        help="--sim: the ArduCopter stand-in, or a real arducopter SITL ($ARDUPILOT_ARDUCOPTER)",
    )
    parser.add_argument("--log-dir", metavar="DIR", help="--sim: flight logs (default: temp)")
    parser.add_argument(
        "--truth",
        metavar="SCENARIO",
        help="no log: the stand-in's own loop constants on SCENARIO (landerd/sim/loop_truth.py), "
        "printed and written as config values with --out",
    )
    parser.add_argument("--out", type=Path, default=None, help="write the config values here")
    parser.add_argument("--config", type=Path, default=None, help="defaults for unfitted values")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def main(args: argparse.Namespace) -> int:
    if args.truth is not None:
        return _print_truth(args)
    if args.fly == (args.log is not None):
        print("error: give a LOG, or --fly (which flies one)", file=sys.stderr)
        return 2
    if args.sim is not None and not args.fly:
        print("error: --sim needs --fly", file=sys.stderr)
        return 2
    if args.fly:
        log = _fly(args)
        if log is None:
            return 1
        args.log = log
    return _identify(args)


def _fly(args: argparse.Namespace) -> Path | None:
    """Fly the steps (a running daemon, or one started on a simulated world); the log."""
    from landerd.identify.fly import FlyError, fly_identification
    from landerd.io.control import ControlError

    def say(text: str) -> None:
        print(f"identify: {text}", file=sys.stderr, flush=True)

    try:
        if args.sim is None:
            from landerd.cli.ctl import socket_path
            from landerd.io.control import request

            path = socket_path(args)
            outcome = fly_identification(lambda c, t: request(path, c, timeout=t), args.then, say)
        else:
            outcome = _fly_sim(args, say)
    except (FlyError, ControlError, TimeoutError, RuntimeError, OSError, ValueError) as exc:
        print(f"error: identify --fly: {exc}", file=sys.stderr)
        return None
    if not outcome.completed:
        print(f"error: the steps were stopped: {outcome.reason}", file=sys.stderr)
        return None
    say(f"steps done, now {outcome.final_phase}; flight file {outcome.mcap}")
    if outcome.landing:
        print(f"warning: --then land: {outcome.landing}; fitting the steps", file=sys.stderr)
    if args.sim is None:
        time.sleep(2.0)  # the recorder's open file: its newest chunk is written each second
    return Path(outcome.mcap)


def _fly_sim(args: argparse.Namespace, say: Callable[[str], None]) -> Any:
    """World + stand-in (or SITL) + VICON + daemon as ``landerd sim`` starts them; the steps."""
    import tempfile

    from landerd.identify.fly import fly_identification
    from landerd.sim.flight import Flight, FlightOptions
    from landerd.sim.scenario import resolve_scenarios

    scenario = resolve_scenarios([args.sim])[0]
    if args.autopilot == "ardupilot":
        from landerd.sim.ardupilot_sitl import enter_sitl_namespace

        problem = enter_sitl_namespace("landerd identify --fly --autopilot ardupilot")
        if problem:
            raise RuntimeError(problem)
    workdir = Path(tempfile.mkdtemp(prefix="landerd-identify-"))
    options = FlightOptions(
        autopilot=args.autopilot,
        config=str(args.config) if args.config else None,
        log_dir=args.log_dir,
        ready_timeout=180.0,
    )
    flight = Flight(options, scenario, workdir)
    try:
        flight.start()
        flight.sim.call(flight.sim.world.start_scenario_clock)
        outcome = fly_identification(
            lambda c, t: flight.daemon.request(c, timeout=t), args.then, say
        )
    finally:
        flight.close()  # the daemon's SIGTERM closes the flight file
    say(f"daemon config and output in {workdir}")
    return outcome


def _identify(args: argparse.Namespace) -> int:
    from landerd.config import Config, ConfigError, config_from_dict, load_config
    from landerd.identify.drag import fit_drag
    from landerd.identify.fit import AXES, fit_rate_axis, fit_thrust
    from landerd.identify.series import load_series

    try:
        base = load_config(args.config) if args.config else Config()
        series = load_series(args.log)
    except (OSError, ValueError, ConfigError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    accel = base.controller.loop.rate_accel_max
    axes = [fit_rate_axis(series, i, accel[i]) for i in range(3)]
    thrust = fit_thrust(series)
    drag = fit_drag(args.log)
    out: dict[str, Any] = {"source": series.source, "axes": {}, "thrust": None, "drag": None}
    for name, fit in zip(AXES, axes, strict=True):
        out["axes"][name] = (
            None
            if fit is None
            else {
                "tau_s": round(fit.tau, 4),
                "accel_max": round(fit.accel_max, 3),
                "accel_fitted": fit.accel_fitted,
                "rms": round(fit.rms, 4),
                "rms_zero": round(fit.rms_zero, 4),
                "windows": fit.windows,
                "samples": fit.samples,
            }
        )
    if thrust is not None:
        out["thrust"] = {
            "hover_throttle": round(thrust.hover_throttle, 4),
            "exponent": round(thrust.exponent, 3),
            "hover_linear": round(thrust.hover_linear, 4),
            "rms": round(thrust.rms, 3),
            "rms_linear": round(thrust.rms_linear, 3),
            "samples": thrust.samples,
        }
    if drag is not None:
        out["drag"] = {
            "k": round(drag.k, 4),
            "k_model": drag.k_model,
            "wind": [round(w, 4) for w in drag.wind],
            "rms": round(drag.rms, 4),
            "rms_zero": round(drag.rms_zero, 4),
            "speed_std": round(drag.speed_std, 3),
            "samples": drag.samples,
        }
    truth = _truth(args, base, series)
    if truth:
        out["truth"] = {
            f.axis: {"tau_s": round(f.tau, 4), "accel_max": round(f.accel_max, 3)} for f in truth
        }
    values = _config_values(base, axes, thrust, drag)
    if args.out is not None:
        try:
            config_from_dict(values, file=args.out)  # what check-config will say, before writing
        except ConfigError as exc:
            print(f"error: identified values rejected: {exc}", file=sys.stderr)
            return 1
        header = f"# landerd identify {args.log.name}: {series.source}\n"
        args.out.write_text(header + yaml.safe_dump(values, sort_keys=False))
    if args.json:
        print(json.dumps(out))
        return 0 if any(a is not None for a in axes) else 1
    print(f"identify: {series.source}")
    print(
        f"{'axis':6} {'tau s':>7} {'accel rad/s2':>13} {'rms':>7} {'rms0':>7} {'win':>4} {'n':>5}"
    )
    for name, fit in zip(AXES, axes, strict=True):
        if fit is None:
            print(f"{name:6} {'-':>7}  (no window with commanded rate changes)")
            continue
        note = "fitted" if fit.accel_fitted else "not excited: log/config value"
        print(
            f"{name:6} {fit.tau:7.4f} {fit.accel_max:13.2f} {fit.rms:7.4f} {fit.rms_zero:7.4f} "
            f"{fit.windows:4d} {fit.samples:5d}  {note}"
        )
    print("rms: rad/s residual of the model's rate prediction; rms0: of 'the rate stays put'")
    if thrust is None:
        print("thrust: no airborne samples to fit")
    else:
        print(
            f"thrust: hover throttle {thrust.hover_throttle:.4f} (linear fit "
            f"{thrust.hover_linear:.4f}), exponent {thrust.exponent:.3f}, rms "
            f"{thrust.rms:.3f} m/s^2 (linear {thrust.rms_linear:.3f}), {thrust.samples} samples"
        )
    if drag is None:
        print(
            "drag: not identified (needs a landerd flight file whose horizontal speed varies "
            "by 0.3 m/s or more: a landing on a moving platform)"
        )
    else:
        print(
            f"drag: {drag.k:.4f} 1/s horizontal (the flight's model had {drag.k_model:.4f}), "
            f"rms {drag.rms:.3f} m/s^2 (without drag {drag.rms_zero:.3f}), speed spread "
            f"{drag.speed_std:.2f} m/s, {drag.samples} samples"
        )
    for t in truth:
        fit = axes[AXES.index(t.axis)]
        if fit is not None:
            print(
                f"stand-in truth (this flight's commands replayed) {t.axis:5}: tau {t.tau:.4f} s (fit {_pct(fit.tau, t.tau)}), "
                f"accel {t.accel_max:.2f} rad/s^2 (fit {_pct(fit.accel_max, t.accel_max)})"
            )
    if args.out is not None:
        print(f"wrote {args.out}")
    return 0 if any(a is not None for a in axes) else 1


def _print_truth(args: argparse.Namespace) -> int:
    from landerd.config import Config, ConfigError, load_config
    from landerd.sim.loop_truth import standin_truth
    from landerd.sim.scenario import resolve_scenarios

    try:
        base = load_config(args.config) if args.config else Config()
        scenario = resolve_scenarios([args.truth])[0]
    except (OSError, ValueError, ConfigError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    fits = standin_truth(scenario, base)
    print(f"stand-in truth on {scenario.name}: the loop model fitted to its noise-free rates")
    for f in fits:
        note = "fitted" if f.accel_fitted else "not excited: ATC_ACCEL_*_MAX"
        print(
            f"{f.axis:6} tau {f.tau:.4f} s  accel {f.accel_max:6.2f} rad/s^2  rms {f.rms:.4f} "
            f"(rms0 {f.rms_zero:.4f})  {note}"
        )
    if args.out is not None:
        values = _config_values(base, fits, None, None)
        header = f"# landerd identify --truth {args.truth}: the stand-in's own loop constants\n"
        args.out.write_text(header + yaml.safe_dump(values, sort_keys=False))
        print(f"wrote {args.out}")
    return 0


def _truth(args: argparse.Namespace, base: Any, series: Any) -> list:
    """The stand-in's own constants for the inputs just flown (``--fly --sim``, builtin): the
    flight's commands replayed on its noise-free truth (landerd/sim/loop_truth.py)."""
    if not getattr(args, "fly", False) or args.sim is None or args.autopilot != "builtin":
        return []
    from landerd.sim.loop_truth import standin_replay_truth
    from landerd.sim.scenario import resolve_scenarios

    return standin_replay_truth(resolve_scenarios([args.sim])[0], series, base)


def _pct(value: float, truth: float) -> str:
    return f"{100.0 * (value - truth) / truth:+.1f} %"


def _config_values(base: Any, axes: list, thrust: Any, drag: Any) -> dict[str, Any]:
    """The identified values as a config file's data (unfitted axes keep the base values)."""
    loop = base.controller.loop
    tau = [a.tau if a is not None else loop.rate_tau[i] for i, a in enumerate(axes)]
    acc = [a.accel_max if a is not None else loop.rate_accel_max[i] for i, a in enumerate(axes)]
    values: dict[str, Any] = {}
    if thrust is not None:
        values["vehicle"] = {"hover_throttle": round(thrust.hover_linear, 4)}
    if drag is not None:
        k = round(max(drag.k, 0.0), 4)  # a negative fit is noise: no drag
        values.setdefault("vehicle", {})["drag"] = [k, k, float(base.vehicle.drag[2])]
    values["controller"] = {
        "model": "loop",
        "loop": {
            "rate_tau": [round(float(v), 4) for v in tau],
            "rate_accel_max": [round(float(v), 3) for v in acc],
        },
    }
    return values
