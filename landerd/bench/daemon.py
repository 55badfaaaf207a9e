"""The daemon bench (``landerd bench daemon``): the real daemon process against loopback peers.

The peers are the daemon's world without hardware: :class:`AutopilotPeer` plays ArduPilot's
end of the MAVLink link (heartbeat, parameters, command acks, a little telemetry; it records
what the daemon sends) and :class:`ViconSender` emits real-format VICON datagrams. The daemon
is a child process (``landerd run``) started by
:class:`landerd.sim.daemon_process.DaemonProcess`. The daemon tests use
the same three.

Measured: tick-period jitter (the daemon's own monotonic schedule error and, independently,
the spread of SET_ATTITUDE_TARGET arrival periods at the peer), VICON packet to setpoint
latency (arrival of the drone pose a tick used -> that tick's setpoint leaving the daemon,
stamped by the daemon) and the CPU share of the daemon and of its solver process
(``/proc/PID/stat`` ticks over wall time).
"""

from __future__ import annotations

import contextlib
import os
import socket
import tempfile
import threading
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self

import numpy as np

from landerd.io.mavlink_codec import COPTER_MODES
from landerd.io.mavlink_codec import mode_name as copter_mode_name
from landerd.sim.daemon_process import DaemonProcess

DEFAULT_PARAMS = {
    "MOT_THST_HOVER": 0.39,
    "GUID_OPTIONS": 8.0,  # bit 3: thrust as thrust
    "GUID_TIMEOUT": 0.5,
    "ATC_ANGLE_BOOST": 0.0,
    "EK3_SRC1_POSXY": 6.0,
    "EK3_SRC1_POSZ": 6.0,
    "EK3_SRC1_YAW": 6.0,
    "VISO_TYPE": 1.0,
}


@dataclass
class Received:
    """One message the peer received, with its arrival time (monotonic)."""

    t: float
    msg: Any


class _SocketThread:
    """A loopback peer: one socket served by one thread (``_run``) until closed."""

    _sock: socket.socket
    _stop: threading.Event
    _thread: threading.Thread

    def start(self) -> Self:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._sock.close()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()


