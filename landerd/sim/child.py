"""Child processes that do not outlive the simulator that started them.

The simulator, the benches and the tests start ``landerd run`` and ArduPilot SITL in their own
sessions (a Ctrl-C meant for the test runner must not reach them), so a launcher killed with
SIGKILL left them running: an orphaned daemon spun for 53 min, an orphaned SITL held its ports
and made the next flight fail. Linux's parent-death signal sends them SIGTERM instead, which
the daemon answers as it answers systemd (leave the vehicle safe, close the log).

ArduPilot SITL gets SIGKILL (:data:`SITL_DEATH_SIGNAL`): its SIGTERM handler only sets a flag
that its main loop reads between physics frames, and with the launcher (which serves those
frames) gone the loop waits for the next one forever. An orphaned SITL that had got SIGTERM was
found running 34 min later, still holding its ports.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess

_PR_SET_PDEATHSIG = 1
SITL_DEATH_SIGNAL = signal.SIGKILL


def die_with_parent(parent: int, sig: int = signal.SIGTERM) -> None:
    """``preexec_fn`` of a child of process ``parent``: ``sig`` when it dies.

    The signal follows the thread that started the child; the launchers here start their
    children from the thread that lives as long as the flight. A parent already gone before
    the call is caught by the pid check.
    """
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
        return  # not Linux: the child outlives its parent, as it did before
    if os.getppid() != parent:
        os.kill(os.getpid(), sig)


def stop(proc: subprocess.Popen[bytes], grace: float) -> None:
    """SIGTERM, then SIGKILL after ``grace`` s (SITL acts on SIGTERM only while its physics
    frames still come, see above)."""
    if proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(grace)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)
