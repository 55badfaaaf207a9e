"""Foxglove's WebSocket protocol, served read-only from a thread of its own.

A live view of what the flight recorder writes: the recorder's writer thread hands every
encoded message (topic, log time, JSON bytes) to :meth:`FoxgloveServer.publish`, which only
appends it to a bounded inbox and wakes this server's event loop; the loop fans it out to the
clients subscribed to its channel. Nothing here runs in the control tick, and nothing here can
wait for a client:

- each client has a bounded outbox (``backlog`` messages); a client whose outbox fills (it
  stopped reading, or cannot keep up) is dropped: its connection is aborted, it is counted
  (``clients_dropped``) and logged once. Foxglove reconnects by itself;
- a full inbox (the server thread starved) drops the message and counts it.

Read-only by design: the server holds no reference to the daemon. It advertises no
capability (no client publishing, parameters or services); a client message other than
``subscribe``/``unsubscribe`` is answered with a status error and otherwise ignored. Commands
stay on the Unix control socket.

Protocol: https://github.com/foxglove/ws-protocol (``docs/spec.md``), subprotocol
``foxglove.sdk.v1`` (what the Foxglove SDK and current Foxglove speak), formerly
``foxglove.websocket.v1`` (older Foxglove Studio); both are accepted, they are the same
messages. Why not the ``foxglove-sdk`` package's server: a client that stops reading is never
disconnected there (its oldest messages are dropped silently, with a throttled log line and
no counter Python can read), and we want a stuck client dropped and counted.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import struct
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import structlog
from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.exceptions import ConnectionClosed, NegotiationError
from websockets.http11 import Request, Response

from landerd.config import FoxgloveConfig, is_loopback
from landerd.io import flight_topics as ft

log = structlog.get_logger("landerd.foxglove")

SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
DEFAULT_HOST: str = FoxgloveConfig.host
DEFAULT_PORT: int = FoxgloveConfig.port
OP_MESSAGE_DATA = 0x01
_STATUS_INFO, _STATUS_WARNING, _STATUS_ERROR = 0, 1, 2
_DRAIN_BATCH = 64  # inbox items fanned out per turn of the event loop
_READ_ONLY = "read-only: this server accepts only subscribe and unsubscribe"


def parse_address(text: str) -> tuple[str, int]:
    """``[HOST:]PORT`` (or ``HOST:`` / ``[v6]:PORT``) -> (host, port); ValueError if not."""
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = "", text
    host = host.strip("[]") or DEFAULT_HOST
    port = int(port_text) if port_text else DEFAULT_PORT
    if not 0 <= port < 65536:
        raise ValueError(f"port {port} is not 0..65535")
    return host, port


@dataclass(frozen=True, slots=True)
class ChannelSpec:
    """One advertised channel: JSON messages described by a JSON schema."""

    id: int
    topic: str
    schema_name: str
    schema: str  # the JSON schema, as text

    def advertisement(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "topic": self.topic,
            "encoding": "json",
            "schemaName": self.schema_name,
            "schema": self.schema,
            "schemaEncoding": "jsonschema",
        }


@dataclass(eq=False)
class _Client:
    ws: ServerConnection
    name: str
    subscriptions: dict[int, int] = field(default_factory=dict)  # channel id -> subscription id
    outbox: deque[bytes | str] = field(default_factory=deque)
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    sending: bool = False
    dropped: bool = False


class FoxgloveServer:
    """A Foxglove WebSocket server in a thread; :meth:`publish` may be called from any thread.

    ``schema_of(topic) -> (schema name, JSON schema text)`` names the channel of a topic first
    seen in :meth:`publish` (the daemon's: :func:`landerd.io.flight_topics`); channels may also
    be declared up front with :meth:`add_channel` so that a client can subscribe to them before
    their first message.
    """

    def __init__(
        self,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        *,
        schema_of: Callable[[str], tuple[str, str]] | None = None,
        name: str = "landerd",
        backlog: int = 2000,
        max_clients: int = 4,
        inbox_size: int = 20000,
        metadata: dict[str, str] | None = None,
    ) -> None:
        self.host = host
        self.port = port
        self.name = name
        self.backlog = backlog
        self.max_clients = max_clients
        self.inbox_size = inbox_size
        self.metadata = dict(metadata or {})
        self._schema_of = schema_of
        self._session = str(time.time_ns())
        self._lock = threading.Lock()
        self._channels: dict[str, ChannelSpec] = {}  # under _lock
        self._ids = itertools.count(1)
        self._inbox: deque[tuple[Any, ...]] = deque()  # under _lock
        self._wake_pending = False  # under _lock
        self._clients: set[_Client] = set()  # loop thread only
        self._n_clients = 0  # read by publish() without the lock (an int: atomic)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server: Server | None = None
        self._stopped: asyncio.Event | None = None
        self._thread: threading.Thread | None = None
        self.error: str | None = None
        # counters
        self.published = 0  # messages handed to publish()
        self.sent = 0  # frames queued to clients (one per subscribed client)
        self.inbox_dropped = 0
        self.clients_total = 0
        self.clients_dropped = 0
        self.clients_refused = 0
        self.refused_requests = 0  # client messages other than subscribe/unsubscribe

    # -------------------------------------------------------------------- lifecycle

    def start(self, timeout: float = 10.0) -> FoxgloveServer:
        """Bind and serve; returns once bound (``port`` is then the real one). OSError if not."""
        ready = threading.Event()
        self._thread = threading.Thread(
            target=self._run, args=(ready,), name="landerd-foxglove", daemon=True
        )
        self._thread.start()
        if not ready.wait(timeout):
            raise OSError(f"the Foxglove server did not start within {timeout:g} s")
        if self.error is not None:
            raise OSError(self.error)
        return self

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def close(self, timeout: float = 5.0) -> None:
        """Close every connection and stop the thread."""
        loop, stopped = self._loop, self._stopped
        if loop is not None and stopped is not None and not loop.is_closed():
            with contextlib.suppress(RuntimeError):  # the loop already ended
                loop.call_soon_threadsafe(stopped.set)
        if self._thread is not None:
            self._thread.join(timeout)

    def __enter__(self) -> FoxgloveServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ any thread

    def add_channel(self, topic: str, schema_name: str, schema: str) -> ChannelSpec:
        """Declare a channel (advertised to every client, now and later)."""
        with self._lock:
            spec = self._channels.get(topic)
            if spec is None:
                spec = ChannelSpec(next(self._ids), topic, schema_name, schema)
                self._channels[topic] = spec
                self._post_locked(("advertise", spec))
            return spec

    def publish(self, topic: str, log_time_ns: int, data: bytes) -> bool:
        """Queue one JSON message for the subscribers of ``topic``; never waits.

        False if it was dropped (the inbox is full). With no client connected a message of a
        known channel is not queued at all (nobody to send it to).
        """
        self.published += 1
        spec = self._channels.get(topic)  # a dict read: safe without the lock
        if spec is None:
            if self._schema_of is None:
                return False
            spec = self.add_channel(topic, *self._schema_of(topic))
        if self._n_clients == 0:
            return True
        with self._lock:
            if len(self._inbox) >= self.inbox_size:
                self.inbox_dropped += 1
                return False
            self._post_locked(("message", spec.id, log_time_ns, data))
        return True

    def drained(self) -> bool:
        """True when nothing is waiting for any client (the inbox and every outbox are empty)."""
        with self._lock:
            if self._inbox:
                return False
        return all(not c.outbox and not c.sending for c in list(self._clients))

    def wait_drained(self, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not self.drained():
            if time.monotonic() > end:
                return False
            time.sleep(0.01)
        return True

    def subscribed_topics(self) -> set[str]:
        """Topics some client is subscribed to now."""
        by_id = {spec.id: topic for topic, spec in list(self._channels.items())}
        return {by_id[c] for client in list(self._clients) for c in list(client.subscriptions)}

    def stats(self) -> dict[str, Any]:
        return {
            "url": self.url,
            "port": self.port,
            "clients": self._n_clients,
            "clients_total": self.clients_total,
            "clients_dropped": self.clients_dropped,
            "clients_refused": self.clients_refused,
            "channels": len(self._channels),
            "published": self.published,
            "sent": self.sent,
            "inbox_dropped": self.inbox_dropped,
            "refused_requests": self.refused_requests,
            "error": self.error,
        }

    def _post_locked(self, item: tuple[Any, ...]) -> None:
        self._inbox.append(item)
        if not self._wake_pending and self._loop is not None:
            self._wake_pending = True
            with contextlib.suppress(RuntimeError):  # the loop is closing
                self._loop.call_soon_threadsafe(self._drain)

    # ---------------------------------------------------------------- server thread

    def _run(self, ready: threading.Event) -> None:
        try:
            asyncio.run(self._serve(ready))
        except Exception as exc:  # bind failure (EADDRINUSE...) or a bug: said, not raised
            self.error = f"{type(exc).__name__}: {exc}"
            log.error("foxglove_server_failed", error=self.error)
        finally:
            ready.set()

    async def _serve(self, ready: threading.Event) -> None:
        self._loop = asyncio.get_running_loop()
        self._stopped = asyncio.Event()
        async with serve(
            self._handler,
            self.host,
            self.port,
            subprotocols=list(SUBPROTOCOLS),  # type: ignore[arg-type]
            select_subprotocol=_select_subprotocol,
            process_request=self._admit,
            compression=None,  # deflate costs the drone's CPU for every message
            max_size=2**16,  # clients only send subscriptions
            ping_interval=10.0,
            ping_timeout=20.0,
            close_timeout=2.0,
        ) as server:
            self._server = server
            self.port = server.sockets[0].getsockname()[1]
            log.info("foxglove_server_started", url=self.url, loopback=is_loopback(self.host))
            with self._lock:
                if self._inbox and not self._wake_pending:
                    self._wake_pending = True
                    self._loop.call_soon(self._drain)
            ready.set()
            await self._stopped.wait()
            for client in list(self._clients):
                client.wake.set()
        log.info("foxglove_server_stopped", **self.stats())

    def _admit(self, connection: ServerConnection, request: Request) -> Response | None:
        if len(self._clients) >= self.max_clients:
            self.clients_refused += 1
            log.warning("foxglove_client_refused", reason="max_clients", max=self.max_clients)
            return connection.respond(503, f"at most {self.max_clients} Foxglove clients\n")
        return None

    async def _handler(self, ws: ServerConnection) -> None:
        peer = ws.remote_address
        client = _Client(ws, f"{peer[0]}:{peer[1]}" if peer else "?")
        self._clients.add(client)
        self._n_clients = len(self._clients)
        self.clients_total += 1
        log.info("foxglove_client_connected", client=client.name, subprotocol=ws.subprotocol)
        sender = asyncio.create_task(self._send_loop(client))
        try:
            self._queue(client, _json(self._server_info()))
            with self._lock:
                specs = list(self._channels.values())
            if specs:
                self._queue(client, _json(_advertise(specs)))
            async for message in ws:
                self._on_client_message(client, message)
        except ConnectionClosed:
            pass
        finally:
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await sender
            self._clients.discard(client)
            self._n_clients = len(self._clients)
            if not client.dropped:
                log.info("foxglove_client_left", client=client.name)

    async def _send_loop(self, client: _Client) -> None:
        try:
            while not client.dropped:
                if not client.outbox:
                    client.wake.clear()
                    await client.wake.wait()
                    if self._stopped is not None and self._stopped.is_set():
                        return
                    continue
                client.sending = True
                await client.ws.send(client.outbox.popleft())
                client.sending = False
        except ConnectionClosed:
            pass
        finally:
            client.sending = False

    def _queue(self, client: _Client, frame: bytes | str) -> None:
        if client.dropped:
            return
        if len(client.outbox) >= self.backlog:
            self._drop(client)
            return
        client.outbox.append(frame)
        client.wake.set()

    def _drop(self, client: _Client) -> None:
        """The client stopped reading (or cannot keep up): abort it, count it, say so once."""
        client.dropped = True
        self.clients_dropped += 1
        log.warning(
            "foxglove_client_dropped",
            client=client.name,
            reason=f"{self.backlog} messages waiting: it stopped reading or is too slow",
            dropped_total=self.clients_dropped,
        )
        client.outbox.clear()
        client.wake.set()
        client.ws.transport.abort()  # a close handshake could not get through a full buffer

    def _drain(self) -> None:
        # A bounded batch, then the senders run: a burst must not fill a fast client's outbox
        # before it had a chance to send anything.
        with self._lock:
            items = [self._inbox.popleft() for _ in range(min(len(self._inbox), _DRAIN_BATCH))]
            if self._inbox and self._loop is not None:
                self._loop.call_soon(self._drain)
            else:
                self._wake_pending = False
        for item in items:
            if item[0] == "message":
                _, channel, stamp, data = item
                for client in list(self._clients):
                    sub = client.subscriptions.get(channel)
                    if sub is not None:
                        self._queue(client, struct.pack("<BIQ", OP_MESSAGE_DATA, sub, stamp) + data)
                        self.sent += 1
            else:
                frame = _json(_advertise([item[1]]))
                for client in list(self._clients):
                    self._queue(client, frame)

    def _on_client_message(self, client: _Client, message: str | bytes) -> None:
        if isinstance(message, bytes):  # client publish / service call: not offered
            self._refuse(client, "binary client messages")
            return
        try:
            request = json.loads(message)
            op = request["op"]
        except (ValueError, KeyError, TypeError):
            self._status(client, _STATUS_ERROR, "not a JSON object with an 'op'")
            return
        if op == "subscribe":
            self._subscribe(client, request.get("subscriptions"))
        elif op == "unsubscribe":
            ids = request.get("subscriptionIds")
            wanted = set(ids) if isinstance(ids, list) else set()
            client.subscriptions = {
                ch: sub for ch, sub in client.subscriptions.items() if sub not in wanted
            }
        else:
            self._refuse(client, f"op {op!r}")

    def _subscribe(self, client: _Client, subscriptions: Any) -> None:
        with self._lock:
            known = {spec.id for spec in self._channels.values()}
        for sub in subscriptions if isinstance(subscriptions, list) else []:
            try:
                sub_id, channel = int(sub["id"]), int(sub["channelId"])
            except (KeyError, TypeError, ValueError):
                self._status(client, _STATUS_ERROR, f"bad subscription {sub!r}")
                continue
            if channel not in known:
                self._status(client, _STATUS_ERROR, f"no channel {channel}")
            elif sub_id in client.subscriptions.values() or not 0 <= sub_id < 2**32:
                self._status(client, _STATUS_ERROR, f"subscription id {sub_id} in use or invalid")
            else:
                client.subscriptions[channel] = sub_id

    def _refuse(self, client: _Client, what: str) -> None:
        self.refused_requests += 1
        self._status(client, _STATUS_ERROR, f"{_READ_ONLY} ({what} refused)")

    def _status(self, client: _Client, level: int, message: str) -> None:
        self._queue(client, _json({"op": "status", "level": level, "message": message}))

    def _server_info(self) -> dict[str, Any]:
        return {
            "op": "serverInfo",
            "name": self.name,
            "capabilities": [],  # none: no publishing, parameters, services or assets
            "supportedEncodings": [],
            "metadata": self.metadata,
            "sessionId": self._session,
        }


def _select_subprotocol(connection: ServerConnection, offered: Sequence[str]) -> str:
    for name in SUBPROTOCOLS:
        if name in offered:
            return name
    raise NegotiationError(f"expected one of the subprotocols {', '.join(SUBPROTOCOLS)}")


def _advertise(specs: Iterable[ChannelSpec]) -> dict[str, Any]:
    return {"op": "advertise", "channels": [s.advertisement() for s in specs]}


def _json(obj: dict[str, Any]) -> str:
    return json.dumps(obj, separators=(",", ":"))


def flight_schema(topic: str) -> tuple[str, str]:
    """(schema name, schema text) of a topic, as the flight file has it."""
    name = ft.schema_for(topic)
    return name, ft.schema_json(name)


def flight_server(cfg: FoxgloveConfig) -> FoxgloveServer:
    """The daemon's live view (not started): the flight file's topics and schemas, the fixed
    topics advertised before their first message so that a layout finds them at once."""
    server = FoxgloveServer(
        cfg.host,
        cfg.port,
        schema_of=flight_schema,
        backlog=cfg.backlog,
        max_clients=cfg.max_clients,
    )
    for topic in ft.TOPICS:
        server.add_channel(topic, *flight_schema(topic))
    return server