class AutopilotPeer(_SocketThread):
    """ArduPilot's end of the link over UDP, in a thread; bind first, then point the daemon at
    ``udpout:127.0.0.1:{peer.port}``."""

    def __init__(
        self,
        params: dict[str, float] | None = None,
        *,
        airborne: bool = False,
        mode: str = "STABILIZE",
        attitude_hz: float = 20.0,
        euler: tuple[float, float, float] = (0.0, 0.0, 0.0),
        prearm_ready_after: float | None = None,
    ) -> None:
        """``prearm_ready_after``: s after start until SYS_STATUS reports the pre-arm checks
        healthy (ARM refused with ``prearm_failure`` until then, as ArduPilot's IMU checks do);
        None: no SYS_STATUS at all, like an autopilot that does not report it."""
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        from landerd.io.mavlink_codec import encode_attitude

        self._encode_attitude = encode_attitude

        self.mavlink = mavlink
        self.params: dict[str, float] = {**DEFAULT_PARAMS, **(params or {})}
        self.mode = COPTER_MODES[mode]
        self.airborne = airborne
        self.armed = airborne
        self.attitude_hz = attitude_hz
        self.euler = np.array(euler, float)  # world/FLU attitude reported in ATTITUDE
        self.silent = False  # True: stop sending (a cut link); still receives
        self.received: dict[str, list[Received]] = defaultdict(list)
        self.commands: list[tuple[float, int, tuple[float, ...]]] = []
        self.mode_changes: list[tuple[float, str]] = []
        self.prearm_ready_after = prearm_ready_after
        self.prearm_failure = "Gyros inconsistent"
        self.arm_refusals: list[str] = []  # refuse the next ARMs with these texts, one each
        self._lock = threading.Lock()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", 0))
        self._sock.settimeout(0.02)
        self.port = self._sock.getsockname()[1]
        self._peer: tuple[str, int] | None = None
        self._mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self._mav.robust_parsing = True
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="autopilot-peer", daemon=True)
        self._t0 = time.monotonic()

    # ----------------------------------------------------------------- lifecycle

    # ------------------------------------------------------------------- queries

    def messages(self, kind: str, since: float = 0.0) -> list[Received]:
        with self._lock:
            return [r for r in self.received[kind] if r.t >= since]

    def companion_heartbeats(self, since: float = 0.0) -> list[Received]:
        return [r for r in self.messages("HEARTBEAT", since) if r.msg.get_srcComponent() == 191]

    @property
    def mode_name(self) -> str:
        return copter_mode_name(self.mode)

    def prearm_ok(self, now: float) -> bool:
        after = self.prearm_ready_after
        return after is None or now - self._t0 >= after

    # ------------------------------------------------------------------- the loop

    def _send(self, msg: Any) -> None:
        if self._peer is None or self.silent:
            return
        with contextlib.suppress(OSError):
            self._sock.sendto(msg.pack(self._mav), self._peer)

    def _run(self) -> None:
        m = self.mavlink
        next_hb = next_att = next_ext = next_sys = time.monotonic()
        while not self._stop.is_set():
            try:
                data, addr = self._sock.recvfrom(4096)
                self._peer = addr
                now = time.monotonic()
                for msg in self._mav.parse_buffer(data) or []:
                    self._handle(now, msg)
            except TimeoutError:
                pass
            except OSError:
                return
            now = time.monotonic()
            if now >= next_hb:
                next_hb = now + 1.0
                base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
                    m.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0
                )
                self._send(
                    m.MAVLink_heartbeat_message(
                        m.MAV_TYPE_QUADROTOR,
                        m.MAV_AUTOPILOT_ARDUPILOTMEGA,
                        base,
                        self.mode,
                        m.MAV_STATE_ACTIVE if self.armed else m.MAV_STATE_STANDBY,
                        3,
                    )
                )
            if now >= next_att:
                next_att = now + 1.0 / self.attitude_hz
                ms = int((now - self._t0) * 1000) & 0xFFFFFFFF
                self._send(self._encode_attitude(ms, self.euler, np.zeros(3)))
            if now >= next_ext:
                next_ext = now + 0.5
                landed = (
                    m.MAV_LANDED_STATE_IN_AIR if self.airborne else m.MAV_LANDED_STATE_ON_GROUND
                )
                self._send(m.MAVLink_extended_sys_state_message(m.MAV_VTOL_STATE_MC, landed))
            if now >= next_sys and self.prearm_ready_after is not None:
                next_sys = now + 1.0  # ArduPilot evaluates its pre-arm checks at 1 Hz
                bit = m.MAV_SYS_STATUS_PREARM_CHECK
                health = bit if self.prearm_ok(now) else 0
                self._send(
                    m.MAVLink_sys_status_message(
                        bit, bit, health, 0, 12000, -1, -1, 0, 0, 0, 0, 0, 0
                    )
                )

    def _param_value(self, name: str) -> Any:
        names = sorted(self.params)
        return self.mavlink.MAVLink_param_value_message(
            name.encode(),
            float(self.params[name]),
            self.mavlink.MAV_PARAM_TYPE_REAL32,
            len(names),
            names.index(name),
        )

    def _set_mode(self, now: float, custom: int) -> None:
        self.mode = int(custom)
        self.mode_changes.append((now, self.mode_name))

    def _handle(self, now: float, msg: Any) -> None:
        m = self.mavlink
        kind = msg.get_type()
        with self._lock:
            self.received[kind].append(Received(now, msg))
        if kind == "PARAM_REQUEST_READ":
            name = msg.param_id.rstrip("\0") if isinstance(msg.param_id, str) else ""
            if msg.param_index >= 0:
                names = sorted(self.params)
                name = names[msg.param_index] if msg.param_index < len(names) else ""
            if name in self.params:
                self._send(self._param_value(name))
        elif kind == "PARAM_REQUEST_LIST":
            for name in sorted(self.params):
                self._send(self._param_value(name))
        elif kind == "PARAM_SET":
            name = msg.param_id.rstrip("\0")
            self.params[name] = float(msg.param_value)
            self._send(self._param_value(name))
        elif kind == "SET_MODE":
            self._set_mode(now, msg.custom_mode)
        elif kind == "SET_GPS_GLOBAL_ORIGIN":
            self._send(
                m.MAVLink_gps_global_origin_message(msg.latitude, msg.longitude, msg.altitude, 0)
            )
        elif kind == "COMMAND_LONG":
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6)
            self.commands.append((now, msg.command, params))
            result = m.MAV_RESULT_ACCEPTED
            texts: list[str] = []
            if msg.command == m.MAV_CMD_RUN_PREARM_CHECKS and not self.prearm_ok(now):
                texts = [f"PreArm: {self.prearm_failure}"]
            if msg.command == m.MAV_CMD_COMPONENT_ARM_DISARM:
                if msg.param1 >= 0.5 and not self.armed:
                    if not self.prearm_ok(now):
                        texts = [f"Arm: {self.prearm_failure}"]
                    elif self.arm_refusals:
                        texts = [self.arm_refusals.pop(0)]
                    if texts:
                        result = m.MAV_RESULT_FAILED
                    else:
                        self.armed = True
                elif msg.param1 >= 0.5:
                    pass
                else:
                    self.armed = False
                    self.airborne = False
            elif msg.command == m.MAV_CMD_DO_SET_MODE:
                self._set_mode(now, int(msg.param2))
            for text in texts:  # ArduPilot sends the reasons just before the ack
                self._send(m.MAVLink_statustext_message(m.MAV_SEVERITY_CRITICAL, text.encode()))
            self._send(m.MAVLink_command_ack_message(msg.command, result))


