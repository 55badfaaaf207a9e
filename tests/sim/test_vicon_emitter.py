"""The VICON emitter: the world's mocap as the real UDP object stream, over loopback.

Decoded by the one codec (landerd/io/vicon.py) and accepted by the daemon's own receiver.
"""

from __future__ import annotations

import asyncio
import dataclasses
import socket

import numpy as np
import pytest

from landerd.config import ViconConfig
from landerd.io.vicon import ViconReceiver, decode_datagram
from landerd.sim.scenario import Dropout, builtin
from landerd.sim.vicon_emitter import ViconEmitter
from landerd.sim.world import World


def _receiver_socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(1.0)
    return sock


def _drain(sock: socket.socket) -> list[bytes]:
    out = []
    sock.settimeout(0.2)
    while True:
        try:
            out.append(sock.recv(2048))
        except TimeoutError:
            return out


def test_every_mocap_frame_becomes_one_datagram_with_drone_platform_and_obstacles():
    world = World(builtin("moving_obstacle"), seed=3)
    rx = _receiver_socket()
    emitter = ViconEmitter(world, rx.getsockname())
    try:
        per_poll = []
        for _ in range(50):  # 0.5 s at 100 Hz mocap
            world.step(0.01)
            per_poll.append(emitter.poll())
        datagrams = _drain(rx)
    finally:
        rx.close()
        emitter.close()
    # every frame captured and delivered by now (capture + latency <= t), once, in order
    mc = world.scenario.mocap
    delivered = round((world.t - mc.latency) * mc.rate) + 1
    assert len(datagrams) == emitter.sent == sum(per_poll) == delivered == 50
    assert max(per_poll) <= 2 and per_poll[-10:] == [1] * 10  # 100 Hz polled every 10 ms
    frames = [decode_datagram(d) for d in datagrams]
    numbers = [n for n, _ in frames]
    assert numbers == list(range(delivered))  # frame number = capture time x rate
    last_number, objects = frames[-1]
    names = [name for name, _, _ in objects]
    assert names == ["drone", "platform", "obstacle1"]
    by_name = {name: (pos, euler) for name, pos, euler in objects}
    drone = world.latest_mocap("drone")
    assert by_name["drone"][0] == pytest.approx(drone.pose.position, abs=1e-9)  # mm on the wire
    assert by_name["drone"][1] == pytest.approx(drone.pose.euler, abs=1e-12)
    assert last_number == round(drone.pose.t * world.scenario.mocap.rate)
    obs = world.obstacles[0]
    assert by_name["obstacle1"][0][:2] == pytest.approx(obs.position, abs=1e-9)


def test_a_platform_dropout_leaves_the_platform_out():
    sc = builtin("static")
    mocap = dataclasses.replace(
        sc.mocap, dropouts=(Dropout(object="platform", start=0.1, end=0.3),)
    )
    world = World(dataclasses.replace(sc, mocap=mocap), seed=1)
    rx = _receiver_socket()
    emitter = ViconEmitter(world, rx.getsockname())
    try:
        world.step(0.2)
        emitter.poll()
        frames = [decode_datagram(d) for d in _drain(rx)]
    finally:
        rx.close()
        emitter.close()
    late = [[name for name, _, _ in objs] for n, objs in frames if n >= 12]
    assert late and all(names == ["drone"] for names in late)


def test_the_daemons_receiver_accepts_the_stream():
    world = World(builtin("moving_obstacle"), seed=3)

    async def run() -> ViconReceiver:
        config = ViconConfig(
            bind="127.0.0.1", port=0, obstacle_names=("obstacle1",), obstacle_radii=(0.2,)
        )
        receiver = await ViconReceiver(config).start()
        emitter = ViconEmitter(world, ("127.0.0.1", receiver.port))
        try:
            for _ in range(30):
                world.step(0.01)
                emitter.poll()
                await asyncio.sleep(0.002)
            await asyncio.sleep(0.05)
        finally:
            emitter.close()
            receiver.close()
        return receiver

    receiver = asyncio.run(run())
    assert sum(receiver.dropped.values()) == 0
    assert receiver.drone is not None and receiver.platform is not None
    assert receiver.drone.position == pytest.approx(
        world.latest_mocap("drone").pose.position, abs=1e-9
    )
    obstacles = receiver.obstacles()
    assert len(obstacles) == 1 and obstacles[0].radius == 0.2
    assert np.allclose(obstacles[0].position, world.obstacles[0].position)
