"""The fault matrix's test bench: the real daemon process against the simulated world.

One :class:`Bench` is: the truth :class:`World`, the ArduCopter stand-in on it behind real
UDP sockets, a VICON emitter publishing the world's mocap to the daemon, a UDP relay on the
MAVLink path (the place where a link is cut), and ``landerd run`` as a child process. The
world, stand-in and emitter run on the wall clock in one thread; the relay in another.

Faults are injected by real mechanisms only: mocap dropouts added to the world's scenario at
a chosen moment (the world's own dropout model: the frames simply lack the object), the relay
dropping every datagram for a while, SIGKILL of the daemon or its solver process, a solver
switch file read by :mod:`landerd.faults.solvers` in the worker, a tiny tmpfs as the log
directory, bytes sent by a third party to the daemon's and the autopilot's sockets.
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from landerd.io.mcap_files import ReadResult, iter_messages
from landerd.sim.daemon_process import DaemonProcess, ready_to_arm
from landerd.sim.realtime import SimWorld

# A static deck 1.2 m east of the drone's start: short flights, every phase.
SCENARIO = {
    "name": "faults",
    "seed": 8,
    "time_limit": 3600.0,
    "drone": {"start": [0.0, 0.0, 0.0], "yaw": 0.0},
    "platform": {
        "deck": {"size": [0.8, 0.8], "height": 0.3},
        "motion": {"type": "static", "start": [1.2, 0.0]},
    },
    "mocap": {"rate": 100, "latency": 0.01, "position_std": 0.001, "attitude_std": 0.005},
}

# What the fault daemons run with besides the defaults (and why).
DAEMON_OVERRIDES: dict[str, Any] = {
    "daemon.rate_hz": 10.0,
    "mavlink.link_timeout": 1.8,  # > the 1 Hz heartbeat period + jitter; a 2 s cut is a loss
    "mavlink.guid_timeout": 0.5,  # = the stand-in's GUID_TIMEOUT (sitl_params.parm)
    "recorder.fsync": False,  # tmp files; the flush interval still closes a chunk each 0.5 s
}

OPERATOR_REACTION = 0.5  # s from "ready to arm" to the operator's first command
SIGNING_KEY = bytes(range(32))  # both ends; a third party does not have it


class Relay:
    """UDP relay daemon <-> stand-in; :meth:`cut` drops everything both ways for a while.

    Records every message the daemon sends (parsed, signature not checked) with its arrival.
    """

    def __init__(self, target_port: int) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.port = self.front.getsockname()[1]
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.target = ("127.0.0.1", target_port)
        self.daemon_addr: tuple[str, int] | None = None
        self.cut_until = 0.0
        self.dropped = 0
        self.sent: list[tuple[float, str, Any]] = []  # (wall, type, msg) daemon -> autopilot
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="relay", daemon=True)

    def start(self) -> Relay:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop = True
        self._thread.join(2)
        self.front.close()
        self.back.close()

    def cut(self, duration: float) -> tuple[float, float]:
        start = time.monotonic()
        self.cut_until = start + duration
        return start, self.cut_until

    def messages(
        self, kind: str, since: float = 0.0, until: float = math.inf
    ) -> list[tuple[float, Any]]:
        return [(t, m) for t, k, m in list(self.sent) if k == kind and since <= t < until]

    def _run(self) -> None:
        while not self._stop:
            ready, _, _ = select.select([self.front, self.back], [], [], 0.05)
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                now = time.monotonic()
                if now < self.cut_until:
                    self.dropped += 1
                    continue
                with contextlib.suppress(OSError):
                    if sock is self.front:
                        self.daemon_addr = addr
                        self.back.sendto(data, self.target)
                        self._record(now, data)
                    elif self.daemon_addr is not None:
                        self.front.sendto(data, self.daemon_addr)

    def _record(self, now: float, data: bytes) -> None:
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception:
            return
        for msg in msgs:
            self.sent.append((now, msg.get_type(), msg))


@dataclass
class Bench:
    """One daemon flying the simulated world; use as a context manager."""

    workdir: Path
    signing: bool = True
    solver_switch: bool = True
    log_dir_bytes: int | None = None  # a tmpfs of this size as the log directory
    overrides: dict[str, Any] = field(default_factory=dict)
    sim: SimWorld | None = None
    relay: Relay | None = None
    daemon: DaemonProcess | None = None
    solver_window: tuple[float, float] = (0.0, 0.0)  # when the solver switch was flipped
    blocked: str = ""  # why this flight cannot get to a phase the rows need (said once)
    _mounted: Path | None = None

    @property
    def switch_file(self) -> Path:
        return self.workdir / "solver.switch"

    def start(self, ready_timeout: float = 120.0) -> Bench:
        self.workdir.mkdir(parents=True, exist_ok=True)
        key = SIGNING_KEY if self.signing else None
        self.sim = SimWorld(SCENARIO, signing_key=key).start()
        self.relay = Relay(self.sim.companion_port).start()
        overrides = {**DAEMON_OVERRIDES, **self.overrides}
        if key is not None:
            key_file = self.workdir / "signing.key"
            key_file.write_text(key.hex())
            key_file.chmod(0o600)  # landerd refuses a key others can read
            overrides["mavlink.signing_key_file"] = str(key_file)
        env = {"LANDERD_FAULT_SOLVER": str(self.switch_file)}
        daemon = DaemonProcess(self.workdir, f"udpout:127.0.0.1:{self.relay.port}", overrides, env)
        if self.solver_switch:  # `landerd run` with the switchable solver (not a run option)
            daemon.entry = [sys.executable, "-m", "landerd.cli.faults_daemon"]
        if self.log_dir_bytes is not None:
            daemon.log_dir.mkdir(parents=True, exist_ok=True)
            subprocess.run(
                [
                    "mount",
                    "-t",
                    "tmpfs",
                    "-o",
                    f"size={self.log_dir_bytes}",
                    "tmpfs",
                    str(daemon.log_dir),
                ],
                check=True,
                capture_output=True,
            )
            self._mounted = daemon.log_dir
        self.daemon = daemon.start()
        status = daemon.wait_status(lambda s: bool(s.get("vicon", {}).get("port")), ready_timeout)
        self.sim.emit_vicon_to(status["vicon"]["port"])
        daemon.wait_status(
            lambda s: bool(s.get("ready")) and bool(s.get("worker", {}).get("ready")), ready_timeout
        )
        # as an operator waits for "ready to arm": the daemon says so once the stand-in's pre-arm
        # checks pass (~23 s after its power-on, as ArduCopter with two IMUs)
        try:
            daemon.wait_status(ready_to_arm, ready_timeout)
            # a person reacts to "ready" a moment later; the mission decides on the telemetry
            # of its last tick, which may be one SYS_STATUS behind the status
            time.sleep(OPERATOR_REACTION)
            daemon.wait_status(ready_to_arm, ready_timeout)
        except TimeoutError:
            blocker = (self.status() or {}).get("arm_blocker")
            raise TimeoutError(f"the daemon never said ready to arm: {blocker}") from None
        return self

    def close(self) -> None:
        if self.daemon is not None:
            with contextlib.suppress(Exception):
                self.daemon.__exit__(None, None, None)
        if self.relay is not None:
            self.relay.close()
        if self.sim is not None:
            self.sim.close()
        if self._mounted is not None:
            subprocess.run(["umount", "-l", str(self._mounted)], capture_output=True)

    def __enter__(self) -> Bench:
        try:
            return self.start()
        except BaseException:
            self.close()
            raise

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ driving

    def status(self) -> dict[str, Any]:
        assert self.daemon is not None
        return self.daemon.request("status")

    def command(self, cmd: str) -> dict[str, Any]:
        assert self.daemon is not None
        return self.daemon.request(cmd)

    def arm(self, timeout: float = 60.0) -> dict[str, Any]:
        """`arm` as an operator gives it: once the daemon says ready to arm (after a landing
        the autopilot re-runs its checks), else the reason it is not."""
        assert self.daemon is not None
        try:
            self.daemon.wait_status(ready_to_arm, timeout)
        except TimeoutError:
            return {"ok": False, "error": (self.status() or {}).get("arm_blocker")}
        return self.command("arm")

    def wait_phase(self, phases: str | tuple[str, ...], timeout: float = 60.0) -> dict[str, Any]:
        want = (phases,) if isinstance(phases, str) else phases
        assert self.daemon is not None
        return self.daemon.wait_status(lambda s: s.get("phase") in want, timeout)

    def to_hold(self, timeout: float = 60.0) -> dict[str, Any]:
        reply = self.command("arm")
        if not reply.get("ok"):
            raise RuntimeError(f"arm refused: {reply}")
        return self.wait_phase("HOLD", timeout)

    def land_until(self, phase: str = "DESCEND", timeout: float = 60.0) -> dict[str, Any]:
        reply = self.command("land")
        if not reply.get("ok"):
            raise RuntimeError(f"land refused: {reply}")
        return self.wait_phase(phase, timeout)

    @property
    def config(self) -> Any:
        """The daemon's configuration as it runs (its config file; flags only set paths)."""
        from landerd.config import load_config

        assert self.daemon is not None
        return load_config(self.daemon.workdir / "config.yaml")

    def stop(self, sig: int = signal.SIGTERM) -> int:
        assert self.daemon is not None
        return self.daemon.stop(sig)

    def flight_log(self) -> Path:
        assert self.daemon is not None
        logs = [p for p in self.daemon.flight_logs() if not p.name.endswith(".recovered.mcap")]
        if not logs:
            raise FileNotFoundError(f"no flight log in {self.daemon.log_dir}")
        return max(logs, key=lambda p: p.stat().st_mtime)


