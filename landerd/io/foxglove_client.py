"""A Foxglove WebSocket client in a thread: what ``landerd bench daemon --foxglove-clients``
connects and the tests read from.

Written from the protocol specification (https://github.com/foxglove/ws-protocol,
``docs/spec.md``) on websockets' own client, independently of the server in
:mod:`landerd.io.foxglove_live`: it offers the subprotocols as Foxglove does, reads
``serverInfo`` and ``advertise``, subscribes to the channels asked for (all, by default) as
they are advertised, and keeps every Message Data it receives.
"""

from __future__ import annotations

import contextlib
import json
import struct
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, Self

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

OFFERED = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


@dataclass(frozen=True, slots=True)
class Received:
    topic: str
    log_time: int  # ns, the server's timestamp of the message
    data: bytes  # the payload as sent (JSON for landerd)
    arrival: float  # monotonic s


class FoxgloveWatcher:
    """Connects to ``url``; subscribes to ``topics`` (None: every advertised channel)."""

    def __init__(self, url: str, topics: Iterable[str] | None = None, keep: bool = True) -> None:
        self.url = url
        self.wanted = None if topics is None else set(topics)
        self.keep = keep
        self.server_info: dict[str, Any] | None = None
        self.subprotocol: str | None = None
        self.channels: dict[str, dict[str, Any]] = {}  # topic -> its advertisement
        self.messages: list[Received] = []
        self.counts: Counter[str] = Counter()
        self.statuses: list[dict[str, Any]] = []
        self.closed: str | None = None  # why the connection ended, once it has
        self._subs: dict[int, str] = {}  # subscription id -> topic
        self._ws: ClientConnection | None = None
        self._lock = threading.Lock()
        self._connected = threading.Event()
        self._error: Exception | None = None
        self._thread = threading.Thread(target=self._run, name="foxglove-watcher", daemon=True)

    def start(self, timeout: float = 10.0) -> Self:
        """Connect (the handshake's failure is raised here) and start reading."""
        self._thread.start()
        self._connected.wait(timeout + 1.0)
        if self._error is not None:
            raise self._error
        return self

    def close(self) -> None:
        if self._ws is not None:
            with contextlib.suppress(Exception):
                self._ws.close()
        self._thread.join(5.0)

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def send(self, message: dict[str, Any] | bytes) -> None:
        """Send a raw client message (the tests send what a read-only server must refuse)."""
        assert self._ws is not None
        self._ws.send(message if isinstance(message, bytes) else json.dumps(message))

    def wait_for(self, predicate: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > end or (self.closed is not None and not predicate()):
                return predicate()
            time.sleep(0.02)
        return True

    def received(self, topic: str | None = None) -> list[Received]:
        with self._lock:
            return [m for m in self.messages if topic is None or m.topic == topic]

    def _run(self) -> None:
        try:
            with connect(
                self.url, subprotocols=OFFERED, max_size=None, open_timeout=10.0, compression=None
            ) as ws:
                self._ws = ws
                self.subprotocol = ws.subprotocol
                self._connected.set()
                for message in ws:
                    if isinstance(message, str):
                        self._on_json(json.loads(message))
                    else:
                        self._on_binary(message)
            self.closed = "closed by the server"
        except ConnectionClosed as exc:
            self.closed = f"connection closed: {exc}"
        except Exception as exc:  # refused, or a protocol violation: start() or the reader says
            self.closed = f"{type(exc).__name__}: {exc}"
            if not self._connected.is_set():
                self._error = exc
        finally:
            self._connected.set()

    def _on_json(self, msg: dict[str, Any]) -> None:
        op = msg.get("op")
        if op == "serverInfo":
            self.server_info = msg
        elif op == "status":
            self.statuses.append(msg)
        elif op == "advertise":
            subscribe = []
            for ch in msg["channels"]:
                self.channels[ch["topic"]] = ch
                if self.wanted is None or ch["topic"] in self.wanted:
                    sub_id = len(self._subs) + 1
                    self._subs[sub_id] = ch["topic"]
                    subscribe.append({"id": sub_id, "channelId": ch["id"]})
            if subscribe:
                self.send({"op": "subscribe", "subscriptions": subscribe})

    def _on_binary(self, data: bytes) -> None:
        if data[0] != 0x01:  # Message Data; the server offers no other binary message
            raise ValueError(f"unexpected binary opcode {data[0]:#x}")
        sub_id, log_time = struct.unpack_from("<IQ", data, 1)
        topic = self._subs[sub_id]
        with self._lock:
            self.counts[topic] += 1
            if self.keep:
                self.messages.append(Received(topic, log_time, data[13:], time.monotonic()))
