"""The flight recorder: MCAP files (JSON messages, JSON schemas) written off the control path.

The control loop only puts records on a bounded queue (``record_step``, ``record_pose``,
``record_mavlink``, ``record``); a writer thread encodes and writes them. A full queue drops the
record and counts it; a failing disk (ENOSPC, EIO, a vanished directory) is logged once, then
every record is dropped and counted: control never waits for, nor fails because of, the log.

A chunk is closed and written at least every ``recorder.flush_interval`` (<= 1 s), and fsynced
if ``recorder.fsync``, so a process killed by SIGKILL (or a power cut, with fsync) leaves a file
readable up to its last flushed chunk; ``landerd log recover FILE`` turns such a torn file into
a complete one (:mod:`landerd.io.mcap_files`). One file per flight: ``flight-<UTC time>.mcap``
under ``recorder.log_dir``; :meth:`Recorder.new_flight` starts the next file.

Sinks (``sinks=``, e.g. the Foxglove live view) get every message as written, from the writer
thread: ``sink(topic, log_time_ns, json_bytes)``, the same bytes as the file's, also after
the file failed. A sink must not wait; one that raises is counted and logged once.
"""

from __future__ import annotations

import contextlib
import os
import queue
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import structlog
from mcap.writer import CompressionType, Writer

from landerd.config import RecorderConfig
from landerd.io import flight_topics as ft
from landerd.io.jsonable import dumps
from landerd.types import Observations, Pose, StepResult

log = structlog.get_logger("landerd.recorder")

PROFILE = ""  # no ROS profile: plain JSON messages
LIBRARY = "landerd"

_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}


@dataclass(frozen=True, slots=True)
class _Step:
    result: StepResult
    observations: Observations | None


@dataclass(frozen=True, slots=True)
class _Message:
    topic: str
    t: float
    payload: Any


@dataclass(frozen=True, slots=True)
class _NewFlight:
    path: Path


_STOP = object()

Sink = Callable[[str, int, bytes], object]