# ---------------------------------------------------------------------- reading the log


@dataclass
class FlightLog:
    """What the fault checks need from one MCAP file."""

    path: Path
    complete: bool
    stopped_by: str
    messages: int
    steps: list[dict[str, Any]]
    events: list[dict[str, Any]]

    def transitions(self) -> list[tuple[float, str, str, str]]:
        """(t, from, to, reason) in order."""
        out = []
        for e in self.events:
            if e.get("kind") == "transition":
                d = e.get("data", {})
                out.append(
                    (
                        float(e.get("t", math.nan)),
                        d.get("from", ""),
                        d.get("to", ""),
                        d.get("reason", ""),
                    )
                )
        return out

    def phases(self) -> list[str]:
        return [to for _, _, to, _ in self.transitions()]


def read_flight_log(path: Path) -> FlightLog:
    result = ReadResult()
    steps: list[dict[str, Any]] = []
    events: list[dict[str, Any]] = []
    for m in iter_messages(path, ("/landerd/step", "/landerd/events"), result):
        if m.topic == "/landerd/step":
            steps.append(m.data)
        else:
            events.append(m.data)
    return FlightLog(path, result.complete, result.stopped_by, result.messages, steps, events)


def log_intact(path: Path, workdir: Path) -> tuple[bool, str]:
    """Readable front to back; if torn, ``landerd log recover`` makes it complete again."""
    log = read_flight_log(path)
    if log.messages == 0 or not log.steps:
        return False, f"{path.name}: no messages ({log.stopped_by})"
    if log.complete:
        return True, f"{path.name}: complete, {log.messages} messages"
    out = workdir / (path.stem + ".recovered.mcap")
    proc = subprocess.run(
        [sys.executable, "-m", "landerd.cli", "log", "recover", str(path), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    if proc.returncode != 0:
        return False, f"recover failed: {proc.stderr.strip()}"
    fixed = read_flight_log(out)
    ok = fixed.complete and fixed.messages >= log.messages > 0
    return ok, f"{path.name}: torn ({log.stopped_by}); recovered {fixed.messages} messages"


def tmpfs_available() -> bool:
    """Whether this process may mount a tmpfs (root, not in a locked-down container)."""
    if os.geteuid() != 0:
        return False
    probe = Path(f"/tmp/landerd-tmpfs-probe-{os.getpid()}")
    probe.mkdir(exist_ok=True)
    try:
        ok = (
            subprocess.run(
                ["mount", "-t", "tmpfs", "-o", "size=4k", "tmpfs", str(probe)], capture_output=True
            ).returncode
            == 0
        )
        if ok:
            subprocess.run(["umount", str(probe)], capture_output=True)
        return ok
    finally:
        with contextlib.suppress(OSError):
            probe.rmdir()


@contextlib.contextmanager
def bench(workdir: Path, **kwargs: Any) -> Iterator[Bench]:
    b = Bench(workdir, **kwargs)
    with b:
        yield b
