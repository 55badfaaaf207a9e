"""Fuzz inputs for the parsers that face the outside world, and the checks run on each.

Parsers (the keys of :data:`TARGETS`):

* ``vicon``: :func:`landerd.io.vicon.decode_datagram`, then the whole receiver
  (:meth:`ViconReceiver.datagram_received`) on the same bytes;
* ``json_pose``: :func:`landerd.io.vicon.decode_json_pose`, then the receiver;
* ``control``: one control-socket request line through :meth:`ControlServer.answer` and the
  reply's encoding as the server writes it.

Each generator takes a :class:`random.Random` and returns one input. The hypothesis tests
(tests/fuzz) draw that ``Random`` from hypothesis, so CI and ``landerd bench fuzz`` run the very
same generators; the bench just runs many more. A check returns the outcome: ``"accepted"`` or
``"rejected:<reason>"``; anything it raises is a bug (an exception out of a parser, a receiver
that counted an ``internal_error``, a reply that cannot be written).
"""

from __future__ import annotations

import json
import math
import random
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from landerd.config import ViconConfig
from landerd.io.control import MAX_LINE, ControlServer
from landerd.io.jsonable import to_jsonable
from landerd.io.vicon import (
    MAX_DATAGRAM,
    MAX_OBJECTS,
    ViconDecodeError,
    ViconReceiver,
    decode_datagram,
    decode_json_pose,
    encode_frame,
)

Generator = Callable[[random.Random], bytes]

_NAMES = ("drone", "platform", "obstacle1", "", "x" * 24, "drône", "drone\0junk")
_SPECIAL_FLOATS = (
    0.0,
    -0.0,
    1.0,
    -1.0,
    1e-308,
    1e308,
    -1e308,
    math.inf,
    -math.inf,
    math.nan,
    3.4e38,
    2.0**53,
)


def _float(rng: random.Random) -> float:
    r = rng.random()
    if r < 0.3:
        return rng.choice(_SPECIAL_FLOATS)
    if r < 0.6:
        return rng.uniform(-10.0, 10.0)
    return struct.unpack("<d", rng.randbytes(8))[0]  # any bit pattern, NaN payloads included


def _name(rng: random.Random) -> str:
    if rng.random() < 0.7:
        return rng.choice(_NAMES[:3])
    return "".join(chr(rng.randrange(1, 0x3000)) for _ in range(rng.randrange(1, 8)))[:8]


# ------------------------------------------------------------------------ VICON datagrams


def vicon_random_bytes(rng: random.Random) -> bytes:
    return rng.randbytes(rng.choice((0, 1, 4, 5, 8, rng.randrange(0, MAX_DATAGRAM + 200))))


def vicon_valid_frame(rng: random.Random) -> bytes:
    """A well-formed frame; poses may still be NaN/inf and names unknown."""
    n = rng.randrange(0, MAX_OBJECTS + 1)
    objects = []
    for _ in range(n):
        name = _name(rng)
        raw = name.encode()
        if not raw or len(raw) > 24 or "\0" in name:
            name = "drone"
        objects.append(
            (name, [_float(rng) / 1000.0 for _ in range(3)], [_float(rng) for _ in range(3)])
        )
    return encode_frame(rng.randrange(0, 2**32), objects)


def vicon_mutated_frame(rng: random.Random) -> bytes:
    """A valid frame broken one way: truncated, bytes flipped, counts or sizes lied about."""
    data = bytearray(vicon_valid_frame(rng))
    how = rng.randrange(6)
    if how == 0 and data:
        del data[rng.randrange(len(data)) :]
    elif how == 1 and data:
        for _ in range(rng.randrange(1, 8)):
            data[rng.randrange(len(data))] = rng.randrange(256)
    elif how == 2 and len(data) >= 5:
        data[4] = rng.randrange(256)  # items in block
    elif how == 3 and len(data) >= 8:
        struct.pack_into("<H", data, 6, rng.randrange(65536))  # first item's data size
    elif how == 4:
        data += rng.randbytes(rng.randrange(1, 400))  # trailing junk (maybe oversized)
    else:  # a non-object item of any size inserted first
        size = rng.randrange(0, 200)
        item = struct.pack("<BH", rng.randrange(1, 256), size) + rng.randbytes(size)
        if len(data) >= 5:
            data[4] = (data[4] + 1) % 256
            data[5:5] = item
    return bytes(data)


def vicon_bad_names(rng: random.Random) -> bytes:
    """Objects whose 24-byte name field is not UTF-8, empty, or unterminated."""
    n = rng.randrange(1, 4)
    parts = [struct.pack("<IB", rng.randrange(2**32), n)]
    for _ in range(n):
        raw = rng.choice((rng.randbytes(24), b"\0" * 24, b"\xff\xfe" + b"\0" * 22, b"a" * 24))
        parts.append(
            struct.pack("<BH", 0, 72) + raw + struct.pack("<6d", *(_float(rng) for _ in range(6)))
        )
    return b"".join(parts)


