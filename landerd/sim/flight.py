"""One landing end to end (``landerd sim``), every part a real process on real loopback sockets.

The simulated world with the ArduCopter stand-in and the VICON emitter runs on the wall clock
(in a thread of this process, :class:`landerd.sim.realtime.SimWorld`); ``landerd run`` is a
child process talking MAVLink to the stand-in and receiving the emitter's VICON stream. Once
the daemon and the autopilot are ready, the operator's clock starts: the platform starts on its
path, and ``arm`` then ``land`` go through the control socket at the scenario's
``operator.arm`` / ``operator.land`` times. It waits for the daemon to report LANDED (or a
failure, or the time limit) and returns the timeline, the truth FPE from the world, the closest
approach, solver statistics and the flight file (:mod:`landerd.cli.sim` prints them).

``--autopilot ardupilot`` flies the same world as a real ArduCopter SITL's JSON physics
(``$ARDUPILOT_ARDUCOPTER``): the world is served in-process, SITL is started from the binary
and the daemon talks to SITL's own MAVLink (TCP 5760).

Progress goes to stderr (stdout is the command's, for the result).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

# What the daemon runs with besides its defaults (and why).
DAEMON_OVERRIDES: dict[str, Any] = {
    "mavlink.guid_timeout": 0.5,  # = the stand-in's GUID_TIMEOUT (sitl_params.parm)
    "recorder.fsync": False,  # a demo's temp files; chunks are still flushed every interval
}
TERMINAL_PHASES = ("LANDED",)
FAILED_PHASES = ("FAILSAFE",)
SETTLE = 3.0  # s after touchdown for the daemon to report LANDED


def say(text: str) -> None:
    print(f"sim: {text}", file=sys.stderr, flush=True)


def starts_airborne(scenario: Any) -> bool:
    """The scenario starts the drone in the air (``landerd sim`` flies ground starts only)."""
    from landerd.sim.world import World

    return World(scenario).contact == "air"


@dataclasses.dataclass
class Result:
    landed: bool
    # why it ended (as the bench's RunResult.outcome): landed | missed | collided |
    # arm refused: <text> | failsafe | timed out in <PHASE>
    outcome: str
    fpe_m: float | None  # m, truth: drone to deck centre at the last touchdown (None: not landed)
    min_clearance_m: float | None
    collisions: int
    phases: list[tuple[str, float]]  # (phase, s since the operator's clock started)
    mcap: str
    summary: dict[str, Any]
    world_t: float
    timing: dict[str, Any] = dataclasses.field(default_factory=dict)

    def as_json(self) -> dict[str, Any]:
        return {
            "landed": self.landed,
            "fpe_m": self.fpe_m,
            "min_clearance_m": self.min_clearance_m,
            "collisions": self.collisions,
            "phases": [[name, round(t, 3)] for name, t in self.phases],
            "mcap": self.mcap,
            "outcome": self.outcome,
        }


@dataclasses.dataclass(frozen=True)
class FlightOptions:
    """What ``landerd sim`` asks of one flight (its flags of the same names)."""

    autopilot: str = "builtin"  # builtin: the stand-in; ardupilot: a real arducopter SITL
    config: str | None = None  # daemon config file to start from
    socket: str | None = None  # control socket (default: in the work directory)
    log_dir: str | None = None  # flight logs (default: in the work directory)
    time_limit: float | None = None  # s after the operator's clock starts (None: scenario's)
    ready_timeout: float = 120.0  # s for the daemon to become ready
    foxglove: str | None = None  # [HOST:]PORT: the daemon serves the flight live


class Flight:
    """The children of one landing and the operator that flies it."""

    def __init__(self, options: FlightOptions, scenario: Any, workdir: Path) -> None:
        self.options = options
        self.scenario = scenario
        self.workdir = workdir
        self.sim: Any = None
        self.daemon: Any = None
        self.log_dir = Path(options.log_dir) if options.log_dir else workdir / "logs"

    def close(self) -> None:
        """Every child down: the daemon by SIGTERM first (it leaves the vehicle in LAND and
        closes its flight file; its solver worker goes with it), SIGKILL only if it hangs."""
        if self.daemon is not None and self.daemon.proc is not None:
            if self.daemon.proc.poll() is None:
                say("stopping the daemon (SIGTERM)")
                with contextlib.suppress(Exception):
                    self.daemon.stop(signal.SIGTERM, timeout=20.0)
            with contextlib.suppress(Exception):
                self.daemon.__exit__(None, None, None)  # SIGKILL if it is still there
        if self.sim is not None:
            self.sim.close()

    # ------------------------------------------------------------------ bring-up

    def start(self) -> None:
        from landerd.sim.realtime import SimWorld

        sc = self.scenario
        say(f"scenario {sc.name} (seed {sc.seed}): {sc.description}")
        # the scenario's clock (platform path, dropouts) is held until the operator's starts
        if self.options.autopilot == "ardupilot":
            from landerd.sim.ardupilot_sitl import find_arducopter

            binary = find_arducopter() or ""
            self.sim = ArdupilotWorld(sc, binary, self.workdir)
            url = ArdupilotWorld.MAVLINK_URL
        else:
            self.sim = SimWorld(scenario=_plain(sc))
            self.sim.world.hold_scenario_clock()
            self.sim.start()
            url = f"udpout:127.0.0.1:{self.sim.companion_port}"
            say(f"world + ArduCopter stand-in on udp 127.0.0.1:{self.sim.companion_port}")
        extra = ["--log-dir", str(self.log_dir)]  # overrides DaemonProcess's own
        if self.options.foxglove is not None:
            extra += ["--foxglove", self.options.foxglove]
        self.daemon = _Daemon(
            self.workdir,
            url,
            self._overrides(),
            extra_args=extra,
        )
        if self.options.socket:
            self.daemon.socket_override = Path(self.options.socket)
        self.daemon.start()
        say(f"daemon pid {self.daemon.proc.pid}; waiting for it to be ready")
        timeout = self.options.ready_timeout
        status = self.daemon.wait_status(lambda s: bool(s.get("vicon", {}).get("port")), timeout)
        if status.get("foxglove"):
            say(f"Foxglove live view on {status['foxglove']['url']}")
        self.sim.emit_vicon_to(status["vicon"]["port"])
        say(f"VICON emitter to udp 127.0.0.1:{status['vicon']['port']}")
        try:
            self.daemon.wait_status(
                lambda s: bool(s.get("ready")) and bool(s.get("worker", {}).get("ready")), timeout
            )
        except TimeoutError:
            s = self._status() or {}
            link, vicon = s.get("link", {}), s.get("vicon", {})
            raise TimeoutError(
                f"the daemon was not ready after {timeout:.0f} s: autopilot link "
                f"{'up' if link.get('connected') else 'down'} ({url}), "
                f"{vicon.get('accepted_poses', 0)} VICON poses accepted, solver worker "
                f"{'ready' if s.get('worker', {}).get('ready') else 'not ready'}, refused: "
                f"{s.get('refused')}; its output is in {self.workdir}"
            ) from None
        # as an operator waits for "ready to arm" (~23 s after the autopilot's power-on: its
        # IMU-consistency pre-arm checks), then starts the clock
        end = time.monotonic() + timeout
        last = ""
        while not self._autopilot_ready():
            if time.monotonic() > end:
                raise TimeoutError(f"the autopilot never became ready to arm ({last or '?'})")
            self._check_children()
            blocker = str((self._status() or {}).get("arm_blocker") or "")
            if blocker and blocker != last:
                say(blocker)
                last = blocker
            time.sleep(0.2)
        say("daemon ready, autopilot ready to arm")

    def _autopilot_ready(self) -> bool:
        """The daemon's word (status ``ready_to_arm``); from a daemon that does not say it,
        the EKF's position (and on the stand-in, which shows them, home and pre-arm checks)."""
        status = self._status() or {}
        if "ready_to_arm" in status:
            from landerd.sim.daemon_process import ready_to_arm

            return ready_to_arm(status)
        vehicle = getattr(self.sim, "vehicle", None)
        if vehicle is not None:
            return bool(vehicle.position_ok() and vehicle.home_set and vehicle.prearm_healthy)
        return status.get("link", {}).get("ekf_position") is not None

    def _overrides(self) -> dict[str, Any]:
        overrides = dict(DAEMON_OVERRIDES)
        # the obstacles by the names the VICON emitter gives them (VICON carries no radius)
        obstacles = self.scenario.obstacles
        overrides["vicon.obstacle_names"] = [f"obstacle{i + 1}" for i in range(len(obstacles))]
        overrides["vicon.obstacle_radii"] = [float(o.radius) for o in obstacles]
        if self.options.config:
            import yaml

            data = yaml.safe_load(Path(self.options.config).read_text()) or {}
            for section, values in data.items():
                for key, value in (values or {}).items():
                    overrides[f"{section}.{key}"] = value  # the user's file wins
        return overrides

    def _check_children(self) -> None:
        if self.sim.error is not None:
            raise RuntimeError(f"the simulated world stopped: {self.sim.error_text}")
        if self.daemon.proc.poll() is not None:
            raise RuntimeError(
                f"the daemon exited ({self.daemon.proc.returncode}): {self.daemon.output()}"
            )

    # -------------------------------------------------------------------- flying

    def run(self) -> Result:
        self.start()
        world = self.sim.world
        sc = self.scenario
        t0 = world.t
        self.sim.call(world.start_scenario_clock)
        say(f"operator clock starts at world t={t0:.2f}s")
        limit = self.options.time_limit if self.options.time_limit is not None else sc.time_limit
        arm_sent = land_sent = False
        self.land_retries = 0
        hold_since: float | None = None  # back in HOLD after an abort: the operator asks again
        phases: list[tuple[str, float]] = []
        touchdown_wall: float | None = None
        while True:
            self._check_children()
            t = world.t - t0
            status = self._status()
            phase = status.get("phase", "?") if status else "?"
            if status and (not phases or phases[-1][0] != phase):
                phases.append((phase, t))
                say(f"t={t:6.2f}s phase {phase}")
            if not arm_sent and t >= sc.operator.arm:
                arm_sent = self._command("arm")
            if arm_sent and not land_sent and t >= sc.operator.land:
                land_sent = self._command("land", quiet=True)
            # as the bench's operator: after a go-around, a while in HOLD, then `land` again
            aborted = any(p == "ABORT" for p, _ in phases)
            hold_since = (hold_since if hold_since is not None else t) if phase == "HOLD" else None
            if (
                land_sent
                and aborted
                and hold_since is not None
                and self.land_retries < sc.operator.land_retries
                and t - hold_since >= sc.operator.retry_after
                and self._command("land", quiet=True)
            ):
                self.land_retries += 1
                hold_since = None
            if world.outcome != "flying" and touchdown_wall is None:
                touchdown_wall = time.monotonic()
                say(f"t={t:6.2f}s world: {world.outcome}")
            if phase in TERMINAL_PHASES or phase in FAILED_PHASES:
                break
            if world.outcome == "collided":
                break
            if touchdown_wall is not None and time.monotonic() - touchdown_wall > SETTLE:
                break
            if t > limit:
                say(f"time limit {limit:.0f}s reached: timed out in {phase}")
                break
            time.sleep(0.05)
        self.loop_stats = (status or {}).get("loop", {}) if status else {}
        # why it ended, judged now (stopping the daemon makes ArduPilot land the vehicle)
        from landerd.sim.runner import judge

        final = phases[-1][0] if phases else "?"
        reason = str((status or {}).get("phase_reason", ""))
        # real SITL: the JSON physics always runs, ArduPilot has the motors (its armed flag)
        armed = (status or {}).get("link", {}).get("armed")
        motors_off = None if self.options.autopilot != "ardupilot" else armed is False
        failsafe = any(p == "FAILSAFE" for p, _ in phases)
        outcome = judge(world, final, reason, failsafe, motors_off)
        fpe = world.fpe if outcome == "landed" else None
        self.daemon.stop(signal.SIGTERM)
        return self._result(phases, t0, outcome, fpe)

    def _status(self) -> dict[str, Any] | None:
        from landerd.io.control import ControlError

        try:
            return self.daemon.request("status", timeout=2.0)
        except ControlError:
            return None

    def _command(self, cmd: str, quiet: bool = False) -> bool:
        from landerd.io.control import ControlError

        try:
            reply = self.daemon.request(cmd)  # `arm` is answered after the autopilot's
        except ControlError as exc:
            say(f"{cmd}: {exc}")
            return False
        if reply.get("ok"):
            say(f"{cmd}: {reply.get('message', 'accepted')}")
            return True
        if not quiet:
            say(f"{cmd} refused: {reply.get('error')}")
        return False

    def _result(
        self, phases: list[tuple[str, float]], t0: float, outcome: str, fpe: float | None
    ) -> Result:
        from landerd.report.load import FlightReadError, load_flight
        from landerd.report.summary import summarise

        world = self.sim.world
        logs = sorted(self.log_dir.glob("*.mcap"), key=lambda p: p.stat().st_mtime)
        mcap = str(logs[-1]) if logs else ""
        summary: dict[str, Any] = {}
        if mcap:
            try:
                summary = summarise(load_flight(mcap))
            except FlightReadError as exc:
                say(f"flight file unreadable: {exc}")
        return Result(
            landed=outcome == "landed",
            outcome=outcome,
            fpe_m=fpe,
            min_clearance_m=world.min_clearance,
            collisions=int(world.collided),
            phases=phases,
            mcap=mcap,
            summary=summary,
            world_t=world.t - t0,
            timing={**self.loop_stats, "world_lag_max": self._world_lag()},
        )

    def _world_lag(self) -> float | None:
        """s, how far the world thread fell behind the wall clock at worst (0: kept pace)."""
        samples = list(getattr(self.sim, "samples", []))
        if len(samples) < 2:
            return None
        wall0, t0 = samples[0][0], samples[0][1]
        return max(0.0, max((w - wall0) - (t - t0) for w, t, *_ in samples))