class Recorder:
    """One MCAP file per flight, written by a background thread from a bounded queue.

    ``clock_offset`` maps landerd's monotonic seconds to Unix-epoch seconds for MCAP log times
    and Foxglove timestamps (default: wall clock minus monotonic clock now; pass 0 for a
    simulated clock that already counts from an epoch of your choosing). ``path`` names the
    first file instead of ``log_dir/flight-<time>.mcap``.
    """

    def __init__(
        self,
        config: RecorderConfig,
        metadata: dict[str, Any] | None = None,
        path: str | Path | None = None,
        clock_offset: float | None = None,
        sinks: Sequence[Sink] = (),
    ) -> None:
        self.config = config
        self._sinks = list(sinks)
        self.metadata = {
            k: v if isinstance(v, str) else dumps(v).decode() for k, v in (metadata or {}).items()
        }
        self.clock_offset = time.time() - time.monotonic() if clock_offset is None else clock_offset
        self._offset_ns = round(self.clock_offset * 1e9)  # integer ns: exact log times
        self.path = Path(path) if path is not None else self._flight_path()
        self.files: list[Path] = [self.path]
        self._queue: queue.Queue[Any] = queue.Queue(config.queue_size)
        self.enqueued = 0
        self.written = 0
        self.dropped_full = 0  # queue full
        self.dropped_failed = 0  # records not written: the file had failed
        self.lost_unflushed = 0  # messages buffered in the chunk being written when it failed
        self.encode_errors = 0
        self.sink_errors = 0
        self.chunks = 0
        self.error: str | None = None
        self._closed = False
        self._thread = threading.Thread(
            target=self._run, args=(self.path,), name="landerd-recorder", daemon=True
        )
        self._thread.start()

    # --------------------------------------------------------------- control-path API

    def record_step(self, result: StepResult, observations: Observations | None = None) -> bool:
        """Queue one control step (StepResult, 3D scene, horizon, events); False if dropped.

        The arrays inside must not be changed afterwards (they are encoded later).
        """
        return self._put(_Step(result, observations))

    def record_pose(self, name: str, pose: Pose) -> bool:
        """Queue a raw mocap pose on ``/vicon/<name>``."""
        return self._put(_Message(ft.vicon_topic(name), pose.t, ft.pose_record(name, pose)))

    def record_mavlink(self, msg_type: str, t: float, fields: dict[str, Any]) -> bool:
        """Queue a MAVLink message's fields on ``/mavlink/<TYPE>``."""
        return self._put(
            _Message(ft.mavlink_topic(msg_type), t, {"t": t, "type": msg_type, **fields})
        )

    def record(self, topic: str, t: float, payload: dict[str, Any]) -> bool:
        """Queue any dict on any topic (schema from :func:`flight_topics.schema_for`)."""
        return self._put(_Message(topic, t, payload))

    def new_flight(self) -> Path:
        """Finish the current file and start the next one; returns the new path."""
        path = self._flight_path()
        self.files.append(path)
        self.path = path
        self._put(_NewFlight(path), force=True)
        return path

    def stats(self) -> dict[str, Any]:
        """Counters for ``landerd status``."""
        return {
            "path": str(self.path),
            "queued": self._queue.qsize(),
            "enqueued": self.enqueued,
            "written": self.written,
            "dropped_queue_full": self.dropped_full,
            "dropped_write_failed": self.dropped_failed,
            "lost_unflushed": self.lost_unflushed,
            "encode_errors": self.encode_errors,
            "sink_errors": self.sink_errors,
            "chunks": self.chunks,
            "error": self.error,
        }

    def close(self, timeout: float = 5.0) -> None:
        """Write what is queued, finish the file (summary, index) and stop the thread."""
        if self._closed:
            return
        self._closed = True
        self._put(_STOP, force=True, timeout=timeout)
        self._thread.join(timeout)
        if self._thread.is_alive():
            log.warning("recorder_close_timeout", path=str(self.path), queued=self._queue.qsize())

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _put(self, item: Any, force: bool = False, timeout: float = 1.0) -> bool:
        if self._closed and item is not _STOP:
            self.dropped_full += 1
            return False
        try:
            if force:
                self._queue.put(item, timeout=timeout)  # control items may wait (not per tick)
            else:
                self._queue.put_nowait(item)
        except queue.Full:
            self.dropped_full += 1
            return False
        self.enqueued += 1
        return True

    def _flight_path(self) -> Path:
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S")
        base = Path(self.config.log_dir) / f"flight-{stamp}"
        path = base.with_suffix(".mcap")
        n = 1
        while path.exists() or path in getattr(self, "files", []):
            path = Path(f"{base}-{n}.mcap")
            n += 1
        return path

    # ------------------------------------------------------------------ writer thread

    def _run(self, path: Path) -> None:
        file = _File.open(path, self)
        next_flush = time.monotonic() + self.config.flush_interval
        while True:
            timeout = max(0.0, next_flush - time.monotonic())
            try:
                item = self._queue.get(timeout=timeout)
            except queue.Empty:
                item = None
            if item is _STOP:
                if file is not None:
                    file.finish()
                return
            if isinstance(item, _NewFlight):
                if file is not None:
                    file.finish()
                file = _File.open(item.path, self)
            elif item is not None:
                if file is None or file.failed:
                    self.dropped_failed += 1
                    if self._sinks:  # the live view still shows the flight
                        self._write(None, item)
                else:
                    self._write(file, item)
            if time.monotonic() >= next_flush:
                if file is not None:
                    file.flush()
                next_flush = time.monotonic() + self.config.flush_interval

    def _write(self, file: _File | None, item: Any) -> None:
        try:
            if isinstance(item, _Step):
                t = item.result.t
                messages = ft.step_messages(
                    item.result,
                    item.observations,
                    self._stamp_ns(t),
                    self.config.platform_size,
                    self.config.obstacle_height,
                )
            else:
                t = item.t
                messages = [(item.topic, item.payload)]
            encoded = [(topic, dumps(payload)) for topic, payload in messages]
        except Exception as exc:
            self.encode_errors += 1
            if self.encode_errors == 1:
                log.warning("recorder_encode_failed", error=repr(exc))
            return
        ns = self._stamp_ns(t)
        for topic, data in encoded:
            if file is not None:
                file.add(topic, ns, data)
            for sink in self._sinks:
                try:
                    sink(topic, ns, data)
                except Exception as exc:  # a sink's bug must not stop the recording
                    self.sink_errors += 1
                    if self.sink_errors == 1:
                        log.warning("recorder_sink_failed", sink=repr(sink), error=repr(exc))

    def _stamp_ns(self, t: float) -> int:
        return max(0, round(t * 1e9) + self._offset_ns)

    def _failed(self, path: Path, exc: Exception) -> None:
        """The file cannot be written: say so once, then count what is lost."""
        if self.error is None:
            log.error(
                "recorder_failed",
                path=str(path),
                error=str(exc),
                note="control continues; records dropped",
            )
        self.error = f"{path}: {exc}"


