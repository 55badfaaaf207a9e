"""Motion capture in: the VICON Tracker UDP object stream, and a JSON pose datagram.

VICON datagram (little-endian, packed, at most 1024 bytes)::

    uint32 frame_number
    uint8  items_in_block
    items_in_block times:
        uint8  item_id          (0 = object; other ids are skipped)
        uint16 item_data_size   (72 for an object; the next item starts 3 + size later)
        object data (72 bytes):
            char[24]   name, NUL padded
            float64[3] translation, millimetres, world frame
            float64[3] rotation, Euler XYZ, radians

JSON pose datagram (for sources that are not VICON; same port, told apart by its leading
``{"``; one object per datagram, UTF-8, at most 1024 bytes)::

    {"name": "drone", "position": [x, y, z], "euler": [roll, pitch, yaw]}

metres and radians in the world frame (z up), ``euler`` composed as landerd's own
R = Rz(yaw) Ry(pitch) Rx(roll); ``"quaternion": [w, x, y, z]`` may replace ``"euler"``; an
optional ``"age"`` (s, >= 0) is how old the pose already was when sent and is subtracted from
the arrival time on top of the configured latency.

The pure codec functions are shared with the simulator's VICON emitter. The receiver stamps
each pose with its arrival time (monotonic) minus ``vicon.latency``, keeps the newest pose per
object and counts every dropped datagram or object by reason; nothing it receives can raise
into the event loop.
"""

from __future__ import annotations

import asyncio
import json
import math
import struct
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import structlog

from landerd.config import ViconConfig
from landerd.types import (
    ObstacleObs,
    Pose,
    euler_from_matrix,
    matrix_from_quaternion,
    rotation_matrix,
)

MAX_DATAGRAM = 1024
OBJECT_ITEM_ID = 0
OBJECT_DATA_SIZE = 72
NAME_SIZE = 24

_HEADER = struct.Struct("<IB")
_ITEM_HEADER = struct.Struct("<BH")
_OBJECT = struct.Struct("<24s6d")
assert _OBJECT.size == OBJECT_DATA_SIZE

# Largest number of objects one datagram can carry.
MAX_OBJECTS = (MAX_DATAGRAM - _HEADER.size) // (_ITEM_HEADER.size + OBJECT_DATA_SIZE)

# Reasons a datagram or an object is dropped (the keys of ViconReceiver.dropped).
DROP_REASONS = (
    "truncated",  # shorter than its header or its items say
    "oversized",  # more than MAX_DATAGRAM bytes
    "bad_item",  # an object item whose data size is not 72
    "bad_name",  # name not UTF-8 or empty
    "non_finite",  # NaN or inf in an object's pose
    "unknown_name",  # an object name the config does not map
    "not_allowed",  # source address not in vicon.allowed_sources
    "bad_json",  # a JSON pose datagram that does not follow the format
    "out_of_order",  # a VICON frame number older than the newest seen from that source
)

log = structlog.get_logger("landerd.vicon")

# A frame number this far behind the newest is taken as a restarted VICON, not reordering.
_RESTART_GAP = 1000


