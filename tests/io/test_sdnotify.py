"""sd_notify against a real AF_UNIX datagram socket, as systemd listens."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import pytest

from landerd.io.sdnotify import Notifier


@pytest.fixture
def manager(tmp_path: Path):
    path = tmp_path / "notify.sock"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(path))
    sock.settimeout(2.0)
    yield str(path), sock
    sock.close()


def test_messages_arrive_as_systemd_reads_them(manager: tuple[str, socket.socket]) -> None:
    path, sock = manager
    n = Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "2000000"})
    assert n.enabled and n.watchdog_interval == 2.0
    assert n.ready("linked, receiving poses")
    assert sock.recv(4096) == b"READY=1\nSTATUS=linked, receiving poses"
    assert n.watchdog()
    assert sock.recv(4096) == b"WATCHDOG=1"
    assert n.status("phase HOLD")
    assert sock.recv(4096) == b"STATUS=phase HOLD"
    assert n.stopping()
    assert sock.recv(4096) == b"STOPPING=1"
    n.close()


def test_abstract_namespace_address() -> None:
    name = f"landerd-test-{os.getpid()}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind("\0" + name)
    sock.settimeout(2.0)
    try:
        assert Notifier({"NOTIFY_SOCKET": "@" + name}).watchdog()
        assert sock.recv(64) == b"WATCHDOG=1"
    finally:
        sock.close()


def test_without_systemd_is_a_no_op() -> None:
    n = Notifier({})
    assert not n.enabled and n.watchdog_interval is None
    assert not n.ready() and n.failures == 0


def test_vanished_manager_is_counted_not_raised(tmp_path: Path) -> None:
    n = Notifier({"NOTIFY_SOCKET": str(tmp_path / "gone.sock")})
    assert not n.watchdog() and not n.watchdog()
    assert n.failures == 2


def test_watchdog_meant_for_another_pid_is_ignored(manager: tuple[str, socket.socket]) -> None:
    path, _ = manager
    env = {"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "1000000", "WATCHDOG_PID": "1"}
    assert Notifier(env).watchdog_interval is None


def test_a_manager_that_does_not_read_never_blocks(manager: tuple[str, socket.socket]) -> None:
    path, _ = manager
    n = Notifier({"NOTIFY_SOCKET": path})
    sent = sum(n.watchdog() for _ in range(5000))  # far more than a datagram queue holds
    assert sent < 5000 and n.failures == 5000 - sent
