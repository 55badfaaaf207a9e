"""``landerd log play FILE.mcap [--foxglove [HOST:]PORT] [--speed X]``: a recorded flight
replayed at its own pace to Foxglove, on the live view's server and with the file's own
topics and schemas, so that one layout serves the field, the simulator and the replay.

Playback starts once a client has subscribed (and ``--settle`` seconds more, for the rest of
its subscriptions; ``--now`` starts at once), sends every message in file order at its
recorded time (divided by ``--speed``) and ends by itself after the last one has gone out.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from landerd.config import FOXGLOVE_ADDRESS

    parser.add_argument("file", type=Path, help="MCAP flight file (complete or torn)")
    parser.add_argument(
        "--foxglove",
        nargs="?",
        const=FOXGLOVE_ADDRESS,
        default=FOXGLOVE_ADDRESS,
        metavar="[HOST:]PORT",
        help=f"where to serve (default and bare: {FOXGLOVE_ADDRESS}; port 0: any free port)",
    )
    parser.add_argument(
        "--speed", type=_positive, default=1.0, help="replay speed (2: twice as fast)"
    )
    parser.add_argument(
        "--settle",
        type=float,
        default=1.0,
        help="s after the first subscription before playing (Foxglove subscribes panel by panel)",
    )
    parser.add_argument("--now", action="store_true", help="play at once, without a subscriber")
    parser.add_argument(
        "--wait-timeout",
        type=float,
        default=None,
        help="s to wait for a subscriber (default: ever)",
    )


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def say(text: str) -> None:
    print(f"log play: {text}", file=sys.stderr, flush=True)


def main(args: argparse.Namespace) -> int:
    from landerd.io.logs import configure_logging, flush_logs

    configure_logging("info")  # the server's lines: clients connected, left, dropped
    try:
        return _serve_file(args)
    finally:
        flush_logs()


def _serve_file(args: argparse.Namespace) -> int:
    from landerd.io.foxglove_live import FoxgloveServer, parse_address
    from landerd.io.mcap_files import ReadResult, iter_raw

    try:
        host, port = parse_address(args.foxglove)
    except ValueError as exc:
        print(f"error: --foxglove {args.foxglove!r}: {exc}", file=sys.stderr)
        return 2
    scan = ReadResult()
    try:
        count = sum(1 for _ in iter_raw(args.file, scan))  # first pass: every channel
    except OSError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if scan.header is None:
        print(f"error: {args.file}: not an MCAP file ({scan.stopped_by})", file=sys.stderr)
        return 2
    server = FoxgloveServer(host, port, name=f"landerd log play {args.file.name}")
    for channel in sorted(scan.channels.values(), key=lambda c: c.id):
        schema = scan.schemas.get(channel.schema_id)
        server.add_channel(
            channel.topic,
            schema.name if schema else "",
            schema.data.decode() if schema else "",
        )
    try:
        server.start()
    except OSError as exc:
        print(f"error: cannot serve on {host}:{port}: {exc}", file=sys.stderr)
        return 1
    try:
        state = "" if scan.complete else f" (torn: {scan.stopped_by}; playing what is readable)"
        say(f"{args.file}: {count} messages on {len(scan.channels)} channels{state}")
        say(f"serving {server.url}: in Foxglove, Open connection > Foxglove WebSocket > that URL")
        if not args.now and not _wait_for_subscriber(server, args.settle, args.wait_timeout):
            say("no client subscribed in time")
            return 1
        sent, wall = _play(server, args.file, args.speed)
        drained = server.wait_drained(10.0)
        stats = server.stats()
    finally:
        server.close()
    say(
        f"played {sent} messages in {wall:.1f} s at speed {args.speed:g}; clients "
        f"{stats['clients_total']}, dropped {stats['clients_dropped']}"
        + ("" if drained else "; a client had not received everything when the server closed")
    )
    return 0


def _wait_for_subscriber(server: Any, settle: float, timeout: float | None) -> bool:
    say("waiting for a client to subscribe")
    end = None if timeout is None else time.monotonic() + timeout
    while not server.subscribed_topics():
        if end is not None and time.monotonic() > end:
            return False
        time.sleep(0.05)
    say(f"subscribed: {', '.join(sorted(server.subscribed_topics()))}; playing in {settle:g} s")
    time.sleep(max(0.0, settle))
    return True


def _play(server: Any, path: Path, speed: float) -> tuple[int, float]:
    """Every message in file order, each at its recorded time from the first (a message
    recorded earlier than one before it goes at once). (messages sent, wall seconds)."""
    from landerd.io.mcap_files import iter_raw

    start = time.monotonic()
    first: int | None = None
    latest = 0
    sent = 0
    for channel, message in iter_raw(path):
        if first is None:
            first = message.log_time
        latest = max(latest, message.log_time)
        due = start + (latest - first) / 1e9 / speed
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        while not server.publish(channel.topic, message.log_time, message.data):
            time.sleep(0.001)  # the server's inbox is full: a replay waits, it loses nothing
        sent += 1
    return sent, time.monotonic() - start