class ViconDecodeError(ValueError):
    """A datagram that cannot be decoded; ``reason`` is one of DROP_REASONS."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(f"{reason}: {message}")
        self.reason = reason


ObjectSample = tuple[str, np.ndarray, np.ndarray]  # name, position m (3,), Euler XYZ rad (3,)


def encode_frame(
    frame_number: int, objects: Iterable[tuple[str, Sequence[float], Sequence[float]]]
) -> bytes:
    """One VICON datagram from (name, position in metres, Euler XYZ in radians) objects."""
    objects = list(objects)
    if len(objects) > MAX_OBJECTS:
        raise ValueError(f"at most {MAX_OBJECTS} objects fit in one datagram, got {len(objects)}")
    parts = [_HEADER.pack(frame_number & 0xFFFFFFFF, len(objects))]
    for name, position, euler in objects:
        raw_name = name.encode()
        if not raw_name or len(raw_name) > NAME_SIZE:
            raise ValueError(f"object name {name!r} must be 1..{NAME_SIZE} bytes")
        mm = [1000.0 * float(v) for v in position]
        parts.append(_ITEM_HEADER.pack(OBJECT_ITEM_ID, OBJECT_DATA_SIZE))
        parts.append(_OBJECT.pack(raw_name, *mm, *(float(a) for a in euler)))
    return b"".join(parts)


def decode_datagram(data: bytes) -> tuple[int, list[ObjectSample]]:
    """(frame number, [(name, position m, Euler XYZ rad)]) or raise :class:`ViconDecodeError`.

    Items that are not objects are skipped. Poses are returned as sent, NaN included: the
    receiver drops non-finite objects one by one so that one bad object costs only itself.
    """
    if len(data) > MAX_DATAGRAM:
        raise ViconDecodeError("oversized", f"{len(data)} bytes > {MAX_DATAGRAM}")
    if len(data) < _HEADER.size:
        raise ViconDecodeError("truncated", f"{len(data)} bytes, header needs {_HEADER.size}")
    frame_number, n_items = _HEADER.unpack_from(data, 0)
    offset = _HEADER.size
    objects: list[ObjectSample] = []
    for i in range(n_items):
        if offset + _ITEM_HEADER.size > len(data):
            raise ViconDecodeError("truncated", f"item {i} header past the end")
        item_id, size = _ITEM_HEADER.unpack_from(data, offset)
        start = offset + _ITEM_HEADER.size
        offset = start + size
        if offset > len(data):
            raise ViconDecodeError("truncated", f"item {i} data ({size} bytes) past the end")
        if item_id != OBJECT_ITEM_ID:
            continue
        if size != OBJECT_DATA_SIZE:
            raise ViconDecodeError("bad_item", f"object item {i} has size {size}, not 72")
        raw_name, *values = _OBJECT.unpack_from(data, start)
        try:
            name = raw_name.split(b"\0", 1)[0].decode()
        except UnicodeDecodeError:
            raise ViconDecodeError("bad_name", f"object item {i} name is not UTF-8") from None
        if not name:
            raise ViconDecodeError("bad_name", f"object item {i} has an empty name")
        # a garbage double (NaN, inf) stays itself and is counted non_finite by the receiver
        with np.errstate(all="ignore"):
            position = np.array(values[:3]) / 1000.0
        objects.append((name, position, np.array(values[3:])))
    return frame_number, objects


@dataclass(frozen=True, slots=True)
class JsonPose:
    """A decoded JSON pose datagram."""

    name: str
    position: np.ndarray
    euler: np.ndarray  # landerd convention (Rz Ry Rx)
    age: float


def encode_json_pose(
    name: str, position: Sequence[float], euler: Sequence[float], age: float = 0.0
) -> bytes:
    """A JSON pose datagram (metres, radians, landerd Euler convention)."""
    body = {"name": name, "position": [float(v) for v in position]}
    body["euler"] = [float(a) for a in euler]
    if age:
        body["age"] = float(age)
    return json.dumps(body, separators=(",", ":")).encode()


def decode_json_pose(data: bytes) -> JsonPose:
    """Decode a JSON pose datagram or raise :class:`ViconDecodeError` (reason ``bad_json``...)."""
    if len(data) > MAX_DATAGRAM:
        raise ViconDecodeError("oversized", f"{len(data)} bytes > {MAX_DATAGRAM}")
    try:
        body = json.loads(data)
    except (ValueError, RecursionError) as exc:  # also too deep, too many digits, not UTF-8
        raise ViconDecodeError("bad_json", f"not JSON: {exc}") from None
    if not isinstance(body, dict):
        raise ViconDecodeError("bad_json", "not a JSON object")
    name = body.get("name")
    if not isinstance(name, str) or not name:
        raise ViconDecodeError("bad_json", "'name' must be a non-empty string")
    position = _number_list(body.get("position"), 3, "position")
    if "euler" in body:
        euler = _number_list(body["euler"], 3, "euler")
    elif "quaternion" in body:
        euler = _euler_from_quaternion(_number_list(body["quaternion"], 4, "quaternion"))
    else:
        raise ViconDecodeError("bad_json", "needs 'euler' or 'quaternion'")
    age = body.get("age", 0.0)
    if isinstance(age, bool) or not isinstance(age, (int, float)) or not 0 <= age < 10:
        raise ViconDecodeError("bad_json", "'age' must be a number of seconds in [0, 10)")
    return JsonPose(name, position, euler, float(age))


def _number_list(value: object, n: int, key: str) -> np.ndarray:
    if (
        not isinstance(value, list)
        or len(value) != n
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    ):
        raise ViconDecodeError("bad_json", f"'{key}' must be a list of {n} numbers")
    try:
        return np.array(value, dtype=float)
    except OverflowError:  # an integer literal beyond float range
        raise ViconDecodeError("bad_json", f"'{key}' has a number out of range") from None


def _euler_from_quaternion(q: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore"):  # a norm beyond float range is garbage, not a warning
        norm = float(np.linalg.norm(q))
    if not math.isfinite(norm) or norm < 1e-6:
        return np.full(3, np.nan)  # counted as non_finite by the receiver
    return euler_from_matrix(matrix_from_quaternion(q))


def euler_from_vicon(rotation: np.ndarray, order: str) -> np.ndarray:
    """VICON's three rotation angles to landerd (roll, pitch, yaw), R = Rz Ry Rx."""
    if order == "xyz_static":
        return np.asarray(rotation, dtype=float)
    ax, ay, az = (float(a) for a in rotation)
    # rotating axes X, then Y, then Z: R = Rx(ax) Ry(ay) Rz(az)
    r = rotation_matrix(ax, 0, 0) @ rotation_matrix(0, ay, 0) @ rotation_matrix(0, 0, az)
    return euler_from_matrix(r)


