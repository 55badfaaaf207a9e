"""The simulated world as the physics of a real ArduPilot SITL (``--model JSON:127.0.0.1``).

Protocol, as observed on ArduCopter 4.7-dev (../shared/reference/ardupilot-sitl, recording B):
ArduPilot sends, from an unbound UDP socket to port 9002, little-endian
``uint16 magic 18458, uint16 frame_rate, uint32 frame_count, uint16 pwm[16]`` (40 bytes; magic
29569 carries 32 channels). The physics answers the sender with one ``\\n``-framed JSON object
in compact form (ArduPilot's parser does not skip spaces)::

    {"timestamp":s,"imu":{"gyro":[p,q,r],"accel_body":[ax,ay,az]},"position":[n,e,d],
     "velocity":[vn,ve,vd],"quaternion":[w,x,y,z]}

gyro in rad/s body FRD, accel_body the specific force in FRD ((0, 0, -g) at rest), position
from home (the ground below the start) in NED. It is lockstep: ArduPilot waits for each reply and its clock follows our
timestamps. A repeated frame_count is a re-send (our reply was lost or late): it gets the same
reply again, without stepping. A frame_count that goes back means SITL restarted: the world
starts over.

Motors. PWM becomes per-motor thrust through ArduPilot's own thrust curve (MOT_THST_EXPO,
MOT_SPIN_MIN/MAX), so that its linearisation holds and MOT_THST_HOVER is the thrust fraction
that hovers. ArduPilot's motor layout differs from the model's rotor order in one way that
matters: for Quad X (FRAME_TYPE 1) its M1 (front right) and M2 (back left) are CCW propellers,
whose drag torque turns the body clockwise, while the model's torque matrix
(``Tz = kt (u1 + u2 - u3 - u4)``, z up) makes rotors 1 and 2 turn it counter-clockwise: the
model's rotors 1/2 are CW propellers, i.e. ArduPilot's Quad H (FRAME_TYPE 3). Feeding M1..M4
to rotors 1..4 as they are would invert yaw control and spin the vehicle up. So the motors'
wrench (collective, roll, pitch, yaw torque) is computed with ArduPilot's geometry and
propeller directions for its frame, and the model's rotor demands are the ones that produce
the same wrench (exact while none has to go below zero).
"""

from __future__ import annotations

import contextlib
import json
import math
import select
import socket
import struct
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from landerd.controller.model import QuadModel
from landerd.io.frames import enu_to_ned, flu_to_frd, quaternion_ned_from_enu_euler
from landerd.sim.ardupilot_motors import MotorCurve

MAGIC_16 = 18458
MAGIC_32 = 29569
_SERVO_16 = struct.Struct("<HHI16H")
_SERVO_32 = struct.Struct("<HHI32H")
DEFAULT_PORT = 9002
MAX_GAP_S = 0.5  # a frame_count jump larger than this is stepped as this much time


@dataclass(frozen=True, slots=True)
class ServoPacket:
    magic: int
    frame_rate: int
    frame_count: int
    pwm: tuple[int, ...]


class PacketError(ValueError):
    pass


def decode_servo_packet(data: bytes) -> ServoPacket:
    """Decode one servo packet or raise :class:`PacketError`."""
    if len(data) == _SERVO_16.size:
        fields = _SERVO_16.unpack(data)
        expected = MAGIC_16
    elif len(data) == _SERVO_32.size:
        fields = _SERVO_32.unpack(data)
        expected = MAGIC_32
    else:
        raise PacketError(f"length {len(data)}, expected {_SERVO_16.size} or {_SERVO_32.size}")
    magic, frame_rate, frame_count, *pwm = fields
    if magic != expected:
        raise PacketError(f"magic {magic}, expected {expected} for {len(data)} bytes")
    if frame_rate == 0:
        raise PacketError("frame_rate 0")
    return ServoPacket(magic, frame_rate, frame_count, tuple(pwm))


def encode_servo_packet(frame_rate: int, frame_count: int, pwm: list[int]) -> bytes:
    """ArduPilot's side (tests and tools): a 16-channel servo packet."""
    channels = (list(pwm) + [0] * 16)[:16]
    return _SERVO_16.pack(MAGIC_16, frame_rate, frame_count & 0xFFFFFFFF, *channels)


