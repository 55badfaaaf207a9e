"""``landerd sim-world --autopilot ardupilot``: the world as a real ArduPilot SITL's physics.

The world is served as JSON physics (UDP) to an arducopter SITL, started here from its binary
when one is given; SITL's clock (lockstep) paces the world, and the VICON emitter sends the
world's mocap. Runs until SIGTERM, Ctrl-C, SITL's exit or ``duration`` s of physics time.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from landerd.sim.child import SITL_DEATH_SIGNAL, die_with_parent, stop
from landerd.sim.realtime import sigterm_flag
from landerd.sim.scenario import Scenario


def serve_sitl_world(
    scenario: Scenario,
    vicon: tuple[str, int],
    *,
    seed: int | None,
    params_file: str | None,
    frame: str,
    json_port: int,
    arducopter: str,
    speedup: float,
    duration: float | None,
) -> int:
    """The world as a real ArduPilot SITL's physics; SITL's clock (lockstep) paces it."""
    from landerd.sim.ardupilot_motors import MotorCurve
    from landerd.sim.autopilot_params import ParamTable, load_parm_file
    from landerd.sim.json_physics import JsonPhysics, JsonPhysicsServer
    from landerd.sim.vicon_emitter import ViconEmitter
    from landerd.sim.world import World

    curve = MotorCurve.from_params(ParamTable(load_parm_file(params_file) if params_file else {}))
    emitters: list[ViconEmitter] = []

    def make_world() -> World:  # a SITL restart starts the world over, with a fresh emitter
        world = World(scenario, seed=seed)
        for old in emitters:
            old.close()
        emitters[:] = [ViconEmitter(world, vicon)]
        return world

    physics = JsonPhysics(make_world, frame=frame, curve=curve)
    try:
        server = JsonPhysicsServer(physics, port=json_port)
    except OSError as exc:
        print(f"sim-world: JSON physics port {json_port}: {exc}", file=sys.stderr)
        return 2
    server.on_step.append(lambda: emitters[0].poll())
    sitl = None
    if arducopter:
        cmd = [arducopter, "-w", "--model", "JSON:127.0.0.1", "-I0"]
        cmd += ["--sim-address=127.0.0.1", "--speedup", f"{speedup:g}"]
        if params_file:
            cmd += ["--defaults", str(Path(params_file).resolve())]
        workdir = tempfile.mkdtemp(prefix="landerd-sitl-")
        sitl = subprocess.Popen(
            cmd,
            cwd=workdir,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.STDOUT,
            preexec_fn=functools.partial(die_with_parent, os.getpid(), SITL_DEATH_SIGNAL),
        )
        print(f"sim-world: started {' '.join(cmd)} in {workdir}", flush=True)
    print(
        f"sim-world: scenario {scenario.name}, JSON physics on UDP 127.0.0.1:{server.port} "
        f"(frame {frame}), VICON to {vicon[0]}:{vicon[1]}; MAVLink is SITL's own "
        "(landerd run --mavlink tcp:127.0.0.1:5760)",
        flush=True,
    )
    stopping = sigterm_flag()

    def done() -> bool:
        if stopping() or (sitl is not None and sitl.poll() is not None):
            return True
        return duration is not None and physics.time >= duration

    try:
        server.serve(done)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
        for e in emitters:
            e.close()
        if sitl is not None:
            stop(sitl, 2.0)  # its physics is closed: SIGTERM alone left it waiting
    print(f"sim-world: stopped at physics t={physics.time:.1f}s, counters {physics.counters}")
    return 0