PoseListener = Callable[[str, str, Pose], None]  # (role, object name, pose)


class ViconReceiver(asyncio.DatagramProtocol):
    """Asyncio UDP receiver: newest :class:`Pose` per object, drops counted by reason.

    Roles: ``"drone"``, ``"platform"``, ``"obstacle"``. ``listener`` (optional) is called for
    every accepted pose, in the event loop, e.g. to record raw poses; an exception it raises
    is counted (``listener_errors``) and swallowed.
    """

    def __init__(
        self,
        config: ViconConfig,
        listener: PoseListener | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config
        self.listener = listener
        self._clock = clock
        self._roles: dict[str, str] = {config.drone_name: "drone", config.platform_name: "platform"}
        self._radius: dict[str, float] = {}
        for name, radius in zip(config.obstacle_names, config.obstacle_radii, strict=True):
            self._roles[name] = "obstacle"
            self._radius[name] = radius
        self._allowed = frozenset() if config.any_source else frozenset(config.allowed_sources)
        self._last_frame: dict[str, int] = {}
        self._newest: dict[str, Pose] = {}
        self.dropped: Counter[str] = Counter({reason: 0 for reason in DROP_REASONS})
        self.datagrams = 0  # received, any outcome
        self.accepted_poses = 0
        self.listener_errors = 0
        self.last_source: str | None = None
        self.last_arrival: float | None = None
        self.transport: asyncio.DatagramTransport | None = None

    # ----------------------------------------------------------------------- lifecycle

    async def start(self) -> ViconReceiver:
        """Bind ``vicon.bind:vicon.port`` on the running loop."""
        loop = asyncio.get_running_loop()
        await loop.create_datagram_endpoint(
            lambda: self, local_addr=(self.config.bind, self.config.port)
        )
        log.info(
            "vicon_listening",
            bind=self.config.bind,
            port=self.port,
            objects={name: role for name, role in self._roles.items()},
        )
        if not self._allowed:
            log.warning("vicon_any_source", note="vicon.allowed_sources: any host may send poses")
        return self

    @property
    def port(self) -> int:
        """The bound port (useful with ``port: 0``)."""
        if self.transport is None:
            raise RuntimeError("receiver not started")
        return int(self.transport.get_extra_info("sockname")[1])

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()
            self.transport = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def error_received(self, exc: Exception) -> None:  # ICMP errors on UDP: nothing to do
        self.dropped["socket_error"] += 1

    # ------------------------------------------------------------------------ receiving

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        arrival = self._clock()
        self.datagrams += 1
        try:
            self._handle(data, addr[0], arrival)
        except Exception:  # the loop must never see a bad packet; a bug here is counted too
            self._drop("internal_error", addr[0], "")

    def _handle(self, data: bytes, source: str, arrival: float) -> None:
        if self._allowed and source not in self._allowed:
            self._drop("not_allowed", source, "")
            return
        self.last_source = source
        self.last_arrival = arrival
        if data[:2] == b'{"':
            try:
                pose = decode_json_pose(data)
            except ViconDecodeError as exc:
                # A VICON frame number can begin with the bytes '{"' (1 in 65536 frames).
                if not self._handle_vicon(data, source, arrival, quiet=True):
                    self._drop(exc.reason, source, str(exc))
                return
            self._accept(pose.name, pose.position, pose.euler, arrival - pose.age)
            return
        self._handle_vicon(data, source, arrival, quiet=False)

    def _handle_vicon(self, data: bytes, source: str, arrival: float, quiet: bool) -> bool:
        try:
            frame, objects = decode_datagram(data)
        except ViconDecodeError as exc:
            if not quiet:
                self._drop(exc.reason, source, str(exc))
            return False
        last = self._last_frame.get(source)
        if last is not None and last - _RESTART_GAP < frame < last:  # equal: a split frame
            self._drop("out_of_order", source, f"frame {frame} after {last}")
            return True
        self._last_frame[source] = frame
        for name, position, rotation in objects:
            self._accept(name, position, euler_from_vicon(rotation, self.config.rotation), arrival)
        return True

    def _accept(self, name: str, position: np.ndarray, euler: np.ndarray, arrival: float) -> None:
        role = self._roles.get(name)
        if role is None:
            self._drop("unknown_name", self.last_source or "", name)
            return
        if not (np.all(np.isfinite(position)) and np.all(np.isfinite(euler))):
            self._drop("non_finite", self.last_source or "", name)
            return
        pose = Pose(t=arrival - self.config.latency, position=position, euler=euler)
        self._newest[name] = pose
        self.accepted_poses += 1
        if self.listener is not None:
            try:
                self.listener(role, name, pose)
            except Exception:
                self.listener_errors += 1

    def _drop(self, reason: str, source: str, detail: str) -> None:
        self.dropped[reason] += 1
        if self.dropped[reason] == 1:  # the first of each kind is worth a line; then counters
            log.warning("vicon_dropped", reason=reason, source=source, detail=detail[:120])

    # ------------------------------------------------------------------------- reading

    @property
    def drone(self) -> Pose | None:
        return self._newest.get(self.config.drone_name)

    @property
    def platform(self) -> Pose | None:
        return self._newest.get(self.config.platform_name)

    def pose(self, name: str) -> Pose | None:
        """Newest pose of any configured object by its VICON name."""
        return self._newest.get(name)

    def obstacles(
        self, now: float | None = None, max_age: float | None = None
    ) -> tuple[ObstacleObs, ...]:
        """Obstacles seen so far (those older than ``max_age`` at ``now`` left out)."""
        out = []
        for name in self.config.obstacle_names:
            pose = self._newest.get(name)
            if pose is None or (max_age is not None and now is not None and now - pose.t > max_age):
                continue
            out.append(ObstacleObs(position=pose.position[:2].copy(), radius=self._radius[name]))
        return tuple(out)

    def status(self) -> dict[str, object]:
        """Counters for ``landerd status`` (plain data)."""
        return {
            "port": self.port if self.transport is not None else None,
            "datagrams": self.datagrams,
            "accepted_poses": self.accepted_poses,
            "dropped": {k: v for k, v in self.dropped.items() if v or k in DROP_REASONS},
            "listener_errors": self.listener_errors,
            "last_source": self.last_source,
            "last_arrival": self.last_arrival,
            "objects": {name: pose.t for name, pose in self._newest.items()},
        }