# --------------------------------------------------------------------- JSON pose datagrams


def _json_value(rng: random.Random, depth: int = 0) -> Any:
    r = rng.random()
    if depth > 3 or r < 0.5:
        return rng.choice(
            (
                None,
                True,
                False,
                rng.randrange(-(10**6), 10**6),
                _float(rng),
                10 ** rng.randrange(300, 400),  # overflows a float
                "",
                "drone",
                "\ud800",  # a lone surrogate
            )
        )
    if r < 0.75:
        return [_json_value(rng, depth + 1) for _ in range(rng.randrange(0, 5))]
    return {
        rng.choice(("name", "position", "euler", "quaternion", "age", "x")): _json_value(
            rng, depth + 1
        )
        for _ in range(rng.randrange(0, 4))
    }


def _dumps(value: Any) -> bytes:
    return json.dumps(value, separators=(",", ":")).encode("utf-8", "surrogatepass")


def json_random_bytes(rng: random.Random) -> bytes:
    return b'{"' + rng.randbytes(rng.randrange(0, MAX_DATAGRAM + 50))


def json_structured(rng: random.Random) -> bytes:
    """A pose object whose fields may each be missing, mistyped, wrong-sized or absurd."""
    body: dict[str, Any] = {}
    if rng.random() < 0.9:
        body["name"] = rng.choice((_name(rng), _json_value(rng)))
    if rng.random() < 0.9:
        body["position"] = (
            [_float(rng) for _ in range(3)] if rng.random() < 0.6 else _json_value(rng)
        )
    key = rng.choice(("euler", "quaternion", "neither"))
    if key != "neither":
        n = 3 if key == "euler" else 4
        body[key] = (
            [_float(rng) for _ in range(rng.choice((n, n, n - 1, n + 1)))]
            if rng.random() < 0.7
            else _json_value(rng)
        )
    if rng.random() < 0.4:
        body["age"] = rng.choice((_float(rng), _json_value(rng), -1, 9.99, 10))
    if rng.random() < 0.2:
        body[rng.choice(("x", "name2", ""))] = _json_value(rng)
    return _dumps(body)


def json_mutated(rng: random.Random) -> bytes:
    """A valid pose with a few bytes changed or cut."""
    data = bytearray(
        _dumps({"name": "drone", "position": [1.0, 2.0, 0.5], "euler": [0.1, 0.0, 1.0]})
    )
    for _ in range(rng.randrange(1, 4)):
        i = rng.randrange(2, len(data))
        if rng.random() < 0.5:
            data[i] = rng.randrange(256)
        else:
            del data[i:]
            break
    return bytes(data)