class ViconSender(_SocketThread):
    """Real-format VICON datagrams at ``rate`` Hz from ``poses(t)`` -> [(name, pos, euler)]."""

    def __init__(
        self,
        port: int,
        poses: Callable[[float], list[tuple[str, Any, Any]]],
        rate: float = 100.0,
        host: str = "127.0.0.1",
    ) -> None:
        from landerd.io.vicon import encode_frame

        self._encode = encode_frame
        self.addr = (host, port)
        self.poses = poses
        self.rate = rate
        self.sent = 0
        self.paused = False
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="vicon-sender", daemon=True)

    def _run(self) -> None:
        t0 = time.monotonic()
        k = 0
        while not self._stop.is_set():
            k += 1
            due = t0 + k / self.rate
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            if self.paused:
                continue
            data = self._encode(k, self.poses(time.monotonic() - t0))
            with contextlib.suppress(OSError):
                self._sock.sendto(data, self.addr)
                self.sent += 1


def hovering_poses(
    drone: tuple[float, float, float] = (0.0, 0.0, 1.0),
    platform: tuple[float, float, float] = (2.0, 0.0, 0.3),
    drone_euler: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> Callable[[float], list[tuple[str, Any, Any]]]:
    """A still drone and platform (what the daemon tests need of VICON)."""
    d = np.array(drone, float)
    p = np.array(platform, float)
    e = np.array(drone_euler, float)
    return lambda t: [("drone", d, e), ("platform", p, np.zeros(3))]


@contextlib.contextmanager
def loopback_daemon(
    workdir: Path,
    *,
    params: dict[str, float] | None = None,
    airborne: bool = False,
    overrides: dict[str, Any] | None = None,
    vicon_rate: float = 100.0,
    poses: Callable[[float], list[tuple[str, Any, Any]]] | None = None,
    ready_timeout: float = 90.0,
    drone_euler: tuple[float, float, float] = (0.0, 0.0, 0.0),
    mode: str | None = None,
    env: dict[str, str] | None = None,
    prearm_ready_after: float | None = None,
    entry: list[str] | None = None,
) -> Iterator[tuple[DaemonProcess, AutopilotPeer, ViconSender]]:
    """A daemon with its peers, yielded once it reports ready (linked and receiving poses);
    ``entry``: the command before ``run`` (default ``python -m landerd.cli``)."""
    mode = mode or ("LOITER" if airborne else "STABILIZE")
    peer = AutopilotPeer(
        params, airborne=airborne, mode=mode, euler=drone_euler,
        prearm_ready_after=prearm_ready_after,
    )  # fmt: skip
    with peer as ap:
        url = f"udpout:127.0.0.1:{ap.port}"
        daemon = DaemonProcess(workdir, url, overrides or {}, env or {})
        if entry is not None:
            daemon.entry = entry
        elif os.environ.get("LANDERD_DAEMON_ENTRY"):  # run another entry point (development)
            daemon.entry = os.environ["LANDERD_DAEMON_ENTRY"].split()
        with daemon:
            status = daemon.wait_status(lambda s: bool(s.get("vicon", {}).get("port")), 60.0)
            poses = poses or hovering_poses(drone_euler=drone_euler)
            sender = ViconSender(status["vicon"]["port"], poses, vicon_rate)
            with sender:
                daemon.wait_status(
                    lambda s: bool(s.get("ready")) and bool(s.get("worker", {}).get("ready")),
                    ready_timeout,
                )
                yield daemon, ap, sender


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of one process (from /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _percentile(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def run_bench(
    duration: float, rate: float, vicon_rate: float, foxglove_clients: int | None = None
) -> dict[str, Any]:
    overrides: dict[str, Any] = {"daemon.rate_hz": rate}
    if foxglove_clients is not None:
        overrides.update({"foxglove.enabled": True, "foxglove.port": 0})
    with tempfile.TemporaryDirectory(prefix="landerd-bench-") as tmp, contextlib.ExitStack() as es:
        with loopback_daemon(Path(tmp), overrides=overrides, vicon_rate=vicon_rate) as (
            daemon,
            ap,
            _,
        ):
            reply = daemon.request("arm")
            if not reply.get("ok"):
                raise RuntimeError(f"arm refused: {reply}")
            daemon.wait_status(lambda s: s.get("loop", {}).get("setpoints", 0) > 0, 30.0)
            assert daemon.proc is not None
            watchers = _foxglove_watchers(daemon, foxglove_clients or 0, es)
            before = daemon.request("status")
            worker_pid = before.get("worker", {}).get("pid")
            t0 = time.monotonic()
            cpu0 = cpu_seconds(daemon.proc.pid)
            wcpu0 = cpu_seconds(worker_pid) if worker_pid else 0.0
            time.sleep(duration)
            wall = time.monotonic() - t0
            cpu1 = cpu_seconds(daemon.proc.pid)
            wcpu1 = cpu_seconds(worker_pid) if worker_pid else 0.0
            # The daemon's clock is CLOCK_MONOTONIC too: ask for the measured window only.
            after = daemon.request("status", since=t0)
            targets = [r.t for r in ap.messages("SET_ATTITUDE_TARGET", t0)]
            received = [sum(w.counts.values()) for w in watchers]
        periods = np.diff(targets)
        loop = after.get("loop", {})
        live = after.get("foxglove") or {}
        return {
            "rate_hz": rate,
            "duration_s": round(wall, 2),
            "ticks": loop.get("ticks", 0) - before.get("loop", {}).get("ticks", 0),
            "tick_jitter_p99_ms": _ms(loop.get("jitter_p99")),
            "tick_jitter_max_ms": _ms(loop.get("jitter_max")),
            "setpoint_period_p50_ms": _ms(_percentile(list(periods), 50)),
            "setpoint_period_jitter_p99_ms": _ms(
                _percentile(list(np.abs(periods - 1.0 / rate)), 99)
            ),
            "setpoints_received": len(targets),
            "vicon_to_setpoint_p50_ms": _ms(loop.get("latency_p50")),
            "vicon_to_setpoint_p99_ms": _ms(loop.get("latency_p99")),
            "solve_late": after.get("worker", {}).get("late", 0),
            "daemon_cpu_share": round((cpu1 - cpu0) / wall, 4),
            "worker_cpu_share": round((wcpu1 - wcpu0) / wall, 4),
            "phase": after.get("phase"),
            "foxglove_clients": foxglove_clients,
            "foxglove_messages_received": received,  # per client, whole run
            "foxglove_clients_dropped": live.get("clients_dropped"),
            "foxglove_inbox_dropped": live.get("inbox_dropped"),
            "load_average_1min": round(os.getloadavg()[0], 2),  # other work on this machine
            "cpus": os.cpu_count(),
        }


def _foxglove_watchers(daemon: DaemonProcess, n: int, stack: contextlib.ExitStack) -> list[Any]:
    """N clients subscribed to every channel, each receiving before the measurement starts."""
    if n <= 0:
        return []
    from landerd.io.foxglove_client import FoxgloveWatcher

    url = daemon.request("status")["foxglove"]["url"]
    watchers = [stack.enter_context(FoxgloveWatcher(url, keep=False)) for _ in range(n)]
    for w in watchers:
        if not w.wait_for(lambda w=w: sum(w.counts.values()) > 0, 10.0):
            raise RuntimeError(f"a Foxglove client received nothing: {w.closed}")
    return watchers


def _ms(v: float | None) -> float | None:
    return None if v is None else round(1000.0 * v, 3)
