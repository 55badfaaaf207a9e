"""Where a real ArduCopter SITL is, and the loopback-only network it must run in.

The binary is the user's own build: ``$ARDUPILOT_ARDUCOPTER``, else ``arducopter`` on PATH.
SITL binds 0.0.0.0 (its MAVLink ports, and the JSON physics' peer), so it and everything that
talks to it run in a private network namespace that has only loopback: ``unshare -rn`` (a user
and network namespace, no privileges needed) with ``lo`` brought up. The commands that start
SITL re-run themselves there when they are not in one already.
"""

from __future__ import annotations

import os
import shutil
import sys

ENV_BINARY = "ARDUPILOT_ARDUCOPTER"
_NETNS_MARK = "LANDERD_LOOPBACK_NETNS"  # set inside the namespace we made (no second re-exec)


def find_arducopter() -> str | None:
    """The arducopter SITL binary to run, or None when the user has none."""
    named = os.environ.get(ENV_BINARY, "")
    if named:
        return named
    return shutil.which("arducopter")


def no_binary_message(command: str) -> str:
    return (
        f"{command}: no ArduCopter SITL: set {ENV_BINARY} to your own `arducopter` build or put "
        "it on PATH (ArduPilot's documentation says how to build SITL)"
    )


def only_loopback() -> bool:
    """Is this process's network namespace loopback-only (no interface but ``lo``)?"""
    try:
        names = os.listdir("/sys/class/net")
    except OSError:
        return False
    return names == ["lo"]


def loopback_namespace_argv(argv: list[str]) -> list[str] | None:
    """The command line that runs ``argv`` in a fresh loopback-only namespace (None: we are in
    one already). Needs util-linux's ``unshare`` and iproute2's ``ip``."""
    if only_loopback() or os.environ.get(_NETNS_MARK):
        return None
    missing = [tool for tool in ("unshare", "ip") if shutil.which(tool) is None]
    if missing:
        raise RuntimeError(
            f"{' and '.join(missing)} not found: real SITL binds 0.0.0.0 and runs only in a "
            "loopback-only network namespace (install util-linux and iproute2)"
        )
    inner = 'ip link set lo up && exec "$@"'
    return ["unshare", "-rn", "sh", "-c", inner, "sh", *argv]


def reexec_in_loopback_namespace() -> None:
    """Replace this process by itself inside a loopback-only namespace, unless it is in one."""
    argv = [sys.executable, "-m", "landerd.cli", *sys.argv[1:]]
    wrapped = loopback_namespace_argv(argv)
    if wrapped is None:
        return
    print("landerd: entering a loopback-only network namespace for SITL", file=sys.stderr)
    sys.stderr.flush()
    env = dict(os.environ, **{_NETNS_MARK: "1"})
    os.execvpe(wrapped[0], wrapped, env)


def enter_sitl_namespace(command: str) -> str | None:
    """Before a command starts SITL: None once the binary is there and this process runs in a
    loopback-only namespace (re-executed into one if needed), else the error to print."""
    if find_arducopter() is None:
        return no_binary_message(command)
    try:
        reexec_in_loopback_namespace()  # SITL binds 0.0.0.0: only loopback where it runs
    except (RuntimeError, OSError) as exc:
        return f"{command}: {exc}"
    return None
