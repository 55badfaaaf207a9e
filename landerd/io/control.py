"""The control socket: JSON lines over a Unix stream socket, and the CLI's client.

One request per line, one reply per line::

    -> {"cmd": "arm"}                      (any other keys are the command's arguments)
    <- {"ok": true, ...}   or   {"ok": false, "error": "why"}

Commands are ``arm``, ``land``, ``abort``, ``identify`` and ``status``. The daemon supplies the
handler, ``handler(cmd, args) -> dict`` (plain or async); its dict is the reply, ``"ok"``
defaulting to true. A line over 4 KiB, bad JSON, an unknown command or a handler that raises gives an error
reply (an oversized line also closes that connection); nothing a client sends can stop the
server. The socket file is created with mode 0660 so that members of the daemon's group may
command it; a stale socket file left by a dead daemon is replaced, a live one is refused.
"""

from __future__ import annotations

import asyncio
import contextlib
import inspect
import json
import os
import socket
import stat
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

import structlog

from landerd.io.jsonable import to_jsonable

COMMANDS = ("arm", "land", "abort", "identify", "status")
MAX_LINE = 4096
SOCKET_MODE = 0o660
ANSWER_TIMEOUT = 5.0  # s, a client's default wait for an answer
ARM_ANSWER_TIMEOUT = 40.0  # s: the daemon answers `arm` after ArduPilot's (arm retries included)

Handler = Callable[[str, dict[str, Any]], "dict[str, Any] | Awaitable[dict[str, Any]]"]

log = structlog.get_logger("landerd.control")


class ControlError(RuntimeError):
    """The daemon could not be asked, or gave no usable answer."""


class DaemonNotRunningError(ControlError):
    """No daemon listens on the control socket."""


DaemonNotRunning = DaemonNotRunningError  # the name the CLI helpers were told


class ControlServer:
    """Serves :data:`COMMANDS` on a Unix socket; start with ``await server.start()``."""

    def __init__(
        self, path: str | Path, handler: Handler, commands: tuple[str, ...] = COMMANDS
    ) -> None:
        self.path = Path(path)
        self.handler = handler
        self.commands = commands
        self.requests = 0
        self.errors = 0
        self._server: asyncio.base_events.Server | None = None

    async def start(self) -> ControlServer:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        _remove_stale_socket(self.path)
        self._server = await asyncio.start_unix_server(
            self._serve, sock=_bound_socket(self.path), limit=MAX_LINE
        )
        return self

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
            self._server = None
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            while True:
                try:
                    line = await reader.readline()
                except ValueError:  # longer than MAX_LINE: the rest of it cannot be framed
                    await self._reply(writer, _error(f"request line longer than {MAX_LINE} bytes"))
                    break
                if not line:
                    break
                if not line.strip():
                    continue
                await self._reply(writer, await self.answer(line))
        except (ConnectionError, asyncio.IncompleteReadError):
            pass  # the client went away mid-conversation
        finally:
            writer.close()
            with contextlib.suppress(Exception):
                await writer.wait_closed()

    async def answer(self, line: bytes) -> dict[str, Any]:
        """The reply to one request line (never raises)."""
        self.requests += 1
        try:
            request = json.loads(line)
        except (ValueError, RecursionError) as exc:  # also too deep, too many digits, not UTF-8
            return self._fail(f"bad JSON: {exc}")
        if not isinstance(request, dict):
            return self._fail('a request is a JSON object like {"cmd": "status"}')
        cmd = request.pop("cmd", None)
        if cmd not in self.commands:
            return self._fail(f"unknown command {cmd!r}; known: {', '.join(self.commands)}")
        try:
            result = self.handler(cmd, request)
            if inspect.isawaitable(result):
                result = await result
        except Exception as exc:
            log.exception("control_handler_failed", cmd=cmd)
            return self._fail(f"internal error in {cmd}: {exc}")
        if not isinstance(result, dict):
            return self._fail(f"internal error in {cmd}: handler returned {type(result).__name__}")
        reply = {"ok": True, **result}
        if not reply["ok"]:
            self.errors += 1
        return reply

    def _fail(self, message: str) -> dict[str, Any]:
        self.errors += 1
        return _error(message)

    async def _reply(self, writer: asyncio.StreamWriter, reply: dict[str, Any]) -> None:
        data = json.dumps(to_jsonable(reply), separators=(",", ":"), allow_nan=False)
        writer.write(data.encode() + b"\n")
        await writer.drain()


def _error(message: str) -> dict[str, Any]:
    return {"ok": False, "error": message}


def _bound_socket(path: Path) -> socket.socket:
    """A Unix socket bound at ``path`` with SOCKET_MODE from its first instant: created under
    the matching umask (a chmod after bind leaves a window with the process umask's mode).
    No await inside, so no other task creates a file under this umask."""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    old = os.umask(0o777 & ~SOCKET_MODE)
    try:
        sock.bind(str(path))
    except BaseException:
        sock.close()
        raise
    finally:
        os.umask(old)
    return sock


def _remove_stale_socket(path: Path) -> None:
    try:
        mode = path.lstat().st_mode
    except FileNotFoundError:
        return
    if not stat.S_ISSOCK(mode):
        raise ControlError(f"{path} exists and is not a socket; refusing to replace it")
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as probe:
        probe.settimeout(0.5)
        try:
            probe.connect(str(path))
        except (ConnectionRefusedError, FileNotFoundError):
            path.unlink(missing_ok=True)  # left behind by a daemon that died
            return
        except OSError:
            return  # cannot tell; bind will fail with a clear error if it is in use
    raise ControlError(f"another landerd is already listening on {path}")


def request(
    path: str | Path, cmd: str, timeout: float = ANSWER_TIMEOUT, **args: Any
) -> dict[str, Any]:
    """Send one command and return the daemon's reply (blocking; for the CLI).

    Raises :class:`DaemonNotRunningError` when nothing listens on ``path`` and :class:`ControlError`
    on permission problems, timeouts and unreadable replies. A refusal by the daemon is not an
    exception: it is a reply with ``"ok": false``.
    """
    line = json.dumps({"cmd": cmd, **args}).encode() + b"\n"
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(timeout)
        try:
            s.connect(str(path))
        except (FileNotFoundError, ConnectionRefusedError):
            raise DaemonNotRunningError(
                f"landerd is not running (nothing listens on {path})"
            ) from None
        except PermissionError:
            raise ControlError(
                f"permission denied on {path} (is this user in the daemon's group?)"
            ) from None
        except OSError as exc:
            raise ControlError(f"cannot connect to {path}: {exc}") from None
        try:
            s.sendall(line)
            reply = _read_line(s)
        except TimeoutError:
            raise ControlError(f"landerd did not answer {cmd!r} within {timeout:g} s") from None
        except OSError as exc:
            raise ControlError(f"connection to landerd failed: {exc}") from None
    try:
        data = json.loads(reply)
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ControlError(f"unreadable reply from landerd: {reply[:200]!r}") from None
    if not isinstance(data, dict) or "ok" not in data:
        raise ControlError(f"unexpected reply from landerd: {data!r}")
    return data


def _read_line(s: socket.socket) -> bytes:
    buf = bytearray()
    while b"\n" not in buf:
        chunk = s.recv(65536)
        if not chunk:
            if not buf:
                raise ControlError("landerd closed the connection without answering")
            break
        buf += chunk
    return bytes(buf.split(b"\n", 1)[0])
