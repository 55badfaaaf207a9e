"""systemd's sd_notify protocol: one datagram per state change to ``$NOTIFY_SOCKET``.

Without ``$NOTIFY_SOCKET`` (not under systemd, or not Type=notify) every call is a no-op, so the
daemon calls it unconditionally. A send that fails is reported, never raised: systemd's
watchdog then does what it is there for.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping


class Notifier:
    """READY=1, WATCHDOG=1, STATUS=..., STOPPING=1 to the service manager."""

    def __init__(self, env: Mapping[str, str] | None = None) -> None:
        env = os.environ if env is None else env
        addr = env.get("NOTIFY_SOCKET", "")
        # "@name" is an abstract-namespace socket.
        self._addr = "\0" + addr[1:] if addr.startswith("@") else addr
        self._sock: socket.socket | None = None
        self.failures = 0
        usec = env.get("WATCHDOG_USEC", "")
        pid = env.get("WATCHDOG_PID", "")
        mine = not pid or pid == str(os.getpid())
        self.watchdog_interval = int(usec) / 1e6 if usec.isdigit() and mine else None

    @property
    def enabled(self) -> bool:
        return bool(self._addr)

    def notify(self, state: str) -> bool:
        if not self._addr:
            return False
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
                # A manager that does not read must never block the control loop.
                self._sock.setblocking(False)
            self._sock.sendto(state.encode(), self._addr)
            return True
        except OSError:  # gone, or its queue is full (EAGAIN): systemd's watchdog will judge
            self.failures += 1
            return False

    def ready(self, status: str = "") -> bool:
        return self.notify("READY=1" + (f"\nSTATUS={status}" if status else ""))

    def watchdog(self) -> bool:
        return self.notify("WATCHDOG=1")

    def status(self, text: str) -> bool:
        return self.notify(f"STATUS={text}")

    def stopping(self) -> bool:
        return self.notify("STOPPING=1")

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
