"""Byte transports for the MAVLink link: UDP in/out, TCP client, serial port; never blocking.

pymavlink's own ``mavfile`` classes block in places (TCP connect and reconnect sleep, serial
needs pyserial) and cannot tell a TCP EOF from "no data yet", so the link keeps pymavlink for
packing, parsing and signing and moves the bytes itself: every transport is a non-blocking file
descriptor registered with the event loop (``loop.add_reader``), and writes that do not fit the
kernel buffer wait in a bounded out-buffer (``loop.add_writer``).

URLs (as ``landerd run --mavlink`` takes them):

    udpin:HOST:PORT     bind HOST:PORT, answer whoever sent last (ArduPilot ``--out``/a router)
    udp:HOST:PORT       the same (pymavlink's legacy spelling)
    udpout:HOST:PORT    send to HOST:PORT from an ephemeral port and read the replies there
    tcp:HOST:PORT       connect (SITL serves 5760); reconnects every ``reconnect_s`` after a loss
    serial:DEVICE:BAUD  a serial port in raw mode, e.g. ``serial:/dev/ttyS0:921600``;
                        ``serial:DEVICE`` uses 115200 baud
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import os
import socket
import termios
import tty
from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

OnBytes = Callable[[bytes], None]

_MAX_READS_PER_WAKEUP = 256  # bound the work one readable event may do, so the loop stays fair
_MAX_OUT_BUFFER = 64 * 1024  # bytes waiting for a slow stream before new data is dropped


class TransportError(ValueError):
    """A URL that cannot be parsed or a device that cannot be opened."""


@dataclass(frozen=True, slots=True)
class Endpoint:
    kind: str  # "udpin" | "udpout" | "tcp" | "serial"
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 115200


def parse_url(url: str) -> Endpoint:
    """``udpin:127.0.0.1:14550`` -> Endpoint; raises TransportError naming what is wrong."""
    scheme, sep, rest = url.partition(":")
    if not sep or not rest:
        raise TransportError(f"MAVLink URL {url!r}: expected SCHEME:..., e.g. udpin:0.0.0.0:14550")
    if scheme in ("udpin", "udp", "udpout", "tcp"):
        host, sep, port_s = rest.rpartition(":")
        if not sep or not host:
            raise TransportError(f"MAVLink URL {url!r}: expected {scheme}:HOST:PORT")
        try:
            port = int(port_s)
        except ValueError:
            raise TransportError(f"MAVLink URL {url!r}: port {port_s!r} is not a number") from None
        # Port 0 (any free port) makes sense only for a bound socket (tests, tools).
        if not (0 if scheme in ("udpin", "udp") else 1) <= port < 65536:
            raise TransportError(f"MAVLink URL {url!r}: port {port} out of range")
        return Endpoint("udpin" if scheme == "udp" else scheme, host=host, port=port)
    if scheme == "serial":
        device, sep, baud_s = rest.rpartition(":")
        if not sep:
            device, baud_s = rest, "115200"
        try:
            baud = int(baud_s)
        except ValueError:
            raise TransportError(f"MAVLink URL {url!r}: baud {baud_s!r} is not a number") from None
        if not hasattr(termios, f"B{baud}"):
            raise TransportError(f"MAVLink URL {url!r}: baud {baud} is not a standard rate")
        return Endpoint("serial", device=device, baud=baud)
    raise TransportError(
        f"MAVLink URL {url!r}: unknown scheme {scheme!r} (udpin, udpout, tcp, serial)"
    )


class Transport(ABC):
    """Common part: an fd on the loop, a counter dict, a connected flag.

    ``counters`` keys: ``rx_bytes``, ``tx_bytes``, ``tx_dropped`` (no peer / buffer full / error),
    ``rx_errors``, ``reconnects``.
    """

    def __init__(self, endpoint: Endpoint) -> None:
        self.endpoint = endpoint
        self.counters: Counter[str] = Counter()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._on_bytes: OnBytes | None = None
        self._closed = False

    @property
    def connected(self) -> bool:
        return not self._closed

    async def start(self, on_bytes: OnBytes) -> None:
        self._loop = asyncio.get_running_loop()
        self._on_bytes = on_bytes
        await self._open()

    @abstractmethod
    async def _open(self) -> None:
        """Open the endpoint and start delivering bytes to ``self._on_bytes``."""

    @abstractmethod
    def send(self, data: bytes) -> bool:
        """Queue ``data``; False when it cannot go out now (counted by the link)."""

    def close(self) -> None:
        self._closed = True

    def _deliver(self, data: bytes) -> None:
        self.counters["rx_bytes"] += len(data)
        if self._on_bytes is not None:
            self._on_bytes(data)


class UdpTransport(Transport):
    """udpin (bound, replies to the newest sender) or udpout (sends to a fixed address)."""

    def __init__(self, endpoint: Endpoint) -> None:
        super().__init__(endpoint)
        self._sock: socket.socket | None = None
        self.peer: tuple[str, int] | None = None
        self.last_source: tuple[str, int] | None = None
        self.local_address: tuple[str, int] | None = None
        self._pinned = False

    def pin_peer(self) -> None:
        """udpin: answer only the sender of the datagram being delivered (the autopilot), so
        that another sender on our port (a GCS, a stray script) cannot divert our commands."""
        if self.endpoint.kind == "udpin" and self.last_source is not None:
            self.peer = self.last_source
            self._pinned = True

    async def _open(self) -> None:
        ep = self.endpoint
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setblocking(False)
        try:
            if ep.kind == "udpin":
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                sock.bind((ep.host, ep.port))
            else:
                self.peer = (socket.gethostbyname(ep.host), ep.port)
                sock.bind(("0.0.0.0", 0))
        except OSError as exc:
            sock.close()
            raise TransportError(f"cannot open {ep.kind}:{ep.host}:{ep.port}: {exc}") from None
        self._sock = sock
        self.local_address = sock.getsockname()
        assert self._loop is not None
        self._loop.add_reader(sock.fileno(), self._readable)

    def _readable(self) -> None:
        sock = self._sock
        if sock is None:
            return
        for _ in range(_MAX_READS_PER_WAKEUP):
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP port unreachable on udpout while nobody listens
                self.counters["rx_errors"] += 1
                return
            self.last_source = addr
            if self.endpoint.kind == "udpin" and not self._pinned:
                self.peer = addr
            self._deliver(data)

    def send(self, data: bytes) -> bool:
        if self._sock is None or self.peer is None:
            self.counters["tx_dropped"] += 1
            return False
        try:
            self._sock.sendto(data, self.peer)
        except OSError:
            self.counters["tx_dropped"] += 1
            return False
        self.counters["tx_bytes"] += len(data)
        return True

    def close(self) -> None:
        super().close()
        if self._sock is not None:
            if self._loop is not None:
                with contextlib.suppress(Exception):
                    self._loop.remove_reader(self._sock.fileno())
            self._sock.close()
            self._sock = None


class _StreamTransport(Transport):
    """An fd-backed byte stream (TCP, serial) with a bounded out-buffer."""

    def __init__(self, endpoint: Endpoint) -> None:
        super().__init__(endpoint)
        self._fd: int | None = None
        self._out = bytearray()
        self._writer_on = False

    @property
    def connected(self) -> bool:
        return self._fd is not None and not self._closed

    def _attach(self, fd: int) -> None:
        self._fd = fd
        assert self._loop is not None
        self._loop.add_reader(fd, self._readable)

    def _detach(self) -> None:
        fd, self._fd = self._fd, None
        self._out.clear()
        if fd is None:
            return
        if self._loop is not None:
            with contextlib.suppress(Exception):
                self._loop.remove_reader(fd)
            if self._writer_on:
                with contextlib.suppress(Exception):
                    self._loop.remove_writer(fd)
        self._writer_on = False
        self._close_fd(fd)

    def _close_fd(self, fd: int) -> None:
        with contextlib.suppress(OSError):
            os.close(fd)

    def _read_some(self, fd: int) -> bytes:
        return os.read(fd, 65536)

    def _write_some(self, fd: int, data: bytes | bytearray) -> int:
        return os.write(fd, data)

    def _readable(self) -> None:
        for _ in range(_MAX_READS_PER_WAKEUP):
            fd = self._fd
            if fd is None:
                return
            try:
                data = self._read_some(fd)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.counters["rx_errors"] += 1
                self._lost()
                return
            if not data:
                self._lost()
                return
            self._deliver(data)

    def _lost(self) -> None:
        """The stream ended (EOF or error)."""
        self._detach()

    def send(self, data: bytes) -> bool:
        fd = self._fd
        if fd is None:
            self.counters["tx_dropped"] += 1
            return False
        if self._out:
            if len(self._out) + len(data) > _MAX_OUT_BUFFER:
                self.counters["tx_dropped"] += 1
                return False
            self._out += data
            return True
        try:
            n = self._write_some(fd, data)
        except (BlockingIOError, InterruptedError):
            n = 0
        except OSError:
            self.counters["tx_dropped"] += 1
            self._lost()
            return False
        self.counters["tx_bytes"] += n
        if n < len(data):
            self._out += data[n:]
            if not self._writer_on and self._loop is not None:
                self._loop.add_writer(fd, self._writable)
                self._writer_on = True
        return True

    def _writable(self) -> None:
        fd = self._fd
        if fd is None:
            return
        try:
            n = self._write_some(fd, self._out)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self._lost()
            return
        self.counters["tx_bytes"] += n
        del self._out[:n]
        if not self._out and self._loop is not None:
            self._loop.remove_writer(fd)
            self._writer_on = False

    def close(self) -> None:
        super().close()
        self._detach()


class TcpTransport(_StreamTransport):
    """TCP client; connects in the background and reconnects after a loss."""

    def __init__(self, endpoint: Endpoint, reconnect_s: float = 1.0) -> None:
        super().__init__(endpoint)
        self.reconnect_s = reconnect_s
        self._sock: socket.socket | None = None
        self._task: asyncio.Task | None = None

    async def _open(self) -> None:
        # First attempt inline so that a reachable peer is linked when start() returns.
        if not await self._connect_once():
            self._schedule_reconnect()

    async def _connect_once(self) -> bool:
        ep = self.endpoint
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setblocking(False)
        try:
            assert self._loop is not None
            await asyncio.wait_for(self._loop.sock_connect(sock, (ep.host, ep.port)), 2.0)
        except (OSError, TimeoutError):
            sock.close()
            return False
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock = sock
        self._attach(sock.fileno())
        return True

    def _schedule_reconnect(self) -> None:
        if self._closed or self._loop is None:
            return
        if self._task is None or self._task.done():
            self._task = self._loop.create_task(self._reconnect_loop())

    async def _reconnect_loop(self) -> None:
        while not self._closed and self._fd is None:
            await asyncio.sleep(self.reconnect_s)
            if self._closed:
                return
            if await self._connect_once():
                self.counters["reconnects"] += 1
                return

    def _close_fd(self, fd: int) -> None:
        sock, self._sock = self._sock, None
        if sock is not None:
            sock.close()

    def _read_some(self, fd: int) -> bytes:
        assert self._sock is not None
        return self._sock.recv(65536)

    def _write_some(self, fd: int, data: bytes | bytearray) -> int:
        assert self._sock is not None
        return self._sock.send(data)

    def _lost(self) -> None:
        super()._lost()
        self._schedule_reconnect()

    def close(self) -> None:
        super().close()
        if self._task is not None:
            self._task.cancel()


class SerialTransport(_StreamTransport):
    """A tty in raw mode, 8N1, no flow control (what ArduPilot's SERIALn ports speak)."""

    async def _open(self) -> None:
        ep = self.endpoint
        try:
            fd = os.open(ep.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as exc:
            raise TransportError(f"cannot open serial port {ep.device}: {exc.strerror}") from None
        try:
            tty.setraw(fd)
            attrs = termios.tcgetattr(fd)
            speed = getattr(termios, f"B{ep.baud}")
            attrs[2] = (attrs[2] | termios.CLOCAL | termios.CREAD) & ~termios.CRTSCTS
            attrs[4] = attrs[5] = speed
            termios.tcsetattr(fd, termios.TCSANOW, attrs)
        except (termios.error, OSError) as exc:
            os.close(fd)
            raise TransportError(f"{ep.device} is not a usable serial port: {exc}") from None
        self._attach(fd)

    def _read_some(self, fd: int) -> bytes:
        try:
            return os.read(fd, 65536)
        except OSError as exc:
            if exc.errno == errno.EAGAIN:
                raise BlockingIOError from None
            raise


def make_transport(url: str) -> Transport:
    endpoint = parse_url(url)
    if endpoint.kind in ("udpin", "udpout"):
        return UdpTransport(endpoint)
    if endpoint.kind == "tcp":
        return TcpTransport(endpoint)
    return SerialTransport(endpoint)
