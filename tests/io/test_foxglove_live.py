"""The Foxglove live view: a real server on loopback, real WebSocket clients speaking Foxglove's
protocol (websockets), real MCAP files from the recorder, and ``landerd log play`` as a process.
"""

from __future__ import annotations

import contextlib
import json
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import structlog
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from landerd.config import FoxgloveConfig
from landerd.io import flight_topics as ft
from landerd.io.foxglove_client import FoxgloveWatcher
from landerd.io.foxglove_live import FoxgloveServer, flight_server, parse_address
from landerd.io.mcap_files import iter_raw
from landerd.io.recorder import Recorder
from landerd.types import Pose
from tests.io.test_recorder import _cfg, make_step

EPOCH = 1.7e9  # clock offset of the recorded test flights: log times in 2023


@pytest.fixture
def server():
    srv = flight_server(FoxgloveConfig(enabled=True, port=0)).start()
    yield srv
    srv.close()


def _record_flight(path: Path, ticks: int = 30, sinks: tuple = ()) -> Path:
    """A flight as the daemon records it: steps at 10 Hz, drone poses at 100 Hz."""
    with Recorder(_cfg(path.parent), path=path, clock_offset=EPOCH, sinks=sinks) as rec:
        for k in range(ticks):
            result, obs = make_step(100.0 + 0.1 * k, k)
            rec.record_step(result, obs)
            for j in range(10):
                pose = Pose(100.0 + 0.1 * k + 0.01 * j, obs.drone.position, obs.drone.euler)
                rec.record_pose("drone", pose)
            time.sleep(0.002)  # the writer thread streams as the flight goes
    return path


def _file_messages(path: Path, topics: set[str]) -> list[tuple[str, int, bytes]]:
    return [(c.topic, m.log_time, m.data) for c, m in iter_raw(path) if c.topic in topics]


