"""Children started by the simulator die with it (landerd/sim/child.py), as real processes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest


def _gone(pid: int, within: float) -> bool:
    end = time.monotonic() + within
    while time.monotonic() < end:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        # a zombie is gone for every purpose here (it holds no port, no CPU)
        stat = Path(f"/proc/{pid}/stat")
        if stat.exists() and stat.read_text().split(") ")[-1].startswith("Z"):
            return True
        time.sleep(0.05)
    return False


def _launch(script: str) -> tuple[subprocess.Popen[str], int]:
    """A launcher process running ``script``; returns it and the child pid it prints."""
    launcher = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(script)], stdout=subprocess.PIPE, text=True
    )
    assert launcher.stdout is not None
    line = launcher.stdout.readline()
    assert line.strip().isdigit(), line
    return launcher, int(line)


@pytest.mark.parametrize("guarded", [True, False])
def test_a_child_in_its_own_session_dies_with_its_launcher_only_when_asked(guarded: bool) -> None:
    launcher, child = _launch(
        f"""
        import functools, os, subprocess, sys, time
        from landerd.sim.child import die_with_parent
        kw = {{"preexec_fn": functools.partial(die_with_parent, os.getpid())}} if {guarded} else {{}}
        p = subprocess.Popen(["sleep", "60"], start_new_session=True, **kw)
        print(p.pid, flush=True)
        time.sleep(60)
        """
    )
    try:
        time.sleep(0.2)
        launcher.kill()  # SIGKILL: nothing of the launcher's own runs
        launcher.wait(5)
        assert _gone(child, 3.0) is guarded
    finally:
        if not _gone(child, 0.0):
            os.kill(child, signal.SIGKILL)


def test_an_orphaned_daemon_leaves_on_its_own(tmp_path: Path) -> None:
    """``landerd run`` started as the simulator starts it, its launcher SIGKILLed: the daemon
    gets SIGTERM and exits cleanly, its flight log closed (it spun for 53 min before)."""
    launcher, daemon = _launch(
        f"""
        import time
        from pathlib import Path
        from landerd.sim.daemon_process import DaemonProcess
        d = DaemonProcess(Path({str(tmp_path)!r}), "udpout:127.0.0.1:9")
        d.start()
        print(d.proc.pid, flush=True)
        d.wait_status(lambda s: bool(s.get("vicon", {{}}).get("port")), 90.0)
        print("up", flush=True)
        time.sleep(120)
        """
    )
    try:
        assert launcher.stdout is not None
        assert launcher.stdout.readline().strip() == "up"
        launcher.kill()
        launcher.wait(5)
        assert _gone(daemon, 20.0)
        err = (tmp_path / "daemon.out").read_text() + (tmp_path / "daemon.err").read_text()
        assert '"reason": "SIGTERM"' in err, err[-2000:]
        assert "log_closed" in err, err[-2000:]
    finally:
        if not _gone(daemon, 0.0):
            os.kill(daemon, signal.SIGKILL)


@pytest.mark.parametrize("sig", ["SITL_DEATH_SIGNAL", "SIGTERM"])
def test_an_orphaned_real_sitl_is_gone_only_with_the_sitl_signal(tmp_path: Path, sig: str) -> None:
    """A real ArduCopter SITL started as ``landerd sim --autopilot ardupilot`` starts it, its
    launcher (which serves its JSON physics) SIGKILLed: SITL waits for the next physics frame
    and never reads the flag its SIGTERM handler sets, so only SIGKILL ends it (one outlived a
    killed CI run by 34 min)."""
    from landerd.sim.ardupilot_sitl import find_arducopter, loopback_namespace_argv

    binary = find_arducopter()
    assert binary is not None, "no ArduCopter SITL: set ARDUPILOT_ARDUCOPTER or install it"
    script = f"""
        import signal, socket, time
        from pathlib import Path
        from landerd.sim import child, flight
        from landerd.sim.scenario import builtin
        if {sig!r} == "SIGTERM":  # the guard as it was
            child.SITL_DEATH_SIGNAL = signal.SIGTERM
        w = flight.ArdupilotWorld(builtin("static"), {binary!r}, Path({str(tmp_path)!r}))
        end = time.monotonic() + 60
        gcs = None
        while w.physics.time < 2.0 and time.monotonic() < end:
            try:  # SITL runs its loop once its first serial port has a client
                gcs = gcs or socket.create_connection(("127.0.0.1", 5760), timeout=1)
            except OSError:
                pass
            time.sleep(0.05)
        # the physics stops first, as it does when its launcher dies: SITL is then blocked in
        # its wait for a frame (the only place the SIGTERM flag is never read), so the signal
        # never lands in the few ms of its loop that would read the flag
        w._stop = True
        w._thread.join(5)
        time.sleep(1.0)
        print(w.sitl.pid, flush=True)
        time.sleep(120)
        """
    argv = [sys.executable, "-c", textwrap.dedent(script)]
    argv = loopback_namespace_argv(argv) or argv  # SITL binds 0.0.0.0
    launcher = subprocess.Popen(argv, stdout=subprocess.PIPE, text=True)
    assert launcher.stdout is not None
    line = launcher.stdout.readline()
    assert line.strip().isdigit(), (line, (tmp_path / "sitl.txt").read_text()[-2000:])
    sitl = int(line)
    try:
        launcher.kill()
        launcher.wait(5)
        assert _gone(sitl, 3.0) is (sig == "SITL_DEATH_SIGNAL")
    finally:
        if not _gone(sitl, 0.0):
            os.kill(sitl, signal.SIGKILL)
