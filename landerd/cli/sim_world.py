"""``landerd sim-world``: the simulated world, the ArduCopter stand-in and the VICON emitter.

For ``landerd run`` in another terminal (or hardware in the loop on a bench): the world runs on
the wall clock, the stand-in talks MAVLink on the given links, the emitter sends the world's
mocap as the VICON object stream. Ctrl-C stops it.
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from landerd.sim.ardupilot_sitl import find_arducopter

SITL_PARAMS = Path(__file__).resolve().parent / "sitl_params.parm"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="moving_obstacle", help="built-in name or YAML file")
    parser.add_argument("--seed", type=int, default=None, help="default: the scenario's")
    parser.add_argument(
        "--mavlink",
        action="append",
        metavar="URL",
        help="stand-in link: udpout:HOST:PORT | udpin:HOST:PORT | tcpin:HOST:PORT "
        "(repeatable; default udpout:127.0.0.1:14550 and tcpin:127.0.0.1:5760)",
    )
    parser.add_argument("--vicon", default="127.0.0.1:51001", metavar="HOST:PORT")
    parser.add_argument(
        "--params",
        default=str(SITL_PARAMS),
        metavar="FILE",
        help="ArduPilot .parm file the stand-in boots with ('none': a wiped SITL with "
        "copter.parm defaults, so that `landerd configure-autopilot` has work to do)",
    )
    parser.add_argument(
        "--autopilot",
        choices=("builtin", "ardupilot"),
        default="builtin",
        help="builtin: the ArduCopter stand-in; ardupilot: serve the world as JSON physics "
        "(UDP --json-port) to a real arducopter SITL, paced by it",
    )
    parser.add_argument("--json-port", type=int, default=9002, help="JSON physics UDP port")
    parser.add_argument(
        "--frame", choices=("x", "h", "plus"), default="x", help="ArduPilot FRAME_TYPE layout"
    )
    parser.add_argument(
        "--arducopter",
        default=find_arducopter() or "",
        metavar="PATH",
        help="with --autopilot ardupilot: start this SITL binary too (default "
        "$ARDUPILOT_ARDUCOPTER; it binds 0.0.0.0: run inside `unshare -rn` with lo up)",
    )
    parser.add_argument("--speedup", type=float, default=1.0)
    parser.add_argument("--duration", type=float, default=None, help="s of simulated time")


def main(args: argparse.Namespace) -> int:
    from landerd.sim.autopilot import ArduCopterStandIn
    from landerd.sim.autopilot_params import load_parm_file
    from landerd.sim.mavlink_server import VehicleServer
    from landerd.sim.scenario import resolve_scenarios
    from landerd.sim.vicon_emitter import ViconEmitter
    from landerd.sim.world import World

    try:
        scenario = resolve_scenarios([args.scenario])[0]
        params = {} if args.params == "none" else load_parm_file(args.params)
    except (ValueError, OSError) as exc:
        print(f"sim-world: {exc}", file=sys.stderr)
        return 2
    host, _, port = args.vicon.rpartition(":")
    if not host or not port.isdigit():
        print(f"sim-world: --vicon {args.vicon!r}: expected HOST:PORT", file=sys.stderr)
        return 2
    if args.autopilot == "ardupilot":
        return _serve_ardupilot(args, scenario, (host, int(port)))
    world = World(scenario, seed=args.seed)
    vehicle = ArduCopterStandIn(world, params)
    urls = args.mavlink or ["udpout:127.0.0.1:14550", "tcpin:127.0.0.1:5760"]
    try:
        server = VehicleServer(vehicle, urls)
    except (ValueError, OSError) as exc:
        print(f"sim-world: {exc}", file=sys.stderr)
        return 2
    emitter = ViconEmitter(world, (host, int(port)))
    server.on_step.append(emitter.poll)
    names = ", ".join(emitter.obstacle_names) or "none"
    print(
        f"sim-world: scenario {scenario.name} (seed {world.seed}), MAVLink {' '.join(urls)}, "
        f"VICON to {host}:{port} (objects drone, platform; obstacles: {names})",
        flush=True,
    )
    stopping = False

    def _stop(*_a: object) -> None:
        nonlocal stopping
        stopping = True

    signal.signal(signal.SIGTERM, _stop)
    last_report = [time.monotonic()]

    def _report() -> None:
        now = time.monotonic()
        if now - last_report[0] >= 5.0:
            last_report[0] = now
            x = world.truth
            print(
                f"t={world.t:7.1f}s {vehicle.mode:<12} armed={int(vehicle.armed)} "
                f"pos=({x[0]:+.2f}, {x[1]:+.2f}, {x[2]:+.2f}) outcome={world.outcome}",
                flush=True,
            )

    server.on_step.append(_report)
    try:
        server.run_realtime(duration=args.duration, speedup=args.speedup, stop=lambda: stopping)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
        emitter.close()
    print(f"sim-world: stopped at t={world.t:.1f}s, outcome {world.outcome}", flush=True)
    counters = dict(sorted(vehicle.counters.items()))
    print(
        f"sim-world: stand-in counters {counters}, bad MAVLink packets {server.bad_packets}, "
        f"VICON frames sent {emitter.sent} (send errors {emitter.send_errors})",
        flush=True,
    )
    return 0


def _serve_ardupilot(args: argparse.Namespace, scenario, vicon: tuple[str, int]) -> int:
    """The world as a real ArduPilot SITL's physics; SITL's clock (lockstep) paces it."""
    from landerd.sim.ardupilot_motors import MotorCurve
    from landerd.sim.autopilot_params import ParamTable, load_parm_file
    from landerd.sim.json_physics import JsonPhysics, JsonPhysicsServer
    from landerd.sim.vicon_emitter import ViconEmitter
    from landerd.sim.world import World

    params_file = None if args.params == "none" else args.params
    curve = MotorCurve.from_params(ParamTable(load_parm_file(params_file) if params_file else {}))
    emitters: list[ViconEmitter] = []

    def make_world() -> World:  # a SITL restart starts the world over, with a fresh emitter
        world = World(scenario, seed=args.seed)
        for old in emitters:
            old.close()
        emitters[:] = [ViconEmitter(world, vicon)]
        return world

    physics = JsonPhysics(make_world, frame=args.frame, curve=curve)
    try:
        server = JsonPhysicsServer(physics, port=args.json_port)
    except OSError as exc:
        print(f"sim-world: JSON physics port {args.json_port}: {exc}", file=sys.stderr)
        return 2
    server.on_step.append(lambda: emitters[0].poll())
    sitl = None
    if args.arducopter:
        cmd = [args.arducopter, "-w", "--model", "JSON:127.0.0.1", "-I0"]
        cmd += ["--sim-address=127.0.0.1", "--speedup", f"{args.speedup:g}"]
        if params_file:
            cmd += ["--defaults", str(Path(params_file).resolve())]
        workdir = tempfile.mkdtemp(prefix="landerd-sitl-")
        sitl = subprocess.Popen(
            cmd, cwd=workdir, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT
        )
        print(f"sim-world: started {' '.join(cmd)} in {workdir}", flush=True)
    print(
        f"sim-world: scenario {scenario.name}, JSON physics on UDP 127.0.0.1:{server.port} "
        f"(frame {args.frame}), VICON to {vicon[0]}:{vicon[1]}; MAVLink is SITL's own "
        "(landerd run --mavlink tcp:127.0.0.1:5760)",
        flush=True,
    )
    stopping = False

    def _stop(*_a: object) -> None:
        nonlocal stopping
        stopping = True

    signal.signal(signal.SIGTERM, _stop)

    def done() -> bool:
        if stopping or (sitl is not None and sitl.poll() is not None):
            return True
        return args.duration is not None and physics.time >= args.duration

    try:
        server.serve(done)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
        for e in emitters:
            e.close()
        if sitl is not None and sitl.poll() is None:
            sitl.terminate()
            sitl.wait(10)
    print(f"sim-world: stopped at physics t={physics.time:.1f}s, counters {physics.counters}")
    return 0
