"""Control socket over a real Unix socket: commands, refusals, garbage, and no daemon."""

from __future__ import annotations

import asyncio
import json
import os
import socket
import stat
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from landerd.io.control import (
    MAX_LINE,
    ControlError,
    ControlServer,
    DaemonNotRunningError,
    request,
)


class Daemonish:
    """A handler with state, as the daemon's would be."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, dict[str, Any]]] = []
        self.armed = False

    def __call__(self, cmd: str, args: dict[str, Any]) -> dict[str, Any]:
        self.calls.append((cmd, args))
        if cmd == "arm":
            if self.armed:
                return {"ok": False, "error": "already armed"}
            self.armed = True
            return {"phase": "takeoff"}
        if cmd == "status":
            return {"phase": "idle", "estimate": np.array([1.0, np.nan]), "armed": self.armed}
        if cmd == "abort":
            raise RuntimeError("handler bug")
        return {}


class ServerThread:
    """The server on its own event loop in a thread, so the blocking client can call it."""

    def __init__(self, path: Path, handler: Any) -> None:
        self.loop = asyncio.new_event_loop()
        self.server = ControlServer(path, handler)
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()
        asyncio.run_coroutine_threadsafe(self.server.start(), self.loop).result(5)

    def stop(self) -> None:
        asyncio.run_coroutine_threadsafe(self.server.close(), self.loop).result(5)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5)
        self.loop.close()


@pytest.fixture
def sock_path(tmp_path: Path) -> Path:
    return tmp_path / "run" / "control.sock"  # parent created by the server


@pytest.fixture
def served(sock_path: Path) -> Iterator[tuple[Path, Daemonish]]:
    handler = Daemonish()
    st = ServerThread(sock_path, handler)
    yield sock_path, handler
    st.stop()


def test_commands_reach_the_handler_and_replies_come_back(served: tuple[Path, Daemonish]) -> None:
    path, handler = served
    assert request(path, "arm") == {"ok": True, "phase": "takeoff"}
    assert request(path, "arm") == {"ok": False, "error": "already armed"}
    status = request(path, "status", verbose=True)
    assert status == {"ok": True, "phase": "idle", "estimate": [1.0, None], "armed": True}
    assert handler.calls[-1] == ("status", {"verbose": True})


def test_socket_mode_is_0660(served: tuple[Path, Daemonish]) -> None:
    path, _ = served
    mode = path.lstat().st_mode
    assert stat.S_ISSOCK(mode)
    assert stat.S_IMODE(mode) == 0o660


def test_the_socket_never_had_another_mode(
    sock_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Created with 0660, not chmod'ed to it after bind (a window in which anyone may connect
    under a permissive umask): every mode the socket had before a chmod is recorded."""
    before_chmod: list[int] = []
    real_chmod = os.chmod

    def watched_chmod(path: Any, mode: int, *args: Any, **kw: Any) -> None:
        before_chmod.append(stat.S_IMODE(os.lstat(path).st_mode))
        real_chmod(path, mode, *args, **kw)

    monkeypatch.setattr(os, "chmod", watched_chmod)
    umask = os.umask(0)  # the most permissive process umask
    try:
        st = ServerThread(sock_path, Daemonish())
    finally:
        os.umask(umask)
    try:
        assert stat.S_IMODE(sock_path.lstat().st_mode) == 0o660
        assert all(mode == 0o660 for mode in before_chmod), [oct(m) for m in before_chmod]
        assert os.umask(umask) == umask  # the process umask is given back
    finally:
        st.stop()


def _raw(path: Path, payload: bytes) -> list[dict[str, Any]]:
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(5)
        s.connect(str(path))
        s.sendall(payload)
        s.shutdown(socket.SHUT_WR)
        data = b""
        while chunk := s.recv(65536):
            data += chunk
    return [json.loads(line) for line in data.splitlines()]


