"""``landerd run --foxglove``: the daemon as a real process against its loopback peers, watched
by real WebSocket clients speaking Foxglove's protocol."""

from __future__ import annotations

import itertools
import json
import socket
import statistics
import time
from pathlib import Path

import jsonschema
import pytest

from landerd.bench.daemon import loopback_daemon
from landerd.io import flight_topics as ft
from landerd.io.foxglove_client import FoxgloveWatcher
from landerd.report.layout import check_layout, load_layout

pytestmark = pytest.mark.slow

RATE = 10.0


def test_a_live_flight_streams_the_recorded_topics_at_the_tick_rate(tmp_path: Path) -> None:
    overrides = {"daemon.rate_hz": RATE, "foxglove.enabled": True, "foxglove.port": 0}
    with loopback_daemon(tmp_path, overrides=overrides) as (daemon, ap, _):
        live = daemon.request("status")["foxglove"]
        assert live["url"].startswith("ws://127.0.0.1:") and live["error"] is None
        with (
            FoxgloveWatcher(live["url"], ["/tf", "/horizon"]) as w,
            FoxgloveWatcher(live["url"], topics=None) as everything,
        ):
            assert w.wait_for(lambda: set(ft.TOPICS) <= set(w.channels), 10)
            assert w.subprotocol == "foxglove.sdk.v1"

            # Read-only: what would command or reconfigure is refused, and reaches nothing.
            w.send({"op": "setParameters", "parameters": [{"name": "arm", "value": True}]})
            w.send(
                {
                    "op": "advertise",
                    "channels": [{"id": 1, "topic": "/cmd", "encoding": "json", "schemaName": "x"}],
                }
            )
            w.send(b"\x01\x01\x00\x00\x00" + json.dumps({"cmd": "arm"}).encode())
            assert w.wait_for(lambda: len(w.statuses) == 3, 5)
            time.sleep(0.5)
            status = daemon.request("status")
            assert status["phase"] == "IDLE" and not status["commanding"]
            m = ap.mavlink
            commanding = (m.MAV_CMD_COMPONENT_ARM_DISARM, m.MAV_CMD_DO_SET_MODE)
            assert [c for _, c, _ in ap.commands if c in commanding] == []
            assert ap.mode_changes == [] and not ap.armed

            assert daemon.request("arm")["ok"]  # commands go through the control socket
            start = time.monotonic()
            assert w.wait_for(lambda: w.counts["/horizon"] >= 30 and w.counts["/tf"] >= 30, 20)
            time.sleep(max(0.0, 3.0 - (time.monotonic() - start)))
            tf, horizon = w.received("/tf"), w.received("/horizon")

            # at the tick rate: one of each per tick, stamped a period apart
            for msgs in (tf, horizon):
                periods = [(b.log_time - a.log_time) / 1e9 for a, b in itertools.pairwise(msgs)]
                assert statistics.median(periods) == pytest.approx(1.0 / RATE, rel=0.1)
                assert all(p > 0 for p in periods)
            # every payload validates against the schema its channel advertised
            for topic, msgs in (("/tf", tf), ("/horizon", horizon)):
                schema = json.loads(w.channels[topic]["schema"])
                for m in msgs:
                    jsonschema.validate(json.loads(m.data), schema)
            last = json.loads(tf[-1].data)
            assert (last["parent_frame_id"], last["child_frame_id"]) == ("world", "drone")
            plan = json.loads(horizon[-1].data)
            assert plan["frame_id"] == "world" and len(plan["poses"]) == 11  # N + 1 stages

            # the shipped layout reads only what is streamed, in frames that are published
            assert everything.wait_for(lambda: everything.counts["/scene"] > 0, 10)
            frames = {"world", "drone"}
            for m in everything.received("/tf"):
                tf_msg = json.loads(m.data)
                frames |= {tf_msg["parent_frame_id"], tf_msg["child_frame_id"]}
            assert check_layout(load_layout(), set(everything.channels), frames) == []
        stats = daemon.request("status")["foxglove"]
        assert stats["clients_total"] == 2 and stats["clients_dropped"] == 0
        assert stats["refused_requests"] == 3


def test_a_port_in_use_is_counted_and_the_daemon_flies_on(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        overrides = {"foxglove.enabled": True, "foxglove.port": taken.getsockname()[1]}
        with loopback_daemon(tmp_path, overrides=overrides) as (daemon, _, _):
            status = daemon.request("status")
            assert status["foxglove"] is None
            assert status["counters"]["foxglove_failed"] == 1
            assert status["ready"]
            assert daemon.request("arm")["ok"]
