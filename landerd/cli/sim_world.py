"""``landerd sim-world``: the simulated world, the ArduCopter stand-in and the VICON emitter.

For ``landerd run`` in another terminal (or hardware in the loop on a bench): the world runs on
the wall clock, the stand-in talks MAVLink on the given links, the emitter sends the world's
mocap as the VICON object stream. Ctrl-C stops it.
"""

from __future__ import annotations

import argparse
import sys
import time

from landerd.sim.ardupilot_sitl import find_arducopter
from landerd.sim.autopilot_params import SITL_PARAMS
from landerd.sim.realtime import sigterm_flag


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
        from landerd.sim.sitl_world import serve_sitl_world

        return serve_sitl_world(
            scenario,
            (host, int(port)),
            seed=args.seed,
            params_file=None if args.params == "none" else args.params,
            frame=args.frame,
            json_port=args.json_port,
            arducopter=args.arducopter,
            speedup=args.speedup,
            duration=args.duration,
        )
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
    stopping = sigterm_flag()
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
        server.run_realtime(duration=args.duration, speedup=args.speedup, stop=stopping)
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