def _floats(v: np.ndarray) -> list[float]:
    return [float(a) for a in v]


def encode_state(
    timestamp: float,
    gyro: np.ndarray,
    accel_body: np.ndarray,
    position: np.ndarray,
    velocity: np.ndarray,
    quaternion: np.ndarray,
) -> bytes:
    """One reply: compact JSON (no spaces) framed by newlines."""
    obj = {
        "timestamp": float(timestamp),
        "imu": {"gyro": _floats(gyro), "accel_body": _floats(accel_body)},
        "position": _floats(position),
        "velocity": _floats(velocity),
        "quaternion": _floats(quaternion),
    }
    return b"\n" + json.dumps(obj, separators=(",", ":"), allow_nan=False).encode() + b"\n"


def decode_state(data: bytes) -> dict:
    """Parse a reply (tests, and to check what we send)."""
    return json.loads(data.decode().strip())


# --------------------------------------------------------------------------- frames

# ArduPilot motor i: (x, y) in units of the arm lengths (FLU), yaw torque sign (z up):
# a CCW propeller turns the body clockwise (-1), a CW one counter-clockwise (+1).
FRAMES: dict[str, tuple[tuple[float, float, float], ...]] = {
    # FRAME_TYPE 1, Quad X: M1 front-right CCW, M2 back-left CCW, M3 front-left CW, M4 back-right CW
    "x": ((1, -1, -1), (-1, 1, -1), (1, 1, 1), (-1, -1, 1)),
    # FRAME_TYPE 3, Quad H: as X with every propeller reversed (= the model's rotors 1..4)
    "h": ((1, -1, 1), (-1, 1, 1), (1, 1, -1), (-1, -1, -1)),
    # FRAME_TYPE 0, Quad plus: M1 right, M2 left (CCW), M3 front, M4 back (CW); recording B
    "plus": ((0, -1, -1), (0, 1, -1), (1, 0, 1), (-1, 0, 1)),
}
FRAME_TYPES = {"plus": 0, "x": 1, "h": 3}


class MotorMap:
    """ArduPilot motor thrust fractions -> the model's rotor demands with the same wrench."""

    def __init__(self, model: QuadModel, frame: str = "x") -> None:
        if frame not in FRAMES:
            raise ValueError(f"frame {frame!r}: one of {', '.join(FRAMES)}")
        veh = model.vehicle
        arm = math.hypot(veh.arm_lx, veh.arm_ly)
        cols = []
        for sx, sy, spin in FRAMES[frame]:
            if sx == 0 or sy == 0:  # plus: on an axis at the full arm length
                x, y = sx * arm, sy * arm
            else:
                x, y = sx * veh.arm_lx, sy * veh.arm_ly
            cols.append([1.0, y, -x, spin * veh.k_t])
        self.frame = frame
        self.wrench_matrix = np.array(cols).T  # (4, 4): [F, Tx, Ty, Tz] per newton of motor i
        model_matrix = np.column_stack([model.wrench(e) for e in np.eye(4)])
        self._to_rotors = np.linalg.solve(model_matrix, self.wrench_matrix)
        self.thrust_max = veh.thrust_max

    def rotor_fractions(self, motor_fractions: np.ndarray) -> np.ndarray:
        """Model rotor demands in [0, 1] of thrust_max (clipped where the wrench cannot hold)."""
        u = self._to_rotors @ (np.asarray(motor_fractions, dtype=float) * self.thrust_max)
        return np.clip(u / self.thrust_max, 0.0, 1.0)

    def wrench(self, motor_fractions: np.ndarray) -> np.ndarray:
        return self.wrench_matrix @ (np.asarray(motor_fractions, dtype=float) * self.thrust_max)


# ------------------------------------------------------------------------- lockstep


