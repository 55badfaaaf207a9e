"""The daemon's live view in a process of its own, so that serving Foxglove never holds the
daemon's interpreter lock nor its core.

Measured in-process (a server thread in the daemon), two subscribed clients cost the daemon
30 % more CPU, and the server's framing and sends held the GIL while a tick wanted to run. Here
the daemon side is only a bounded queue and a feeder thread:

- :meth:`FoxgloveProcess.publish` (the recorder's writer thread) appends to a bounded queue and
  returns; a full queue (the child is stuck or gone) drops the message and counts it;
- the feeder thread pickles what is queued, in batches, onto a one-way pipe to the child;
- the child (:func:`_serve`) runs the :class:`FoxgloveServer` at a lower priority (``nice``) and
  sends its counters back whenever they change (at most every ``_REPORT_PERIOD``), so
  :meth:`stats` answers the control socket without a round trip.

The child ends when the pipe closes, which is when the daemon closes the view or dies however
it dies; it ignores SIGINT/SIGTERM so that it keeps showing a landing the daemon finishes after
Ctrl-C or ``systemctl stop``. A child that dies is counted and said once; the daemon flies on.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import pickle
import signal
import threading
from collections import deque
from multiprocessing.connection import Connection
from typing import Any

import structlog

from landerd.config import FoxgloveConfig
from landerd.io import logs
from landerd.io.foxglove_live import flight_server

log = structlog.get_logger("landerd.foxglove")

_NICE = 5  # the control tick wins a shared core over the viewer
_REPORT_PERIOD = 0.2  # s between the child's counter reports (when they changed)
_BATCH = 256  # messages per pipe write
_QUEUE_SIZE = 20000  # messages waiting for the child (about 1 min of flight)


class FoxgloveProcess:
    """The flight's live view served by a child process; same face as :class:`FoxgloveServer`
    for the daemon: :meth:`start`, :meth:`publish` (any thread, never waits), :meth:`stats`,
    :meth:`close`."""

    def __init__(self, cfg: FoxgloveConfig, *, queue_size: int = _QUEUE_SIZE) -> None:
        self.cfg = cfg
        self.queue_size = queue_size
        self._pending: deque[tuple[str, int, bytes]] = deque()
        self._cond = threading.Condition()
        self._closing = False
        self._proc: Any = None
        self._messages: Connection | None = None
        self._reports: Connection | None = None
        self._feeder: threading.Thread | None = None
        self._latest: dict[str, Any] = {}
        self._reports_lock = threading.Lock()
        # counters of this side
        self.queue_dropped = 0
        self.child_failed: str | None = None

    def start(self, timeout: float = 15.0) -> FoxgloveProcess:
        """Start the child and wait until it has bound (``port`` is then the real one); OSError
        if it could not (the child's own reason) or did not say within ``timeout``."""
        ctx = mp.get_context("spawn")  # never fork a process that has threads and a loop
        child_messages, self._messages = ctx.Pipe(duplex=False)
        self._reports, child_reports = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(
            target=_serve,
            args=(self.cfg, child_messages, child_reports, logs.current_settings()),
            name="landerd-foxglove",
            daemon=True,
        )
        self._proc.start()
        child_messages.close()
        child_reports.close()
        try:
            first = self._reports.recv() if self._reports.poll(timeout) else None
            reason = first.get("error") if first else f"no answer within {timeout:g} s"
        except (EOFError, OSError):
            first, reason = None, "the process exited"
        if first is None or reason is not None:
            self._stop_child()
            raise OSError(f"the Foxglove server did not start: {reason}")
        self._latest = first
        self._feeder = threading.Thread(
            target=self._feed, name="landerd-foxglove-feed", daemon=True
        )
        self._feeder.start()
        return self

    @property
    def port(self) -> int:
        return int(self._latest.get("port", self.cfg.port))

    @property
    def url(self) -> str:
        return str(self._latest.get("url", ""))

    def publish(self, topic: str, log_time_ns: int, data: bytes) -> bool:
        """Queue one encoded message for the child; never waits. False if dropped."""
        with self._cond:
            if self._closing or len(self._pending) >= self.queue_size:
                self.queue_dropped += 1
                return False
            self._pending.append((topic, log_time_ns, data))
            if len(self._pending) == 1:
                self._cond.notify()
        return True

    def stats(self) -> dict[str, Any]:
        """The child's latest counters, with this side's (``queue_dropped``, ``process``)."""
        self._read_reports()
        alive = self._proc is not None and self._proc.is_alive()
        out = dict(self._latest)
        out.update(
            queue_dropped=self.queue_dropped,
            process={"pid": self._proc.pid if self._proc else None, "alive": alive},
        )
        if self.child_failed is not None:
            out["error"] = self.child_failed
        return out

    def close(self, timeout: float = 5.0) -> None:
        """Hand the child what is queued, close the pipe (the child then ends), reap it."""
        with self._cond:
            self._closing = True
            self._cond.notify()
        if self._feeder is not None:
            self._feeder.join(timeout)
        self._stop_child(timeout)

    def __enter__(self) -> FoxgloveProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ feeder thread

    def _feed(self) -> None:
        assert self._messages is not None
        while True:
            with self._cond:
                while not self._pending and not self._closing:
                    self._cond.wait(1.0)
                batch = [self._pending.popleft() for _ in range(min(len(self._pending), _BATCH))]
                done = self._closing and not self._pending
            self._read_reports()  # keeps the child's report pipe from filling
            if batch:
                try:
                    self._messages.send_bytes(pickle.dumps(batch, pickle.HIGHEST_PROTOCOL))
                except OSError as exc:  # the child is gone: everything from now on is dropped
                    self._child_gone(f"{type(exc).__name__}: {exc}", len(batch))
                    return
            if done:
                self._messages.close()
                return

    def _child_gone(self, error: str, lost: int) -> None:
        code = self._proc.exitcode if self._proc is not None else None
        self.child_failed = f"the Foxglove process exited (code {code}): {error}"
        log.error("foxglove_process_failed", error=self.child_failed)
        with self._cond:
            self._closing = True
            self.queue_dropped += lost + len(self._pending)
            self._pending.clear()

    def _read_reports(self) -> None:
        if self._reports is None:
            return
        with self._reports_lock, contextlib.suppress(EOFError, OSError):
            while self._reports.poll(0):
                self._latest = self._reports.recv()

    def _stop_child(self, timeout: float = 5.0) -> None:
        if self._messages is not None:
            with contextlib.suppress(OSError):
                self._messages.close()
        if self._proc is not None:
            self._proc.join(timeout)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(1.0)
        self._read_reports()
        if self._reports is not None:
            self._reports.close()
            self._reports = None


# ------------------------------------------------------------------------- the child


def _serve(
    cfg: FoxgloveConfig,
    messages: Connection,
    reports: Connection,
    log_settings: tuple[str, bool | None],
) -> None:
    """The child's main: the server, fed from the pipe until it closes."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    with contextlib.suppress(OSError):
        os.nice(_NICE)
    logs.configure_logging(*log_settings)
    server = flight_server(cfg)
    try:
        server.start()
    except OSError as exc:
        reports.send({"error": str(exc)})
        return
    reports.send(server.stats())
    stop = threading.Event()
    reporter = threading.Thread(target=_report, args=(server, reports, stop), daemon=True)
    reporter.start()
    try:
        while True:
            for topic, stamp, data in pickle.loads(messages.recv_bytes()):
                server.publish(topic, stamp, data)
    except (EOFError, OSError):
        pass  # the daemon closed the view, or is gone
    finally:
        server.wait_drained(1.0)
        server.close()
        stop.set()
        reporter.join(1.0)
        with contextlib.suppress(OSError):
            reports.send(server.stats())
        logs.flush_logs()


def _report(server: Any, reports: Connection, stop: threading.Event) -> None:
    last: dict[str, Any] | None = None
    while not stop.wait(_REPORT_PERIOD):
        now = server.stats()
        if now != last:
            try:
                reports.send(now)
            except OSError:
                return
            last = now
