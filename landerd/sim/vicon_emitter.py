"""A VICON Tracker on loopback: the world's mocap samples as the real UDP object stream.

Every capture frame of the world's mocap model (rate, latency, noise, dropouts: see
``landerd/sim/world.py``) becomes one datagram, sent when the world says the sample is
delivered, with the drone, the platform (unless dropped out) and every obstacle as objects.
The bytes come from the one codec, :func:`landerd.io.vicon.encode_frame`.
"""

from __future__ import annotations

import socket
from collections.abc import Sequence

import numpy as np

from landerd.io.vicon import encode_frame


class ViconEmitter:
    """Publishes a world's mocap to ``target`` (host, port)."""

    def __init__(
        self,
        world,
        target: tuple[str, int] = ("127.0.0.1", 51001),
        drone_name: str = "drone",
        platform_name: str = "platform",
        obstacle_names: Sequence[str] | None = None,
    ) -> None:
        self.world = world
        self.target = target
        self.names = {"drone": drone_name, "platform": platform_name}
        n = len(world.obstacles)
        self.obstacle_names = list(obstacle_names or [f"obstacle{i + 1}" for i in range(n)])
        if len(self.obstacle_names) != n:
            raise ValueError(f"{n} obstacles need {n} names, got {len(self.obstacle_names)}")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.sent = 0
        self.send_errors = 0

    def frame_objects(self, samples) -> list[tuple[str, np.ndarray, np.ndarray]]:
        objects = [(self.names[s.object], s.pose.position, s.pose.euler) for s in samples]
        for name, obs in zip(self.obstacle_names, self.world.obstacles, strict=True):
            objects.append((name, np.array([obs.position[0], obs.position[1], 0.0]), np.zeros(3)))
        return objects

    def poll(self) -> int:
        """Send every frame delivered since the last call; returns how many were sent."""
        frames: dict[float, list] = {}
        for sample in self.world.mocap():
            frames.setdefault(sample.pose.t, []).append(sample)
        rate = self.world.scenario.mocap.rate
        for capture_t, samples in sorted(frames.items()):
            data = encode_frame(round(capture_t * rate), self.frame_objects(samples))
            try:
                self.sock.sendto(data, self.target)
                self.sent += 1
            except OSError:  # nobody listening yet (ICMP) or a full buffer: a lost frame
                self.send_errors += 1
        return len(frames)

    def close(self) -> None:
        self.sock.close()
