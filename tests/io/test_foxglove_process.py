"""The daemon's live view in a child process: a real child, real WebSocket clients on loopback,
the child's death and the parent's death."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from landerd.config import FoxgloveConfig
from landerd.io.foxglove_client import FoxgloveWatcher
from landerd.io.foxglove_process import FoxgloveProcess

ROOT = Path(__file__).resolve().parents[2]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _tf(i: int) -> bytes:
    return json.dumps({"parent_frame_id": "world", "child_frame_id": "drone", "i": i}).encode()


def test_messages_reach_a_client_in_order_through_the_child() -> None:
    with FoxgloveProcess(FoxgloveConfig(enabled=True, port=0)) as live:
        pid = live.stats()["process"]["pid"]
        assert pid != os.getpid() and _alive(pid)
        with FoxgloveWatcher(live.url, ["/tf"]) as w:
            assert w.wait_for(lambda: "/tf" in w.channels, 10)
            assert w.wait_for(lambda: live.stats()["clients"] == 1, 5)
            time.sleep(0.3)  # the subscription is in before the first message
            n = 500
            for i in range(n):
                assert live.publish("/tf", 1_000 + i, _tf(i))
            assert w.wait_for(lambda: w.counts["/tf"] == n, 10)
            got = w.received("/tf")
            assert [m.log_time for m in got] == [1_000 + i for i in range(n)]
            assert [json.loads(m.data)["i"] for m in got] == list(range(n))
        assert _wait(lambda: live.stats()["clients"] == 0 and live.stats()["sent"] == n, 5)
        stats = live.stats()
        assert stats["published"] == n and stats["queue_dropped"] == 0
    assert _wait(lambda: not _alive(pid), 5)  # closing the view ends the child
    assert live.stats()["process"]["alive"] is False


def test_a_port_in_use_is_an_oserror_with_the_childs_reason() -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        live = FoxgloveProcess(FoxgloveConfig(enabled=True, port=taken.getsockname()[1]))
        with pytest.raises(OSError, match=r"did not start: .*(address already in use|Errno 98)"):
            live.start()


def test_a_dead_child_is_counted_and_publish_never_waits() -> None:
    live = FoxgloveProcess(FoxgloveConfig(enabled=True, port=0), queue_size=100).start()
    try:
        pid = live.stats()["process"]["pid"]
        os.kill(pid, signal.SIGKILL)
        assert _wait(lambda: not live.stats()["process"]["alive"], 5)
        start = time.monotonic()
        results = [live.publish("/tf", i, _tf(i) * 100) for i in range(5000)]
        assert time.monotonic() - start < 2.0  # nothing blocked on the dead pipe
        assert _wait(lambda: live.stats()["error"] is not None, 5)
        stats = live.stats()
        assert "exited" in stats["error"] and "-9" in stats["error"]
        assert results.count(True) + stats["queue_dropped"] >= 5000 - 100
        assert not any(results[-100:])  # once known dead, everything is refused and counted
    finally:
        live.close()


def test_the_child_ends_when_the_daemon_dies_without_closing(tmp_path: Path) -> None:
    script = textwrap.dedent(
        """
        import os, sys
        from landerd.config import FoxgloveConfig
        from landerd.io.foxglove_process import FoxgloveProcess
        if __name__ == "__main__":
            live = FoxgloveProcess(FoxgloveConfig(enabled=True, port=0)).start()
            with open(sys.argv[1], "w") as f:
                f.write(str(live.stats()["process"]["pid"]))
            os._exit(0)  # as a crash would: no close, no atexit
        """
    )
    path = tmp_path / "parent.py"
    path.write_text(script)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    pid_file = tmp_path / "child.pid"
    quiet = subprocess.DEVNULL  # no pipe the child could hold open
    subprocess.run(
        [sys.executable, str(path), str(pid_file)], stdout=quiet, stderr=quiet, timeout=60, env=env
    )
    child = int(pid_file.read_text())
    assert _wait(lambda: not _alive(child), 10), "the live view outlived its daemon"


def test_the_child_ignores_the_signals_that_make_the_daemon_land() -> None:
    with FoxgloveProcess(FoxgloveConfig(enabled=True, port=0)) as live:
        pid = live.stats()["process"]["pid"]
        os.kill(pid, signal.SIGINT)
        os.kill(pid, signal.SIGTERM)
        time.sleep(0.5)
        assert live.stats()["process"]["alive"]  # still showing the landing
        with FoxgloveWatcher(live.url, ["/tf"]) as w:
            assert w.wait_for(lambda: "/tf" in w.channels, 10)


def _wait(predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            return False
        time.sleep(0.02)
    return True