def test_garbage_gets_error_replies_and_the_server_lives_on(served: tuple[Path, Daemonish]) -> None:
    path, _ = served
    replies = _raw(
        path,
        b'not json\n[1, 2]\n{"cmd": "fly"}\n{"nocmd": 1}\n\n{"cmd": "abort"}\n{"cmd": "land"}\n',
    )
    assert [r["ok"] for r in replies] == [False, False, False, False, False, True]
    assert "bad JSON" in replies[0]["error"]
    assert "JSON object" in replies[1]["error"]
    assert "unknown command 'fly'" in replies[2]["error"] and "arm" in replies[2]["error"]
    assert "internal error in abort" in replies[4]["error"]
    assert request(path, "land") == {"ok": True}


def test_oversized_line_is_refused_and_closes_that_connection(
    served: tuple[Path, Daemonish],
) -> None:
    path, _ = served
    big = b'{"cmd": "status", "pad": "' + b"x" * (MAX_LINE + 10) + b'"}\n{"cmd": "status"}\n'
    replies = _raw(path, big)
    assert len(replies) == 1 and not replies[0]["ok"]
    assert "longer than 4096" in replies[0]["error"]
    fits = b'{"cmd": "status", "pad": "' + b"x" * (MAX_LINE - 40) + b'"}\n'
    assert _raw(path, fits)[0]["ok"]
    assert request(path, "status")["ok"]  # the server still serves


def test_async_handler(sock_path: Path) -> None:
    async def handler(cmd: str, args: dict[str, Any]) -> dict[str, Any]:
        await asyncio.sleep(0.01)
        return {"echo": cmd}

    st = ServerThread(sock_path, handler)
    try:
        assert request(sock_path, "land") == {"ok": True, "echo": "land"}
    finally:
        st.stop()
    assert not sock_path.exists()  # closed servers clean up after themselves


def test_no_daemon_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(DaemonNotRunningError, match="not running"):
        request(tmp_path / "none.sock", "status")
    # A socket file left behind by a dead daemon: nothing accepts on it.
    stale = tmp_path / "stale.sock"
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.bind(str(stale))
    s.close()
    with pytest.raises(DaemonNotRunningError):
        request(stale, "status")


def test_a_stale_socket_is_replaced_and_a_live_one_refused(tmp_path: Path) -> None:
    path = tmp_path / "c.sock"
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.bind(str(path))
    s.close()
    st = ServerThread(path, Daemonish())
    try:
        assert request(path, "land")["ok"]
        with pytest.raises(ControlError, match="already listening"):
            asyncio.run(ControlServer(path, Daemonish()).start())
        assert request(path, "land")["ok"]  # the refused second server did not break the first
    finally:
        st.stop()
    path.write_text("not a socket")
    with pytest.raises(ControlError, match="not a socket"):
        asyncio.run(ControlServer(path, Daemonish()).start())


def test_a_daemon_that_never_answers_times_out(tmp_path: Path) -> None:
    path = tmp_path / "mute.sock"
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(str(path))
    listener.listen(1)
    try:
        with pytest.raises(ControlError, match="did not answer"):
            request(path, "status", timeout=0.2)
    finally:
        listener.close()


def test_permission_denied_is_explained(served: tuple[Path, Daemonish]) -> None:
    path, _ = served
    if os.geteuid() != 0:
        os.chmod(path, 0o000)
        with pytest.raises(ControlError, match="permission denied"):
            request(path, "status")
        return
    # As root: ask from a forked child that became 'nobody' (not in the socket's group).
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # child: report the error text through the pipe, never return into pytest
        try:
            os.setgid(65534)
            os.setuid(65534)
            try:
                request(path, "status")
                msg = "no error"
            except ControlError as exc:
                msg = str(exc)
            os.write(w, msg.encode())
        finally:
            os._exit(0)
    os.close(w)
    with os.fdopen(r) as f:
        msg = f.read()
    os.waitpid(pid, 0)
    assert "permission denied" in msg
