"""VICON codec and receiver: the exact byte layout, and every bad datagram counted, never raised."""

from __future__ import annotations

import asyncio
import json
import math
import socket
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from landerd.config import ConfigError, ViconConfig, config_from_dict
from landerd.io.vicon import (
    MAX_DATAGRAM,
    MAX_OBJECTS,
    ViconDecodeError,
    ViconReceiver,
    decode_datagram,
    decode_json_pose,
    encode_frame,
    encode_json_pose,
    euler_from_vicon,
)
from landerd.types import euler_from_matrix, rotation_matrix

# ------------------------------------------------------------------------------ codec


def test_layout_is_the_documented_one() -> None:
    data = encode_frame(7, [("drone", (1.0, -2.0, 0.5), (0.1, -0.2, 3.0))])
    assert len(data) == 4 + 1 + 3 + 72
    assert struct.unpack_from("<IB", data, 0) == (7, 1)
    assert struct.unpack_from("<BH", data, 5) == (0, 72)
    name = data[8:32]
    assert name == b"drone" + b"\0" * 19
    values = struct.unpack_from("<6d", data, 32)
    assert values == (1000.0, -2000.0, 500.0, 0.1, -0.2, 3.0)  # millimetres, radians


def test_a_hand_packed_datagram_decodes() -> None:
    # Built with struct alone, as VICON Tracker sends it, with a non-object item in between.
    body = struct.pack("<IB", 123456, 3)
    body += struct.pack("<BH", 0, 72) + struct.pack("<24s6d", b"platform", 10, 20, 30, 0, 0, 1)
    body += struct.pack("<BH", 5, 4) + b"abcd"  # unknown item id: skipped by its size
    body += struct.pack("<BH", 0, 72) + struct.pack("<24s6d", b"drone", -1500, 0, 2500, 0, 0, 0)
    frame, objects = decode_datagram(body)
    assert frame == 123456
    assert [o[0] for o in objects] == ["platform", "drone"]
    np.testing.assert_allclose(objects[0][1], [0.01, 0.02, 0.03])
    np.testing.assert_allclose(objects[1][1], [-1.5, 0.0, 2.5])
    np.testing.assert_allclose(objects[0][2], [0, 0, 1])


