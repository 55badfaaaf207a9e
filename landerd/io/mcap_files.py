"""Reading flight files, torn or complete, and rewriting a torn one into a complete one.

A recorder killed mid-flight leaves a file without its summary and footer, possibly ending
inside a chunk. Both functions here read records front to back with mcap's stream reader and
stop at the first record that is cut off or fails its CRC: everything before it is kept.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer


@dataclass(frozen=True, slots=True)
class RecordedMessage:
    topic: str
    log_time: int  # ns since the Unix epoch (monotonic t + the file's clock_offset)
    data: dict[str, Any]


@dataclass
class ReadResult:
    """What a front-to-back read found."""

    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    messages: int = 0
    complete: bool = False  # the footer was reached (the file was finished)
    stopped_by: str = ""  # why reading stopped early ("" if complete)


def _records(path: Path, result: ReadResult) -> Iterator[Any]:
    """Records of ``path`` in file order; stops quietly at a tear, noting why in ``result``."""
    with open(path, "rb") as f:
        reader = StreamReader(f, validate_crcs=True)
        records = iter(reader.records)
        while True:
            try:
                record = next(records)
            except StopIteration:
                result.complete = True
                return
            except Exception as exc:  # a torn or corrupt tail: EndOfFile, CRC, bad lengths
                result.stopped_by = (
                    f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
                )
                return
            yield record


def iter_raw(
    path: str | Path, result: ReadResult | None = None
) -> Iterator[tuple[Channel, Message]]:
    """(channel, message) records in file order, undecoded, from a complete or a torn file;
    ``result`` collects the header, schemas and channels as they are met."""
    result = result if result is not None else ReadResult()
    for record in _records(Path(path), result):
        if isinstance(record, Header):
            result.header = record
        elif isinstance(record, Schema):
            result.schemas[record.id] = record
        elif isinstance(record, Channel):
            result.channels[record.id] = record
        elif isinstance(record, Message):
            channel = result.channels.get(record.channel_id)
            if channel is None:
                continue
            result.messages += 1
            yield channel, record


def iter_messages(
    path: str | Path, topics: str | Iterable[str] | None = None, result: ReadResult | None = None
) -> Iterator[RecordedMessage]:
    """Messages (JSON decoded) in file order, from a complete or a torn file."""
    wanted = {topics} if isinstance(topics, str) else (set(topics) if topics is not None else None)
    for channel, record in iter_raw(path, result):
        if wanted is None or channel.topic in wanted:
            yield RecordedMessage(channel.topic, record.log_time, json.loads(record.data))


def iter_topic(path: str | Path, topic: str) -> Iterator[dict[str, Any]]:
    """The messages of one topic as dicts (what the report reads)."""
    for message in iter_messages(path, topic):
        yield message.data


def file_metadata(path: str | Path, name: str = "landerd") -> dict[str, str]:
    """The named metadata record (the recorder writes ``landerd`` first thing)."""
    result = ReadResult()
    for record in _records(Path(path), result):
        if isinstance(record, Metadata) and record.name == name:
            return dict(record.metadata)
        if isinstance(record, Message):
            break
    return {}


@dataclass(frozen=True, slots=True)
class RecoverReport:
    messages: int
    channels: int
    was_complete: bool
    stopped_by: str


def recover(src: str | Path, dst: str | Path, compression: str = "zstd") -> RecoverReport:
    """Rewrite ``src`` (torn or not) into ``dst``, a complete, indexed MCAP file."""
    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise ValueError("recover writes a new file; give an output path other than the input")
    result = ReadResult()
    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    messages = 0
    with open(dst, "wb") as out:
        writer = Writer(out, compression=comp[compression])
        started = False
        for record in _records(src, result):
            if isinstance(record, Header):
                writer.start(profile=record.profile, library=record.library)
                started = True
                continue
            if not started:  # no header: not MCAP at all
                break
            if isinstance(record, Schema) and record.id not in schema_map:
                schema_map[record.id] = writer.register_schema(
                    record.name, record.encoding, record.data
                )
            elif isinstance(record, Channel) and record.id not in channel_map:
                schema_id = schema_map.get(record.schema_id, 0)
                channel_map[record.id] = writer.register_channel(
                    record.topic, record.message_encoding, schema_id, dict(record.metadata)
                )
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
            elif isinstance(record, Message) and record.channel_id in channel_map:
                writer.add_message(
                    channel_map[record.channel_id],
                    log_time=record.log_time,
                    data=record.data,
                    publish_time=record.publish_time,
                    sequence=record.sequence,
                )
                messages += 1
        if not started:
            raise ValueError(f"{src} is not an MCAP file ({result.stopped_by or 'no header'})")
        writer.finish()
    return RecoverReport(messages, len(channel_map), result.complete, result.stopped_by)
