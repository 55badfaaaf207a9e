"""Structured logs: JSON lines when stdout is not a terminal (journald), readable lines on one.

Call :func:`configure_logging` once at start. Log with
``structlog.get_logger("landerd.x").info("event_name", key=value)``. Lines are written by a
background thread from a bounded queue, so a slow or stuck stdout (a paused journald, a full
pipe) never blocks the control loop: when the queue is full the line is dropped and counted
(:func:`dropped_lines`). Under systemd (``$JOURNAL_STREAM`` names our stdout) each line starts
with the ``<N>`` syslog priority prefix that journald turns into the entry's priority, so
``journalctl -p warning`` works and ``journalctl -o cat`` shows the bare JSON. Standard-library
``logging`` records (from libraries) go through the same pipeline.
"""

from __future__ import annotations

import atexit
import logging
import os
import queue
import sys
import threading
from typing import Any, TextIO

import structlog

_LEVELS = {"debug": 10, "info": 20, "warning": 30, "error": 40, "critical": 50}
_SYSLOG_PRIORITY = {
    "debug": 7,
    "info": 6,
    "warning": 4,
    "warn": 4,
    "error": 3,
    "critical": 2,
    "exception": 3,
}
_QUEUE_SIZE = 10000


class _LineWriter:
    """Owns the output stream; a daemon thread writes the queued lines."""

    def __init__(self, stream: TextIO, journald: bool) -> None:
        self.stream = stream
        self.journald = journald
        self.queue: queue.Queue[str | threading.Event | None] = queue.Queue(_QUEUE_SIZE)
        self.dropped = 0
        self.thread = threading.Thread(target=self._run, name="landerd-log", daemon=True)
        self.thread.start()

    def put(self, line: str) -> None:
        try:
            self.queue.put_nowait(line)
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        while (item := self.queue.get()) is not None:
            try:
                if isinstance(item, threading.Event):
                    self.stream.flush()
                    item.set()
                    continue
                self.stream.write(item + "\n")
                if self.queue.empty():
                    self.stream.flush()
            except (OSError, ValueError):
                self.dropped += 1  # stdout gone (closed pipe): nowhere left to say so

    def barrier(self, timeout: float) -> None:
        done = threading.Event()
        try:
            self.queue.put(done, timeout=timeout)
        except queue.Full:
            return
        done.wait(timeout)

    def close(self, timeout: float = 2.0) -> None:
        """Write what is queued (waiting at most ``timeout``) and stop the thread."""
        try:
            self.queue.put(None, timeout=timeout)
        except queue.Full:
            return
        self.thread.join(timeout)


class _QueueLogger:
    """structlog's final logger: hands rendered lines to the writer, never blocks."""

    def __init__(self, writer: _LineWriter, name: str | None) -> None:
        self._writer = writer
        self.name = name

    def msg(self, message: str) -> None:
        self._writer.put(message)

    log = debug = info = warning = warn = error = critical = exception = fatal = msg


_writer: _LineWriter | None = None
_settings: tuple[str, bool | None] = ("info", None)  # what configure_logging was last given


def configure_logging(
    level: str = "info", json_lines: bool | None = None, stream: TextIO | None = None
) -> None:
    """Set up structlog (and route stdlib logging into it). ``json_lines`` None: by isatty."""
    global _writer, _settings
    if level not in _LEVELS:
        raise ValueError(f"log level must be one of {', '.join(_LEVELS)}, got {level!r}")
    stream = stream if stream is not None else sys.stdout
    tty = _isatty(stream)
    as_json = (not tty) if json_lines is None else json_lines
    _settings = (level, as_json)
    if _writer is not None:
        _writer.close()
    _writer = writer = _LineWriter(stream, journald=as_json and _is_journal(stream))

    shared: list[Any] = [
        structlog.contextvars.merge_contextvars,
        _add_logger_name,
        structlog.processors.add_log_level,
        structlog.processors.TimeStamper(fmt="iso", utc=True),
        structlog.processors.StackInfoRenderer(),
    ]
    if as_json:
        tail: list[Any] = [
            structlog.processors.format_exc_info,
            structlog.processors.JSONRenderer(default=str),
        ]
        if writer.journald:
            tail.append(_journald_prefix)
    else:
        tail = [structlog.dev.ConsoleRenderer(colors=tty)]
    structlog.configure(
        processors=shared + tail,
        wrapper_class=structlog.make_filtering_bound_logger(_LEVELS[level]),
        logger_factory=lambda *args: _QueueLogger(writer, args[0] if args else None),
        cache_logger_on_first_use=False,
    )
    root = logging.getLogger()
    root.handlers[:] = [_StdlibToStructlog()]
    root.setLevel(_LEVELS[level])


def current_settings() -> tuple[str, bool | None]:
    """(level, JSON lines) as configured here: a child process logs as its parent does."""
    return _settings


def dropped_lines() -> int:
    """Log lines lost because the output could not keep up (or was gone)."""
    return _writer.dropped if _writer is not None else 0


def flush_logs(timeout: float = 2.0) -> None:
    """Wait (at most ``timeout``) until every line queued so far is written."""
    if _writer is not None:
        _writer.barrier(timeout)


@atexit.register
def _close_at_exit() -> None:
    if _writer is not None:
        _writer.close()


def _add_logger_name(logger: Any, method: str, event: dict[str, Any]) -> dict[str, Any]:
    name = getattr(logger, "name", None)
    if name and "logger" not in event:
        event["logger"] = name
    return event


def _journald_prefix(logger: Any, method: str, line: str) -> str:
    return f"<{_SYSLOG_PRIORITY.get(method, 6)}>{line}"


def _isatty(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


def _is_journal(stream: TextIO) -> bool:
    """True when systemd connected this stream to the journal ($JOURNAL_STREAM = dev:inode)."""
    value = os.environ.get("JOURNAL_STREAM", "")
    try:
        dev, ino = (int(v) for v in value.split(":"))
        st = os.fstat(stream.fileno())
    except (ValueError, OSError, AttributeError):
        return False
    return (st.st_dev, st.st_ino) == (dev, ino)


class _StdlibToStructlog(logging.Handler):
    """Library log records (pymavlink, asyncio) into the same structured pipeline."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            log = structlog.get_logger(record.name)
            level = record.levelname.lower() if record.levelname.lower() in _LEVELS else "info"
            kwargs: dict[str, Any] = {}
            if record.exc_info:
                kwargs["exc_info"] = record.exc_info
            getattr(log, level)(record.getMessage(), **kwargs)
        except Exception:
            self.handleError(record)