names = st.text(
    alphabet=st.characters(min_codepoint=ord("a"), max_codepoint=ord("z")), min_size=1, max_size=24
)
finite = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(
    frame=st.integers(min_value=0, max_value=2**32 - 1),
    objects=st.lists(
        st.tuples(names, st.tuples(finite, finite, finite), st.tuples(finite, finite, finite)),
        max_size=MAX_OBJECTS,
    ),
)
def test_round_trip(frame: int, objects: list) -> None:
    data = encode_frame(frame, objects)
    assert len(data) <= MAX_DATAGRAM
    got_frame, got = decode_datagram(data)
    assert got_frame == frame
    assert [g[0] for g in got] == [o[0] for o in objects]
    for (_, pos, eul), (_, gpos, geul) in zip(objects, got, strict=True):
        np.testing.assert_allclose(gpos, pos, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(geul, eul)


def test_every_truncation_is_reported_as_truncated() -> None:
    data = encode_frame(1, [("drone", (1, 2, 3), (0, 0, 0)), ("platform", (0, 0, 0), (0, 0, 0))])
    for n in range(len(data)):
        with pytest.raises(ViconDecodeError) as info:
            decode_datagram(data[:n])
        assert info.value.reason == "truncated", n


def test_oversized_and_bad_items_are_specific_errors() -> None:
    with pytest.raises(ViconDecodeError) as info:
        decode_datagram(b"\0" * (MAX_DATAGRAM + 1))
    assert info.value.reason == "oversized"
    bad_size = struct.pack("<IB", 1, 1) + struct.pack("<BH", 0, 70) + b"\0" * 70
    with pytest.raises(ViconDecodeError) as info:
        decode_datagram(bad_size)
    assert info.value.reason == "bad_item"
    bad_name = struct.pack("<IB", 1, 1) + struct.pack("<BH", 0, 72)
    bad_name += struct.pack("<24s6d", b"\xff\xfe", 0, 0, 0, 0, 0, 0)
    with pytest.raises(ViconDecodeError) as info:
        decode_datagram(bad_name)
    assert info.value.reason == "bad_name"


def test_encoder_refuses_what_the_format_cannot_carry() -> None:
    with pytest.raises(ValueError, match="at most"):
        encode_frame(1, [(f"o{i}", (0, 0, 0), (0, 0, 0)) for i in range(MAX_OBJECTS + 1)])
    with pytest.raises(ValueError, match="bytes"):
        encode_frame(1, [("x" * 25, (0, 0, 0), (0, 0, 0))])


def test_rotating_axes_order_is_converted_to_ours() -> None:
    ax, ay, az = 0.3, -0.2, 1.1
    r = rotation_matrix(ax, 0, 0) @ rotation_matrix(0, ay, 0) @ rotation_matrix(0, 0, az)
    ours = euler_from_vicon(np.array([ax, ay, az]), "xyz_rotating")
    np.testing.assert_allclose(rotation_matrix(*ours), r, atol=1e-12)
    np.testing.assert_array_equal(
        euler_from_vicon(np.array([ax, ay, az]), "xyz_static"), [ax, ay, az]
    )


def test_json_pose_with_quaternion() -> None:
    euler = np.array([0.2, -0.1, 2.0])
    r = rotation_matrix(*euler)
    w = math.sqrt(1 + np.trace(r)) / 2
    q = [
        w,
        (r[2, 1] - r[1, 2]) / (4 * w),
        (r[0, 2] - r[2, 0]) / (4 * w),
        (r[1, 0] - r[0, 1]) / (4 * w),
    ]
    body = {"name": "drone", "position": [1, 2, 3], "quaternion": [float(v) for v in q]}
    pose = decode_json_pose(json.dumps(body).encode())
    np.testing.assert_allclose(pose.euler, euler_from_matrix(r), atol=1e-12)
    np.testing.assert_array_equal(pose.position, [1, 2, 3])
    for bad in (
        b'{"name": "drone"}',
        b'{"name": 3, "position": [0,0,0], "euler": [0,0,0]}',
        b'{"name": "d", "position": [0,0], "euler": [0,0,0]}',
        b'{"x": ',
        b"[1]",
    ):
        with pytest.raises(ViconDecodeError) as info:
            decode_json_pose(bad)
        assert info.value.reason == "bad_json", bad


# --------------------------------------------------------------------------- receiver


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def _cfg(**kw: object) -> ViconConfig:
    base = {"bind": "127.0.0.1", "port": 0, "obstacle_names": ["pole"], "obstacle_radii": [0.2]}
    base.update(kw)
    return config_from_dict(base, cls=ViconConfig)


async def _exchange(
    receiver: ViconReceiver, datagrams: list[bytes], source: str = "127.0.0.1"
) -> None:
    """Send over real loopback UDP and wait until the receiver has seen them all."""
    await receiver.start()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((source, 0))
        for d in datagrams:
            s.sendto(d, ("127.0.0.1", receiver.port))
    for _ in range(200):
        if receiver.datagrams >= len(datagrams):
            break
        await asyncio.sleep(0.005)
    receiver.close()
    assert receiver.datagrams == len(datagrams)


def test_receiver_maps_names_and_stamps_arrival_minus_latency() -> None:
    clock = Clock()
    seen: list[tuple[str, str]] = []
    rx = ViconReceiver(
        _cfg(latency=0.012),
        listener=lambda role, name, pose: seen.append((role, name)),
        clock=clock,
    )
    frame = encode_frame(
        10,
        [
            ("drone", (1, 2, 3), (0, 0, 0.5)),
            ("platform", (4, 5, 0.3), (0, 0, 0)),
            ("pole", (1, -1, 0), (0, 0, 0)),
        ],
    )
    asyncio.run(_exchange(rx, [frame]))
    assert rx.drone is not None and rx.platform is not None
    np.testing.assert_allclose(rx.drone.position, [1, 2, 3])
    assert rx.drone.t == pytest.approx(100.0 - 0.012)
    np.testing.assert_allclose(rx.platform.position, [4, 5, 0.3])
    (pole,) = rx.obstacles()
    np.testing.assert_allclose(pole.position, [1, -1])
    assert pole.radius == 0.2
    assert seen == [("drone", "drone"), ("platform", "platform"), ("obstacle", "pole")]
    assert rx.accepted_poses == 3 and sum(rx.dropped.values()) == 0


def test_receiver_drops_and_counts_every_kind_of_bad_data() -> None:
    good = encode_frame(1, [("drone", (1, 2, 3), (0, 0, 0))])
    nan = encode_frame(
        2, [("drone", (math.nan, 0, 0), (0, 0, 0)), ("platform", (0, 0, 0), (0, 0, 0))]
    )
    inf = encode_frame(3, [("drone", (0, 0, 0), (0, math.inf, 0))])
    unknown = encode_frame(4, [("stranger", (0, 0, 0), (0, 0, 0))])
    datagrams = [
        good,
        good[:20],  # truncated
        b"\0" * 1500,  # oversized
        nan,  # drone dropped, platform kept
        inf,
        unknown,
        encode_frame(1, [("drone", (9, 9, 9), (0, 0, 0))]),  # frame 1 again: out of order
        b'{"name": "drone", "position": [1, 2], "euler": [0, 0, 0]}',  # bad JSON pose
        b'{"name": "drone", "position": [7, 8, 9], "euler": [0, 0, 1], "age": 0.05}',
    ]
    rx = ViconReceiver(_cfg(), clock=Clock())
    asyncio.run(_exchange(rx, datagrams))
    d = rx.dropped
    assert (d["truncated"], d["oversized"], d["non_finite"], d["unknown_name"]) == (1, 1, 2, 1)
    assert (d["out_of_order"], d["bad_json"], d["not_allowed"]) == (1, 1, 0)
    assert rx.accepted_poses == 3  # good drone, the platform beside the NaN, the JSON pose
    np.testing.assert_allclose(rx.drone.position, [7, 8, 9])
    assert rx.drone.t == pytest.approx(100.0 - 0.05)
    assert rx.platform is not None
    assert rx.status()["dropped"]["truncated"] == 1


def test_receiver_allowlist() -> None:
    rx = ViconReceiver(_cfg(allowed_sources=["127.0.0.2"]), clock=Clock())
    asyncio.run(
        _exchange(rx, [encode_frame(1, [("drone", (0, 0, 0), (0, 0, 0))])], source="127.0.0.1")
    )
    assert rx.dropped["not_allowed"] == 1 and rx.drone is None
    rx = ViconReceiver(_cfg(allowed_sources=["127.0.0.2"]), clock=Clock())
    asyncio.run(
        _exchange(rx, [encode_frame(1, [("drone", (0, 0, 0), (0, 0, 0))])], source="127.0.0.2")
    )
    assert rx.drone is not None
    # [any]: every host, said explicitly (not an address named "any")
    rx = ViconReceiver(_cfg(allowed_sources=["any"]), clock=Clock())
    asyncio.run(
        _exchange(rx, [encode_frame(1, [("drone", (0, 0, 0), (0, 0, 0))])], source="127.0.0.3")
    )
    assert rx.drone is not None and rx.dropped["not_allowed"] == 0


def test_an_open_bind_needs_its_sources_listed_or_any_said() -> None:
    for bind in ("0.0.0.0", "192.168.1.20", "::", "vicon-net.local"):
        refusal = _cfg(bind=bind).unauthenticated()
        assert refusal is not None and repr(bind) in refusal and "[any]" in refusal
        assert _cfg(bind=bind, allowed_sources=["any"]).unauthenticated() is None
        assert _cfg(bind=bind, allowed_sources=["192.168.1.5"]).unauthenticated() is None
    for bind in ("127.0.0.1", "127.0.1.1", "::1", "localhost"):
        assert _cfg(bind=bind).unauthenticated() is None
    with pytest.raises(ConfigError, match=r"vicon\.allowed_sources: 'any' accepts every host"):
        config_from_dict({"vicon": {"allowed_sources": ["any", "10.0.0.1"]}})


def test_a_listener_that_raises_does_not_reach_the_loop() -> None:
    def bad(role: str, name: str, pose: object) -> None:
        raise RuntimeError("boom")

    rx = ViconReceiver(_cfg(), listener=bad, clock=Clock())
    asyncio.run(_exchange(rx, [encode_frame(1, [("drone", (0, 0, 0), (0, 0, 0))])] * 1))
    assert rx.listener_errors == 1 and rx.drone is not None


def test_random_bytes_never_raise() -> None:
    rng = np.random.default_rng(5)
    rx = ViconReceiver(_cfg(), clock=Clock())
    for _ in range(2000):
        n = int(rng.integers(0, 1200))
        data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        rx.datagram_received(data, ("127.0.0.1", 1))
    assert rx.datagrams == 2000
    assert rx.dropped["internal_error"] == 0


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_out_of_range_numbers_are_non_finite_poses_without_a_numpy_warning() -> None:
    # a quaternion whose norm overflows, a VICON double that is NaN: garbage the receiver counts
    # as non_finite, not a RuntimeWarning in the flying process's log
    huge = {"name": "drone", "position": [0, 0, 0], "quaternion": [1e200, 1e200, 0.0, 0.0]}
    assert np.all(np.isnan(decode_json_pose(json.dumps(huge).encode()).euler))
    raw = bytearray(encode_frame(1, [("drone", np.array([1.234, 0, 0]), np.zeros(3))]))
    at = raw.find(struct.pack("<d", 1234.0))  # x in millimetres
    raw[at : at + 8] = b"\xff" * 8  # a NaN with every bit set
    _, objects = decode_datagram(bytes(raw))
    assert not np.all(np.isfinite(objects[0][1]))


def test_config_checks_one_radius_per_obstacle() -> None:
    from landerd.config import ConfigError

    with pytest.raises(ConfigError, match="obstacle_radii"):
        config_from_dict({"vicon": {"obstacle_names": ["a", "b"], "obstacle_radii": [0.1]}})
    with pytest.raises(ConfigError, match="drone_name"):
        config_from_dict({"vicon": {"drone_name": "x" * 30}})


def test_a_vicon_frame_that_looks_like_json_is_still_decoded() -> None:
    frame = 0x227B  # little-endian bytes start with '{"'
    data = encode_frame(frame, [("drone", (1, 1, 1), (0, 0, 0))])
    assert data[:2] == b'{"'
    rx = ViconReceiver(_cfg(), clock=Clock())
    rx.datagram_received(data, ("127.0.0.1", 1))
    assert rx.drone is not None and sum(rx.dropped.values()) == 0


def test_json_pose_round_trip() -> None:
    pose = decode_json_pose(encode_json_pose("platform", (1.5, -2, 0.25), (0, 0.1, -3), age=0.02))
    assert pose.name == "platform" and pose.age == 0.02
    np.testing.assert_array_equal(pose.position, [1.5, -2, 0.25])
    np.testing.assert_array_equal(pose.euler, [0, 0.1, -3])


def test_a_frame_split_over_two_datagrams_is_accepted() -> None:
    # More objects than fit in 1024 bytes: Tracker sends the same frame number twice.
    rx = ViconReceiver(_cfg(), clock=Clock())
    rx.datagram_received(encode_frame(5000, [("drone", (1, 0, 0), (0, 0, 0))]), ("127.0.0.1", 1))
    rx.datagram_received(encode_frame(5000, [("platform", (2, 0, 0), (0, 0, 0))]), ("127.0.0.1", 1))
    assert rx.drone is not None and rx.platform is not None
    rx.datagram_received(encode_frame(4999, [("drone", (9, 0, 0), (0, 0, 0))]), ("127.0.0.1", 1))
    assert rx.dropped["out_of_order"] == 1 and rx.drone.position[0] == 1
    rx.datagram_received(encode_frame(3, [("drone", (5, 0, 0), (0, 0, 0))]), ("127.0.0.1", 1))
    assert rx.drone.position[0] == 5  # far behind: VICON restarted, accepted