class JsonPhysics:
    """Lockstep physics over a world: one reply per servo packet (pure, no sockets)."""

    def __init__(
        self,
        world_factory: Callable[[], object],
        frame: str = "x",
        curve: MotorCurve | None = None,
    ) -> None:
        self._factory = world_factory
        self.frame = frame
        self.curve = curve or MotorCurve()
        self.counters = {"packets": 0, "bad": 0, "duplicates": 0, "restarts": 0, "gaps": 0}
        self._start()

    def _start(self) -> None:
        self.world = self._factory()
        self._map = MotorMap(self.world.model, self.frame)
        self._t0 = float(self.world.t)
        # Home is the start's ground point, not the start's centre: SITL's truth then has the
        # same heights as the mocap frame the EKF fuses (ODOMETRY), instead of sitting one gear
        # height (~8 cm) below it.
        x0 = self.world.truth
        self._home = np.array([x0[0], x0[1], self.world.surface_z(x0[0], x0[1])])
        self._last_frame: int | None = None
        self._last_reply: bytes | None = None
        # our clock is counted in frames (the world's own clock rounds each substep)
        self._rate = 0
        self._base_s = 0.0
        self._frames = 0
        self.world.arm()  # the physics always runs; PWM at or below MOT_SPIN_MIN is no thrust

    @property
    def time(self) -> float:
        """Physics time sent as ``timestamp``: frames stepped / frame_rate."""
        return self._base_s + (self._frames / self._rate if self._rate else 0.0)

    def _advance_clock(self, frames: int, rate: int) -> None:
        if rate != self._rate:
            self._base_s, self._frames, self._rate = self.time, 0, rate
        self._frames += frames

    def handle(self, data: bytes) -> bytes | None:
        """The reply to one datagram (None: not a servo packet, counted)."""
        try:
            pkt = decode_servo_packet(data)
        except PacketError:
            self.counters["bad"] += 1
            return None
        self.counters["packets"] += 1
        last = self._last_frame
        if last is not None and pkt.frame_count == last and self._last_reply is not None:
            self.counters["duplicates"] += 1
            return self._last_reply  # a re-send: same answer, the clock stays
        if last is not None and pkt.frame_count < last:
            self.counters["restarts"] += 1
            self._start()
            last = None
        frames = 1 if last is None else pkt.frame_count - last
        if frames > 1:
            self.counters["gaps"] += 1
        frames = min(frames, max(1, int(MAX_GAP_S * pkt.frame_rate)))
        self.apply_pwm(pkt.pwm)
        self.world.step(frames / pkt.frame_rate)
        self._advance_clock(frames, pkt.frame_rate)
        self._last_frame = pkt.frame_count
        self._last_reply = self.reply()
        return self._last_reply

    def motor_fractions(self, pwm: tuple[int, ...]) -> np.ndarray:
        return np.array([self.curve.thrust_from_pwm(p) for p in pwm[:4]])

    def apply_pwm(self, pwm: tuple[int, ...]) -> None:
        self.world.command_motors(self._map.rotor_fractions(self.motor_fractions(pwm)))

    def reply(self) -> bytes:
        w = self.world
        x = w.truth
        imu = w.imu()
        return encode_state(
            self.time,
            flu_to_frd(imu.gyro),
            flu_to_frd(imu.specific_force),
            enu_to_ned(x[0:3] - self._home),
            enu_to_ned(x[3:6]),
            quaternion_ned_from_enu_euler(x[6:9]),
        )


class JsonPhysicsServer:
    """UDP front of :class:`JsonPhysics`: answers each packet's sender."""

    def __init__(self, physics: JsonPhysics, host: str = "127.0.0.1", port: int = DEFAULT_PORT):
        self.physics = physics
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.on_step: list[Callable[[], None]] = []

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def serve_once(self, timeout: float) -> bool:
        """Answer every waiting packet; wait up to ``timeout`` for the first. True if any."""
        ready, _, _ = select.select([self.sock], [], [], timeout)
        if not ready:
            return False
        served = False
        while True:
            try:
                data, addr = self.sock.recvfrom(2048)
            except (BlockingIOError, InterruptedError):
                return served
            except OSError:
                return served
            reply = self.physics.handle(data)
            if reply is not None:
                with contextlib.suppress(OSError):
                    self.sock.sendto(reply, addr)
                for hook in self.on_step:
                    hook()
            served = True

    def serve(self, stop: Callable[[], bool], poll: float = 0.1) -> None:
        while not stop():
            self.serve_once(poll)

    def close(self) -> None:
        self.sock.close()
