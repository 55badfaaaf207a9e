"""The stand-in's MAVLink links over real sockets, paced in simulated or wall-clock time.

Links, like SITL's serial ports:

* ``udpout:HOST:PORT``: send to a ground station that listens there (landerd's default
  ``udpin:127.0.0.1:14550``, MAVSDK's ``udpin://0.0.0.0:14540``); replies come back to our port.
* ``udpin:HOST:PORT``: bind and answer whoever sent last.
* ``tcpin:HOST:PORT``: a TCP server like SITL's 5760 (every accepted client is one link).

Each link has its own MAVLink 2 parser and sequence numbers. :meth:`VehicleServer.advance` runs
simulated time (tests drive it, fast and deterministic); :meth:`VehicleServer.run_realtime`
paces the same steps on the wall clock for live use.
"""

from __future__ import annotations

import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from landerd.sim.autopilot import ArduCopterStandIn


def _codec(signing_key: bytes | None = None) -> Any:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.robust_parsing = True
    if signing_key is not None:
        # As ArduPilot with a key set: sign everything, accept only correctly signed messages
        # (unsigned and wrongly signed ones arrive as BAD_DATA and are counted, not handled).
        mav.signing.secret_key = signing_key
        mav.signing.sign_outgoing = True
        mav.signing.allow_unsigned_callback = None
        mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)  # 10 us since 2015
    return mav


@dataclass
class _Link:
    kind: str  # "udpout" | "udpin" | "tcp"
    sock: socket.socket
    peer: tuple[str, int] | None
    codec: Any = field(default_factory=_codec)
    closed: bool = False


class VehicleServer:
    """Sockets around one :class:`ArduCopterStandIn`."""

    def __init__(
        self, vehicle: ArduCopterStandIn, urls: list[str], signing_key: bytes | None = None
    ) -> None:
        """``signing_key``: MAVLink 2 signing on every link (32 bytes), as the autopilot's."""
        self.vehicle = vehicle
        self.signing_key = signing_key
        self._links: dict[int, _Link] = {}
        self._listeners: list[socket.socket] = []
        self._next_id = 0
        self.bad_packets = 0
        self.pack_errors = 0
        self.bad_signatures = 0  # unsigned or wrongly signed, with signing on
        self.on_step: list[Callable[[], None]] = []  # run after every step (VICON emitter)
        for url in urls:
            self._open(url)

    # ------------------------------------------------------------------------ sockets

    def _open(self, url: str) -> None:
        kind, _, rest = url.partition(":")
        host, _, port_s = rest.rpartition(":")
        if kind not in ("udpout", "udpin", "tcpin") or not host or not port_s.isdigit():
            raise ValueError(
                f"link {url!r}: expected udpout:HOST:PORT, udpin:HOST:PORT or tcpin:HOST:PORT"
            )
        port = int(port_s)
        if kind == "tcpin":
            lsock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            lsock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            lsock.bind((host, port))
            lsock.listen(4)
            lsock.setblocking(False)
            self._listeners.append(lsock)
            return
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setblocking(False)
        if kind == "udpin":
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((host, port))
            self._add(_Link("udpin", sock, None))
        else:
            sock.bind(("127.0.0.1" if host.startswith("127.") else "0.0.0.0", 0))
            self._add(_Link("udpout", sock, (host, port)))

    def _add(self, link: _Link) -> int:
        if self.signing_key is not None:
            link.codec = _codec(self.signing_key)
        self._next_id += 1
        self._links[self._next_id] = link
        return self._next_id

    @property
    def tcp_ports(self) -> list[int]:
        return [s.getsockname()[1] for s in self._listeners]

    @property
    def udp_ports(self) -> list[int]:
        return [lk.sock.getsockname()[1] for lk in self._links.values() if lk.kind != "tcp"]

    def close(self) -> None:
        for link in self._links.values():
            link.sock.close()
        for lsock in self._listeners:
            lsock.close()
        self._links.clear()
        self._listeners.clear()

    def poll(self) -> None:
        """Accept, read and hand every complete message to the vehicle (non-blocking)."""
        for lsock in self._listeners:
            try:
                conn, _ = lsock.accept()
            except (BlockingIOError, InterruptedError):
                continue
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._add(_Link("tcp", conn, None))
        for link_id, link in list(self._links.items()):
            for _ in range(1000):  # bounded: one busy peer cannot starve the loop
                try:
                    if link.kind == "tcp":
                        data = link.sock.recv(65536)
                        if not data:
                            link.closed = True
                            break
                    else:
                        data, addr = link.sock.recvfrom(65536)
                        if link.kind == "udpin":
                            link.peer = addr
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:  # ICMP port unreachable on UDP, reset on TCP
                    if link.kind == "tcp":
                        link.closed = True
                    break
                self._parse(link_id, link, data)
            if link.closed:
                link.sock.close()
                del self._links[link_id]

    def _parse(self, link_id: int, link: _Link, data: bytes) -> None:
        try:
            msgs = link.codec.parse_buffer(data) or []
        except mavlink.MAVError:
            self.bad_packets += 1
            return
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                self.bad_packets += 1
                if "signature" in str(getattr(msg, "reason", "")):
                    self.bad_signatures += 1
                continue
            self.vehicle.handle(msg, link_id)

    def flush(self) -> None:
        """Send what the vehicle produced."""
        for target, msg in self.vehicle.drain():
            for link_id, link in list(self._links.items()):
                if target is not None and target != link_id:
                    continue
                if link.kind != "tcp" and link.peer is None:
                    continue
                try:
                    buf = msg.pack(link.codec)
                except Exception:  # a message the encoder refuses is dropped, never fatal
                    self.pack_errors += 1
                    continue
                try:
                    if link.kind == "tcp":
                        link.sock.sendall(buf)
                    else:
                        link.sock.sendto(buf, link.peer)
                except (BlockingIOError, InterruptedError):
                    continue  # a full buffer drops telemetry, as a radio link would
                except OSError:
                    if link.kind == "tcp":
                        link.sock.close()
                        self._links.pop(link_id, None)

    # ------------------------------------------------------------------------ pacing

    def advance(self, duration: float, chunk: float = 0.01) -> None:
        """Run ``duration`` s of simulated time, servicing the sockets every ``chunk`` s."""
        end = self.vehicle.world.t + duration
        while self.vehicle.world.t < end - 1e-9:
            self.poll()
            self.vehicle.step(min(chunk, end - self.vehicle.world.t))
            for hook in self.on_step:
                hook()
            self.flush()
        self.poll()
        self.flush()

    def run_realtime(
        self,
        duration: float | None = None,
        speedup: float = 1.0,
        stop: Callable[[], bool] | None = None,
        chunk: float = 0.005,
    ) -> None:
        """Run on the wall clock (``speedup`` x real time) until ``duration`` or ``stop()``."""
        start_wall = time.monotonic()
        start_sim = self.vehicle.world.t
        while True:
            if stop is not None and stop():
                return
            if duration is not None and self.vehicle.world.t - start_sim >= duration:
                return
            self.poll()
            ahead = (self.vehicle.world.t - start_sim) / speedup - (time.monotonic() - start_wall)
            if ahead > 0:  # wait for the wall clock, waking early for incoming packets
                fds = [lk.sock for lk in self._links.values()] + self._listeners
                select.select(fds, [], [], ahead)
                continue
            self.vehicle.step(chunk)
            for hook in self.on_step:
                hook()
            self.flush()