def test_address_parsing() -> None:
    assert parse_address("8766") == ("127.0.0.1", 8766)
    assert parse_address("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_address("localhost:0") == ("localhost", 0)
    assert parse_address("[::1]:8765") == ("::1", 8765)
    for bad in ("port", "1.2.3.4:70000", "host:x"):
        with pytest.raises(ValueError):
            parse_address(bad)


def test_channels_are_the_flight_files_topics_and_schemas(server: FoxgloveServer) -> None:
    with FoxgloveWatcher(server.url, topics=()) as w:
        assert w.wait_for(lambda: set(ft.TOPICS) <= set(w.channels), 5.0)
        assert w.subprotocol == "foxglove.sdk.v1"
        assert w.server_info is not None and w.server_info["capabilities"] == []
        for topic, name in ft.TOPICS.items():
            ch = w.channels[topic]
            assert (ch["encoding"], ch["schemaEncoding"], ch["schemaName"]) == (
                "json",
                "jsonschema",
                name,
            )
            assert json.loads(ch["schema"]) == ft.SCHEMAS[name]


def test_the_former_subprotocol_is_accepted_and_none_is_refused(server: FoxgloveServer) -> None:
    with connect(server.url, subprotocols=["foxglove.websocket.v1"]) as ws:
        assert ws.subprotocol == "foxglove.websocket.v1"
        assert json.loads(ws.recv(timeout=5))["op"] == "serverInfo"
        assert json.loads(ws.recv(timeout=5))["op"] == "advertise"
    with pytest.raises(InvalidStatus) as exc:
        connect(server.url, subprotocols=["chat"])
    assert exc.value.response.status_code == 400


def test_the_recorder_streams_the_same_bytes_it_writes(server: FoxgloveServer, tmp_path) -> None:
    """The live view is a sink of the recorder: every message of a subscribed topic, as
    written to the file (the same bytes, the same log time), including topics first seen
    during the flight (advertised when they appear)."""
    with FoxgloveWatcher(server.url) as w:
        # the server has the subscriptions (not only the client its advertisement)
        assert w.wait_for(lambda: set(ft.TOPICS) <= server.subscribed_topics(), 5.0)
        path = _record_flight(tmp_path / "f.mcap", ticks=20, sinks=(server.publish,))
        fixed = set(ft.TOPICS)
        want = _file_messages(path, fixed)
        assert len(want) >= 20 * 5  # step, tf, horizon, platform prediction, scene (+ log)
        assert w.wait_for(
            lambda: len([m for m in w.received() if m.topic in fixed]) >= len(want), 10
        )
        got = [(m.topic, m.log_time, m.data) for m in w.received() if m.topic in fixed]
        assert got == want
        assert "/vicon/drone" in w.channels  # a topic that appeared mid-flight, advertised
        assert w.channels["/vicon/drone"]["schemaName"] == "landerd.Pose"
        assert w.counts["/vicon/drone"] > 0


def test_a_client_that_stops_reading_is_dropped_counted_and_logged_once(tmp_path) -> None:
    srv = FoxgloveServer(port=0, schema_of=lambda t: ("X", '{"type": "object"}'), backlog=200)
    srv.add_channel("/big", "X", '{"type": "object"}')
    with (
        srv,
        FoxgloveWatcher(srv.url, ["/big"]) as good,
        structlog.testing.capture_logs() as logs,
        contextlib.ExitStack() as stack,
    ):
        # websockets' sync client stops reading the socket once 2 frames wait unread
        stuck = stack.enter_context(
            connect(srv.url, subprotocols=["foxglove.sdk.v1"], max_queue=2, max_size=None)
        )
        stuck.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        json.loads(stuck.recv(timeout=5))
        channel = json.loads(stuck.recv(timeout=5))["channels"][0]["id"]
        stuck.send(
            json.dumps({"op": "subscribe", "subscriptions": [{"id": 9, "channelId": channel}]})
        )
        assert good.wait_for(
            lambda: len(srv.subscribed_topics()) == 1 and srv.stats()["clients"] == 2, 5
        )
        time.sleep(0.2)  # the stuck client's subscription is in
        payload = json.dumps({"x": "y" * 20000}).encode()
        n = 1500  # 30 MB: far beyond every socket buffer and the 200-message backlog
        for i in range(n):
            assert srv.publish("/big", i, payload)  # never waits, never refuses
            if i % 10 == 0:
                time.sleep(0.003)
        assert good.wait_for(lambda: good.counts["/big"] == n, 20)
        assert [m.log_time for m in good.received("/big")] == list(range(n))
        stats = srv.stats()
        assert stats["clients_dropped"] == 1 and stats["clients"] == 1  # aborted, gone
        drops = [e for e in logs if e["event"] == "foxglove_client_dropped"]
        assert len(drops) == 1


def test_nothing_a_client_sends_is_accepted_but_subscriptions(server: FoxgloveServer) -> None:
    refused = [
        {
            "op": "advertise",
            "channels": [{"id": 1, "topic": "/cmd", "encoding": "json", "schemaName": "x"}],
        },
        {"op": "setParameters", "parameters": [{"name": "mission.hold_altitude", "value": 5}]},
        {"op": "getParameters", "parameterNames": []},
        {"op": "subscribeParameterUpdates", "parameterNames": []},
        {"op": "subscribeConnectionGraph"},
        {"op": "fetchAsset", "uri": "file:///etc/passwd", "requestId": 1},
        b"\x01\x01\x00\x00\x00{}",  # client message data
        b"\x02\x01\x00\x00\x00\x01\x00\x00\x00\x04\x00\x00\x00json{}",  # service call request
    ]
    with FoxgloveWatcher(server.url, ["/tf"]) as w:
        assert w.wait_for(lambda: "/tf" in w.channels, 5)
        for message in refused:
            w.send(message)
        w.send({"op": "subscribe", "subscriptions": [{"id": 50, "channelId": 999}]})
        assert w.wait_for(lambda: len(w.statuses) == len(refused) + 1, 5)
        assert all(s["level"] == 2 for s in w.statuses)
        assert all("read-only" in s["message"] for s in w.statuses[: len(refused)])
        assert "no channel 999" in w.statuses[-1]["message"]
        assert server.stats()["refused_requests"] == len(refused)
        # still connected and served
        server.publish("/tf", 5, b"{}")
        assert w.wait_for(lambda: w.counts["/tf"] == 1, 5)
        assert w.closed is None


def test_clients_beyond_max_clients_are_refused() -> None:
    srv = FoxgloveServer(port=0, max_clients=1).start()
    try:
        with FoxgloveWatcher(srv.url):
            with pytest.raises(InvalidStatus) as exc:
                connect(srv.url, subprotocols=["foxglove.sdk.v1"])
            assert exc.value.response.status_code == 503
        assert srv.stats()["clients_refused"] == 1
    finally:
        srv.close()


def test_a_port_in_use_is_an_oserror_not_a_hang() -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        srv = FoxgloveServer(port=taken.getsockname()[1])
        with pytest.raises(OSError, match=r"address already in use|Errno 98"):
            srv.start()


# ------------------------------------------------------------------------- log play


def test_log_play_delivers_every_subscribed_message_in_order_and_ends(tmp_path) -> None:
    path = _record_flight(tmp_path / "flight.mcap", ticks=30)
    topics = {"/tf", "/horizon"}
    want = _file_messages(path, topics)
    assert len(want) == 60
    speed = 4.0
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "landerd.cli",
            "log",
            "play",
            str(path),
            "--foxglove",
            "127.0.0.1:0",
            "--speed",
            str(speed),
            "--settle",
            "0.2",
        ],
        stderr=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        url = None
        for line in proc.stderr:
            m = re.search(r"serving (ws://\S+):", line)
            if m:
                url = m.group(1)
                break
        assert url is not None
        with FoxgloveWatcher(url, topics) as w:
            assert proc.wait(30) == 0  # it ends by itself
            assert w.wait_for(lambda: w.closed is not None, 5)
        rest = proc.stderr.read()
    finally:
        proc.kill()
        proc.wait()
    got = w.received()
    assert [(m.topic, m.log_time, m.data) for m in got] == want
    assert "played 451 messages" in rest  # all of them, subscribed or not
    # at its own pace: the recorded 2.9 s of steps arrive over 2.9 s / speed, not at once
    recorded = (want[-1][1] - want[0][1]) / 1e9
    assert got[-1].arrival - got[0].arrival >= 0.8 * recorded / speed


def test_log_play_refuses_what_is_not_mcap(tmp_path) -> None:
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"not mcap at all")
    out = subprocess.run(
        [sys.executable, "-m", "landerd.cli", "log", "play", str(bad), "--now"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert out.returncode == 2 and "not an MCAP file" in out.stderr