class ArdupilotWorld:
    """The world as a real ArduCopter SITL's JSON physics, with the VICON emitter, in a thread.

    Same face as :class:`landerd.sim.realtime.SimWorld` where ``landerd sim`` needs it
    (``world``, ``call``, ``emit_vicon_to``, ``error``, ``close``); SITL's lockstep paces the
    world. SITL binds 0.0.0.0: ``landerd sim --autopilot ardupilot`` runs itself inside a
    network namespace with only loopback (``landerd.sim.ardupilot_sitl``).
    """

    MAVLINK_URL = "tcp:127.0.0.1:5760"  # SITL's own first serial port

    def __init__(self, scenario: Any, binary: str, workdir: Path) -> None:
        import subprocess
        import threading

        from landerd.sim.ardupilot_motors import MotorCurve
        from landerd.sim.autopilot_params import SITL_PARAMS, ParamTable, load_parm_file
        from landerd.sim.child import SITL_DEATH_SIGNAL, die_with_parent
        from landerd.sim.json_physics import JsonPhysics, JsonPhysicsServer
        from landerd.sim.world import World

        curve = MotorCurve.from_params(ParamTable(load_parm_file(SITL_PARAMS)))

        def held_world() -> Any:  # a SITL restart starts a new one, held again
            world = World(scenario)
            world.hold_scenario_clock()
            return world

        self.physics = JsonPhysics(held_world, frame="x", curve=curve)
        self.server = JsonPhysicsServer(self.physics)
        self.emitter: Any = None
        self.error: BaseException | None = None
        self.error_text = ""
        self._todo: list[Any] = []
        self._lock = threading.Lock()
        self._stop = False
        self.server.on_step.append(self._on_step)
        self._thread = threading.Thread(target=self._run, name="json-physics", daemon=True)
        self._thread.start()
        self._log = (workdir / "sitl.txt").open("wb")
        cmd = [binary, "-w", "--model", "JSON:127.0.0.1", "-I0", "--sim-address=127.0.0.1"]
        cmd += ["--speedup", "1", "--defaults", str(SITL_PARAMS)]
        self.sitl = subprocess.Popen(
            cmd,
            cwd=workdir,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=functools.partial(die_with_parent, os.getpid(), SITL_DEATH_SIGNAL),
        )
        say(f"started {' '.join(cmd)} (pid {self.sitl.pid}, output {workdir / 'sitl.txt'})")

    @property
    def world(self) -> Any:
        return self.physics.world  # a SITL restart starts a new one

    def _run(self) -> None:
        try:
            self.server.serve(lambda: self._stop)
        except BaseException as exc:
            import traceback

            self.error = exc
            self.error_text = "".join(traceback.format_exception(exc))

    def _on_step(self) -> None:
        with self._lock:
            todo, self._todo = self._todo, []
        for fn in todo:
            fn()
        if self.emitter is not None:
            self.emitter.world = self.physics.world
            self.emitter.poll()
        if self.sitl.poll() is not None and self.error is None:
            self.error = RuntimeError(f"arducopter exited ({self.sitl.returncode})")

    def call(self, fn: Any) -> None:
        with self._lock:
            self._todo.append(fn)

    def emit_vicon_to(self, port: int) -> None:
        from landerd.sim.vicon_emitter import ViconEmitter

        self.emitter = ViconEmitter(self.physics.world, ("127.0.0.1", port))

    def close(self) -> None:
        from landerd.sim.child import stop

        stop(self.sitl, 10.0)  # the physics still serves: SITL can leave on SIGTERM
        self._stop = True
        self._thread.join(5)
        self.server.close()
        if self.emitter is not None:
            self.emitter.close()
        self._log.close()


def _daemon_class() -> type:
    from landerd.sim.daemon_process import DaemonProcess

    @dataclasses.dataclass
    class Daemon(DaemonProcess):
        socket_override: Path | None = None

        @property
        def socket(self) -> Path:  # type: ignore[override]
            return self.socket_override or self.workdir / "control.sock"

    return Daemon


def _Daemon(*args: Any, **kwargs: Any) -> Any:  # noqa: N802
    return _daemon_class()(*args, **kwargs)


def _plain(scenario: Any) -> dict[str, Any]:
    """A scenario as the plain data :func:`scenario_from_dict` reads."""

    def conv(v: Any) -> Any:
        if isinstance(v, tuple | list):
            return [conv(x) for x in v]
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        return v

    return conv(dataclasses.asdict(scenario))
