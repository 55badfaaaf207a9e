"""What reaches ArduPilot's EKF: the real daemon process, a loopback VICON sender that mixes
malformed, spoofed and jumping datagrams into a good stream, and the pymavlink autopilot peer.

No ODOMETRY may differ from the true pose by more than 1 cm, and the counters must say what
was dropped and why (the receiver's by decoding, the odometry gate's by plausibility).
"""

from __future__ import annotations

import json
import math
import random
import socket
import time
from pathlib import Path

import numpy as np
import pytest

from landerd.bench.daemon import hovering_poses, loopback_daemon
from landerd.cli.ctl import format_status
from landerd.io.frames import quaternion_ned_from_enu_euler
from landerd.io.vicon import encode_frame, encode_json_pose

pytestmark = pytest.mark.slow

DRONE = np.array([1.0, 2.0, 0.05])  # world ENU, m: on the ground
EULER = np.array([0.0, 0.0, 0.3])
RATE = 100.0  # Hz of the good stream
SECONDS = 3.0


def _bad(kind: str, frame: int, rng: random.Random) -> bytes:
    """One datagram of each kind the peer mixes in (all of them about the drone)."""
    good = encode_frame(frame, [("drone", DRONE, EULER)])
    jump = DRONE + np.array([-40.0, 50.0, 9.0])  # the NED (-40, 50, -9) m... and more
    return {
        "truncated": good[: rng.randrange(1, len(good))],
        "nan": encode_frame(frame, [("drone", (math.nan, 2.0, 0.05), EULER)]),
        "noise": bytes(rng.randrange(1, 256) for _ in range(rng.randrange(6, 120))),
        "bad_json": b'{"name": "drone", "position": [1, 2], "euler": [0, 0, 0]}',
        # decodable, finite, in order: only plausibility can tell these from the truth
        "jump_50m_json": encode_json_pose("drone", jump, EULER),
        "jump_5m_vicon": encode_frame(frame, [("drone", DRONE + np.array([5.0, 0.0, 0.0]), EULER)]),
        "jump_0.5m_json": encode_json_pose("drone", DRONE + np.array([0.0, 0.5, 0.0]), EULER),
        "flipped": encode_json_pose("drone", DRONE, EULER + np.array([math.pi, 0.0, 0.0])),
        "old_json": encode_json_pose("drone", DRONE + np.array([0.3, 0.0, 0.0]), EULER, age=0.5),
    }[kind]


# what each kind must be counted as: (status section, reason)
COUNTED_AS = {
    "truncated": ("vicon", "truncated"),
    "nan": ("vicon", "non_finite"),
    "bad_json": ("vicon", "bad_json"),
    "jump_50m_json": ("odometry", "outlier"),
    "jump_5m_vicon": ("odometry", "outlier"),
    "jump_0.5m_json": ("odometry", "outlier"),
    "flipped": ("odometry", "outlier"),
    "old_json": ("odometry", "stale"),
}


def test_no_implausible_pose_reaches_the_autopilot(tmp_path: Path) -> None:
    with loopback_daemon(
        tmp_path, poses=hovering_poses(drone=tuple(DRONE), drone_euler=tuple(EULER))
    ) as (
        daemon,
        ap,
        sender,
    ):
        sender.paused = True  # from here on this test is the VICON host
        port = daemon.request("status")["vicon"]["port"]
        before = daemon.request("status")
        rng = random.Random(12)
        kinds = [*COUNTED_AS, "noise"]
        sent = dict.fromkeys(kinds, 0)
        frame = 1_000_000  # past the sender's frame numbers: in order
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            t0 = time.monotonic()
            for k in range(int(SECONDS * RATE)):
                due = t0 + k / RATE
                time.sleep(max(0.0, due - time.monotonic()))
                frame += 1
                s.sendto(encode_frame(frame, [("drone", DRONE, EULER)]), ("127.0.0.1", port))
                if k % 2 == 0:  # a bad one 5 ms after every other good one
                    time.sleep(max(0.0, due + 0.5 / RATE - time.monotonic()))
                    kind = kinds[(k // 2) % len(kinds)]
                    s.sendto(_bad(kind, frame, rng), ("127.0.0.1", port))
                    sent[kind] += 1
        time.sleep(0.3)
        after = daemon.request("status")
        odometry = ap.messages("ODOMETRY")

    # the receiver saw every datagram (loopback loses none at this rate)
    good = int(SECONDS * RATE)
    assert after["vicon"]["datagrams"] - before["vicon"]["datagrams"] == good + sum(sent.values())

    # every ODOMETRY the autopilot got since the daemon started is the true pose
    assert len(odometry) > 30 * SECONDS
    ned = np.array([[r.msg.x, r.msg.y, r.msg.z] for r in odometry])
    truth = np.array([DRONE[1], DRONE[0], -DRONE[2]])
    worst = float(np.abs(ned - truth).max())
    assert worst <= 0.01, f"an ODOMETRY {worst:.3f} m off the true pose"
    q = quaternion_ned_from_enu_euler(EULER)
    for r in odometry:
        assert min(np.abs(np.array(r.msg.q) - q).max(), np.abs(np.array(r.msg.q) + q).max()) < 1e-6

    # ... and the counters say what was dropped, kind by kind
    def delta(section: str, reason: str) -> int:
        return after[section][reason] - before[section].get(reason, 0)

    by_reason: dict[tuple[str, str], int] = {}
    for kind, where in COUNTED_AS.items():
        by_reason[where] = by_reason.get(where, 0) + sent[kind]
    for (section, reason), n in by_reason.items():
        if section == "vicon":
            n_seen = after["vicon"]["dropped"][reason] - before["vicon"]["dropped"][reason]
            assert n_seen >= n, (reason, n_seen, n, after["vicon"]["dropped"])
        else:
            assert delta("odometry", reason) == n, (reason, after["odometry"], sent)
    # noise is dropped by the receiver under one reason or another, never forwarded
    dropped = sum(after["vicon"]["dropped"].values()) - sum(before["vicon"]["dropped"].values())
    assert dropped == sum(sent[k] for k in ("truncated", "nan", "bad_json", "noise"))
    assert after["odometry"]["reset"] == 0  # the good stream was never given up
    # more than ten a second kept from the EKF is a warning event, not only a counter
    assert after["counters"].get("odometry_gate_burst", 0) >= 1
    assert json.dumps(after["odometry"])  # plain data for `landerd status --json`
    assert f"outlier {after['odometry']['outlier']}" in format_status(after)  # and for a human