class _File:
    """One open MCAP file; every OSError is caught and turns it into a failed file."""

    def __init__(self, recorder: Recorder, path: Path, stream: Any, writer: Writer) -> None:
        self.recorder = recorder
        self.path = path
        self.stream = stream
        self.writer = writer
        self.schema_ids: dict[str, int] = {}
        self.channel_ids: dict[str, int] = {}
        self.pending = 0
        self.failed = False

    @classmethod
    def open(cls, path: Path, recorder: Recorder) -> _File | None:
        stream = None
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            stream = open(path, "wb")  # noqa: SIM115 (closed in finish/_fail)
            writer = Writer(
                stream,
                compression=_COMPRESSION[recorder.config.compression],
                chunk_size=4 * 1024 * 1024,  # chunks are closed by time, not size
            )
            writer.start(profile=PROFILE, library=LIBRARY)
            meta = {
                "clock_offset": repr(recorder.clock_offset),
                "started_utc": datetime.now(UTC).isoformat(),
                **recorder.metadata,
            }
            writer.add_metadata("landerd", meta)
            stream.flush()
        except Exception as exc:  # any failure of the file (ENOSPC, EIO, EFBIG...)
            recorder._failed(path, exc)
            if stream is not None:
                with contextlib.suppress(Exception):
                    stream.close()
            return None
        log.info("recorder_file_opened", path=str(path))
        return cls(recorder, path, stream, writer)

    def add(self, topic: str, ns: int, data: bytes) -> None:
        if self.failed:
            return
        try:
            channel = self.channel_ids.get(topic)
            if channel is None:
                channel = self._channel(topic)
            self.writer.add_message(channel, log_time=ns, data=data, publish_time=ns)
            self.pending += 1
            self.recorder.written += 1
        except Exception as exc:  # any failure of the file (ENOSPC, EIO, EFBIG...)
            self._fail(exc)

    def _channel(self, topic: str) -> int:
        name = ft.schema_for(topic)
        schema = self.schema_ids.get(name)
        if schema is None:
            schema = self.writer.register_schema(
                name=name, encoding="jsonschema", data=ft.schema_json(name).encode()
            )
            self.schema_ids[name] = schema
        channel = self.writer.register_channel(
            topic=topic, message_encoding="json", schema_id=schema
        )
        self.channel_ids[topic] = channel
        return channel

    def flush(self) -> None:
        if self.failed or self.pending == 0:
            return
        try:
            self.writer.flush()  # closes the chunk: everything so far is now on disk
            if self.recorder.config.fsync:
                os.fsync(self.stream.fileno())
            self.recorder.chunks += 1
            self.pending = 0
        except Exception as exc:  # any failure of the file (ENOSPC, EIO, EFBIG...)
            self._fail(exc)

    def finish(self) -> None:
        if self.failed:
            return
        try:
            self.writer.finish()
            self.stream.flush()
            if self.recorder.config.fsync:
                os.fsync(self.stream.fileno())
            self.stream.close()
            log.info("recorder_file_closed", path=str(self.path), messages=self.recorder.written)
        except Exception as exc:  # any failure of the file (ENOSPC, EIO, EFBIG...)
            self._fail(exc)

    def _fail(self, exc: Exception) -> None:
        self.failed = True
        self.recorder.lost_unflushed += self.pending  # buffered for the chunk that never made it
        self.recorder.written -= self.pending
        self.pending = 0
        self.recorder._failed(self.path, exc)
        with contextlib.suppress(OSError):
            self.stream.close()