def json_deep(rng: random.Random) -> bytes:
    """Deep nesting and huge literals: the stdlib parser's own limits (recursion, digits)."""
    kind = rng.randrange(3)
    if kind == 0:
        depth = rng.randrange(1, MAX_DATAGRAM // 2)
        return b'{"' + b"a" * 0 + b'position":' + b"[" * depth + b"]" * rng.randrange(depth + 1)
    if kind == 1:
        return (
            b'{"name":"drone","position":['
            + b"9" * rng.randrange(300, 1000)
            + b',0,0],"euler":[0,0,0]}'
        )
    return rng.choice(
        (
            b'{"name":"drone","position":[NaN,Infinity,-Infinity],"euler":[0,0,0]}',
            b'{"name":"drone","position":[1e999,0,0],"euler":[0,0,0]}',
            b'{"name":"drone","position":[0,0,0],"quaternion":[0,0,0,0]}',
            b'{"name":"drone","position":[0,0,0],"quaternion":[1e308,1e308,1e308,1e308]}',
            b'{"name":"drone","position":[0,0,0],"euler":[0,0,0],"age":NaN}',
            b'{"name":"drone","name":"platform","position":[0,0,0],"euler":[0,0,0]}',
        )
    )


# ---------------------------------------------------------------- control-socket requests

_CMDS = ("arm", "land", "abort", "status", "", "ARM", "fly-away", "status ", None, 1, [], {})


def control_random_bytes(rng: random.Random) -> bytes:
    return rng.randbytes(rng.randrange(0, 200)).replace(b"\n", b" ") + b"\n"


def control_structured(rng: random.Random) -> bytes:
    """A request object: known and unknown commands, arguments of every JSON type."""
    if rng.random() < 0.1:
        return _dumps(_json_value(rng)) + b"\n"
    body: dict[str, Any] = {}
    if rng.random() < 0.9:
        body["cmd"] = rng.choice(_CMDS)
    for _ in range(rng.randrange(0, 4)):
        body[rng.choice(("json", "force", "cmd2", "x" * 50, ""))] = _json_value(rng)
    return _dumps(body) + b"\n"


def control_deep(rng: random.Random) -> bytes:
    """Within the line limit: deep nesting, long digit strings, odd encodings, NaN."""
    kind = rng.randrange(5)
    if kind == 0:
        depth = rng.randrange(1, MAX_LINE // 2)
        return b'{"cmd":"status","x":' + b"[" * depth + b"]" * depth + b"}\n"
    if kind == 4:  # a deep value as the command itself (echoed in the error reply)
        depth = rng.randrange(1, MAX_LINE // 2)
        return b'{"cmd":' + b"[" * depth + b"]" * depth + b"}\n"
    if kind == 1:
        return b'{"cmd":"status","x":' + b"9" * rng.randrange(1000, MAX_LINE - 40) + b"}\n"
    if kind == 2:
        return rng.choice(("\ufeff", "\u2028", "")).encode() + b'{"cmd":"status"}\n'
    return rng.choice(
        (
            b'{"cmd":"status","x":NaN}\n',
            b'{"cmd":"status","x":1e999}\n',
            b'{"cmd":"arm","cmd":"status"}\n',
            b'"status"\n',
            b"null\n",
            b'{"cmd":"\xff"}\n',
        )
    )


# ------------------------------------------------------------------------------ checks


class _Receiver:
    """A receiver on no socket, fed directly; counts by reason."""

    def __init__(self) -> None:
        self.receiver = ViconReceiver(
            ViconConfig(obstacle_names=("obstacle1",), obstacle_radii=(0.2,))
        )

    def feed(self, data: bytes) -> None:
        before = dict(self.receiver.dropped)
        self.receiver.datagram_received(data, ("127.0.0.1", 51001))
        if self.receiver.dropped["internal_error"] != before.get("internal_error", 0):
            raise AssertionError(f"receiver counted an internal_error on {data[:80]!r}")


def check_vicon(data: bytes, receiver: _Receiver) -> str:
    try:
        decode_datagram(data)
        outcome = "accepted"
    except ViconDecodeError as exc:
        outcome = f"rejected:{exc.reason}"
    receiver.feed(data)
    return outcome


def check_json_pose(data: bytes, receiver: _Receiver) -> str:
    try:
        pose = decode_json_pose(data)
        finite = all(math.isfinite(v) for v in (*pose.position, *pose.euler))
        outcome = "accepted" if finite else "rejected:non_finite"
    except ViconDecodeError as exc:
        outcome = f"rejected:{exc.reason}"
    receiver.feed(data)
    return outcome


def _control_handler(cmd: str, args: dict[str, Any]) -> dict[str, Any]:
    """Answers as the daemon does when it is not ready: status yes, commands refused."""
    if cmd == "status":
        return {"phase": "IDLE", "ready": False}
    return {"ok": False, "error": "not ready: waiting for the autopilot link and poses"}


_CONTROL_REASONS = (
    ("bad JSON", "bad_json"),
    ("a request is a JSON object", "not_object"),
    ("unknown command", "unknown_command"),
    ("not ready", "refused"),
    ("internal error", "internal_error"),
)


async def check_control(line: bytes, server: ControlServer) -> str:
    reply = await server.answer(line)
    if not isinstance(reply, dict) or not isinstance(reply.get("ok"), bool):
        raise AssertionError(f"reply without a boolean ok: {reply!r}")
    # written exactly as the server writes it: must encode
    json.dumps(to_jsonable(reply), separators=(",", ":"), allow_nan=False)
    if reply["ok"]:
        return "accepted"
    error = str(reply.get("error", ""))
    for prefix, reason in _CONTROL_REASONS:
        if error.startswith(prefix):
            if reason == "internal_error":
                raise AssertionError(f"server reported an internal error: {error}")
            return f"rejected:{reason}"
    raise AssertionError(f"unexpected error reply {error!r}")


def control_server() -> ControlServer:
    """A server object for :func:`check_control` (never started: ``answer`` is the protocol)."""
    return ControlServer("/nonexistent/landerd-fuzz.sock", _control_handler)


@dataclass(frozen=True)
class Target:
    generators: tuple[Generator, ...]


TARGETS: dict[str, Target] = {
    "vicon": Target((vicon_random_bytes, vicon_valid_frame, vicon_mutated_frame, vicon_bad_names)),
    "json_pose": Target((json_random_bytes, json_structured, json_mutated, json_deep)),
    "control": Target((control_random_bytes, control_structured, control_deep)),
}


def draw(target: str, rng: random.Random) -> bytes:
    """One input for ``target`` from a generator chosen by ``rng``."""
    return rng.choice(TARGETS[target].generators)(rng)
