"""``landerd run`` as a child process on loopback: its config, files and control socket.

The simulator's end-to-end flight (``landerd sim``), the fault bench and the daemon bench start
the daemon this way. It is a separate process, never imported: the simulator only talks to it.
"""

from __future__ import annotations

import contextlib
import functools
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from landerd.sim.child import die_with_parent


@dataclass
class DaemonProcess:
    """``landerd run`` as a child process on loopback, with its own files under ``workdir``."""

    workdir: Path
    mavlink_url: str
    overrides: dict[str, Any] = field(default_factory=dict)
    env: dict[str, str] = field(default_factory=dict)
    extra_args: list[str] = field(default_factory=list)
    proc: subprocess.Popen | None = None
    entry: list[str] = field(default_factory=lambda: [sys.executable, "-m", "landerd.cli"])

    @property
    def socket(self) -> Path:
        return self.workdir / "control.sock"

    @property
    def log_dir(self) -> Path:
        return self.workdir / "logs"

    @property
    def stderr_path(self) -> Path:
        return self.workdir / "daemon.err"

    @property
    def stdout_path(self) -> Path:
        return self.workdir / "daemon.out"

    def start(self) -> DaemonProcess:
        cfg: dict[str, Any] = {"vicon": {"bind": "127.0.0.1", "port": 0}}
        for dotted, value in self.overrides.items():
            section, _, key = dotted.partition(".")
            cfg.setdefault(section, {})[key] = value
        config = self.workdir / "config.yaml"
        config.write_text(yaml.safe_dump(cfg))
        cmd = [
            *self.entry,
            "run",
            "--config",
            str(config),
            "--mavlink",
            self.mavlink_url,
            "--socket",
            str(self.socket),
            "--log-dir",
            str(self.log_dir),
            *self.extra_args,
        ]
        env = {**os.environ, "PYTHONUNBUFFERED": "1", **self.env}
        with self.stdout_path.open("wb") as out, self.stderr_path.open("wb") as err:
            self.proc = subprocess.Popen(
                cmd,
                stdout=out,
                stderr=err,
                env=env,
                start_new_session=True,  # our SIGTERM only, not the test runner's Ctrl-C
                preexec_fn=functools.partial(die_with_parent, os.getpid()),
            )
        return self

    def request(self, cmd: str, timeout: float | None = None, **args: Any) -> dict[str, Any]:
        """One control-socket request; `arm` is answered after the autopilot's ARM answer."""
        from landerd.io.control import ANSWER_TIMEOUT, ARM_ANSWER_TIMEOUT, request

        if timeout is None:
            timeout = ARM_ANSWER_TIMEOUT if cmd == "arm" else ANSWER_TIMEOUT
        return request(self.socket, cmd, timeout=timeout, **args)

    def wait_status(
        self, predicate: Callable[[dict[str, Any]], bool], timeout: float = 60.0
    ) -> dict[str, Any]:
        """Poll ``status`` until ``predicate`` holds; raises TimeoutError with the last one."""
        from landerd.io.control import ControlError

        end = time.monotonic() + timeout
        last: dict[str, Any] = {}
        while time.monotonic() < end:
            if self.proc is not None and self.proc.poll() is not None:
                raise RuntimeError(f"daemon exited ({self.proc.returncode}): {self.output()}")
            with contextlib.suppress(ControlError):
                last = self.request("status")
                if predicate(last):
                    return last
            time.sleep(0.1)
        raise TimeoutError(f"status never matched; last: {last}\n{self.output()}")

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 15.0) -> int:
        assert self.proc is not None
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
            raise

    def output(self) -> str:
        parts = []
        for p in (self.stdout_path, self.stderr_path):
            with contextlib.suppress(OSError):
                parts.append(p.read_text(errors="replace")[-4000:])
        return "\n".join(parts)

    def flight_logs(self) -> list[Path]:
        return sorted(self.log_dir.glob("*.mcap"))

    def __enter__(self) -> DaemonProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        if self.proc is not None and self.proc.poll() is None:
            with contextlib.suppress(Exception):
                self.stop(signal.SIGKILL, timeout=5)
            if self.proc.poll() is None:
                self.proc.kill()


def ready_to_arm(status: dict[str, Any]) -> bool:
    """The daemon says ready to arm, and the autopilot has said its pre-arm checks pass (not
    merely "nothing known against it" before its first SYS_STATUS)."""
    return bool(status.get("ready_to_arm")) and status.get("link", {}).get("prearm_ok") is True
