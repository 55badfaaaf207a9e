"""Logs in real processes: JSON lines on a pipe, readable lines on a terminal, never blocking."""

from __future__ import annotations

import json
import os
import pty
import select
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent(
    """
    import logging, structlog
    from landerd.io.logs import configure_logging, flush_logs
    configure_logging(level="info")
    log = structlog.get_logger("landerd.test")
    log.debug("hidden_debug")
    log.info("vicon_started", port=51001, sources=["10.0.0.2"])
    log.warning("recorder_failed", error="No space left on device")
    try:
        1 / 0
    except ZeroDivisionError:
        log.exception("solver_crashed")
    logging.getLogger("pymavlink").warning("stdlib says %s", "hello")
    flush_logs()
    """
)


def _run(env_extra: dict[str, str] | None = None) -> list[str]:
    env = {**os.environ, **(env_extra or {})}
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        check=True,
    )
    return out.stdout.splitlines()


def test_json_lines_when_stdout_is_a_pipe() -> None:
    lines = _run()
    records = [json.loads(line) for line in lines]
    events = [r["event"] for r in records]
    assert events == ["vicon_started", "recorder_failed", "solver_crashed", "stdlib says hello"]
    first = records[0]
    assert first["port"] == 51001 and first["sources"] == ["10.0.0.2"]
    assert first["level"] == "info" and first["logger"] == "landerd.test"
    assert first["timestamp"].endswith("Z")
    assert records[1]["level"] == "warning"
    assert "ZeroDivisionError" in records[2]["exception"]
    assert records[3]["logger"] == "pymavlink" and records[3]["level"] == "warning"


def test_journald_priority_prefix_only_when_stdout_is_the_journal() -> None:
    r, w = os.pipe()
    st = os.fstat(w)
    env = {**os.environ, "JOURNAL_STREAM": f"{st.st_dev}:{st.st_ino}"}
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT], stdout=w, env=env)
    os.close(w)
    with os.fdopen(r) as f:
        lines = f.read().splitlines()
    assert proc.wait(60) == 0
    assert [line[:3] for line in lines] == ["<6>", "<4>", "<3>", "<4>"]
    assert json.loads(lines[0][3:])["event"] == "vicon_started"
    # Some other stream named in JOURNAL_STREAM: plain JSON.
    assert json.loads(_run({"JOURNAL_STREAM": "1:2"})[0])["event"] == "vicon_started"


def test_readable_lines_on_a_terminal() -> None:
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT], stdout=slave, stderr=subprocess.DEVNULL)
    os.close(slave)
    data = b""
    while True:
        ready, _, _ = select.select([master], [], [], 30)
        if not ready:
            break
        try:
            chunk = os.read(master, 65536)
        except OSError:  # EIO: the child closed the terminal
            break
        if not chunk:
            break
        data += chunk
    os.close(master)
    assert proc.wait(60) == 0
    text = data.decode(errors="replace")
    assert "vicon_started" in text and "port" in text and "51001" in text
    assert "ZeroDivisionError" in text
    assert "hidden_debug" not in text
    for line in text.splitlines():
        if "vicon_started" in line:
            assert not line.lstrip().startswith("{")  # console format, not JSON


def test_a_stdout_nobody_reads_does_not_block_the_logger() -> None:
    # The child logs far more than a pipe holds while nobody reads; it must still finish.
    script = textwrap.dedent(
        """
        import structlog, sys
        from landerd.io import logs
        logs.configure_logging()
        log = structlog.get_logger("landerd.flood")
        for i in range(50000):
            log.info("tick", i=i, pad="x" * 100)
        sys.stderr.write(f"done dropped={logs.dropped_lines()}\\n")
        sys.stderr.flush()
        import os
        os._exit(0)  # do not wait for the stuck writer at exit
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    try:
        line = b""
        while not line.endswith(b"\n"):
            ready, _, _ = select.select([proc.stderr], [], [], 60)
            assert ready, "the logging child blocked on a full stdout"
            chunk = os.read(proc.stderr.fileno(), 4096)
            assert chunk, "child exited without finishing"
            line += chunk
    finally:
        proc.kill()
        proc.wait()
    dropped = int(line.decode().strip().split("dropped=")[1])
    assert dropped > 0  # the queue filled and lines were dropped instead of waiting
