"""``landerd arm | land | abort | status [--json]``: talk to a running daemon's control socket.

``landerd arm`` is answered once the vehicle armed or ArduPilot refused for good; while the
autopilot's pre-arm checks fail it is refused with ArduPilot's reason, or with
``--wait [SECONDS]`` it waits (printing each new reason) until the autopilot is ready, then arms.

Exit codes: 0 done, 1 the daemon refused (its reason is printed), 2 the daemon could not be
asked (not running, permission, no answer). Imports nothing heavy: it runs on a busy drone.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from landerd.io.control import ANSWER_TIMEOUT, ARM_ANSWER_TIMEOUT

EXIT_REFUSED = 1
EXIT_UNREACHABLE = 2
ARM_WAIT_DEFAULT = 120.0  # s, `arm --wait` without a number
_WAIT_POLL = 0.5  # s between status requests while waiting for ready to arm


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--socket",
        metavar="PATH",
        help="control socket (default: daemon.socket of --config, else the shipped default)",
    )
    parser.add_argument("--config", metavar="FILE", help="read the socket path from this config")
    name = parser.prog.split()[-1]
    parser.add_argument(
        "--timeout",
        type=float,
        default=ARM_ANSWER_TIMEOUT if name == "arm" else ANSWER_TIMEOUT,
        help="s to wait for the answer",
    )
    if name == "status":
        parser.add_argument("--json", action="store_true", help="print the status as JSON")
    if name == "arm":
        parser.add_argument(
            "--wait",
            nargs="?",
            type=float,
            const=ARM_WAIT_DEFAULT,
            metavar="SECONDS",
            help=f"wait until the autopilot is ready to arm, then arm (default {ARM_WAIT_DEFAULT:g} s)",
        )


def socket_path(args: argparse.Namespace) -> str:
    if args.socket:
        return str(args.socket)
    from landerd.config import ConfigError, DaemonConfig, load_config

    if args.config:
        try:
            return load_config(args.config).daemon.socket
        except ConfigError as exc:
            print(f"error: {exc}", file=sys.stderr)
            raise SystemExit(EXIT_UNREACHABLE) from None
    return DaemonConfig().socket


def main(args: argparse.Namespace) -> int:
    from landerd.io.control import ControlError, request

    cmd = args.command
    path = socket_path(args)
    try:
        wait = getattr(args, "wait", None)
        if cmd == "arm" and wait is not None:
            blocker = wait_ready_to_arm(path, wait)
            if blocker is not None:
                print(f"landerd arm: refused after waiting {wait:g} s: {blocker}", file=sys.stderr)
                return EXIT_REFUSED
        reply = request(path, cmd, timeout=args.timeout)
    except ControlError as exc:  # DaemonNotRunning included
        print(f"landerd {cmd}: {exc}", file=sys.stderr)
        return EXIT_UNREACHABLE
    if cmd == "status" and getattr(args, "json", False):
        print(json.dumps(reply, indent=2, sort_keys=True))
        return 0 if reply.get("ok") else EXIT_REFUSED
    if not reply.get("ok"):
        print(f"landerd {cmd}: refused: {reply.get('error', 'no reason given')}", file=sys.stderr)
        return EXIT_REFUSED
    if cmd == "status":
        print(format_status(reply))
    else:
        print(f"landerd {cmd}: {reply.get('message', 'accepted')}")
    return 0


def wait_ready_to_arm(path: str, within: float) -> str | None:
    """Poll the daemon's status until it would try ARM; None when ready, else the last reason.
    Each new reason is printed once (stderr), so the operator sees what ArduPilot waits for."""
    from landerd.io.control import request

    end = time.monotonic() + within
    said = None
    while True:
        status = request(path, "status", timeout=ANSWER_TIMEOUT)
        blocker = status.get("arm_blocker") if "ready_to_arm" in status else "daemon too old"
        if status.get("ready_to_arm"):
            return None
        if blocker != said:
            print(f"landerd arm: waiting: {blocker}", file=sys.stderr)
            said = blocker
        if time.monotonic() + _WAIT_POLL > end:
            return str(blocker)
        time.sleep(_WAIT_POLL)


def format_status(status: dict[str, Any]) -> str:
    """A few readable lines of the daemon's status reply."""
    link = status.get("link", {}) or {}
    vicon = status.get("vicon", {}) or {}
    worker = status.get("worker", {}) or {}
    loop = status.get("loop", {}) or {}
    lines = [
        f"phase      {status.get('phase', '?')}   ready {status.get('ready', False)}"
        f"   refused {status.get('refused') or 'no'}",
        f"vehicle    mode {link.get('mode', '?')}   armed {link.get('armed', '?')}"
        f"   landed {link.get('landed', '?')}   link {'up' if link.get('connected') else 'down'}",
        "arming     "
        + (
            "ready to arm"
            if status.get("ready_to_arm")
            else str(status.get("arm_blocker") or "not ready")
        ),
        f"poses      drone age {_age(status.get('drone_pose_age'))}"
        f"   platform age {_age(status.get('platform_pose_age'))}"
        f"   accepted {vicon.get('accepted_poses', 0)}",
        "odometry   "
        + "  ".join(f"{k} {v}" for k, v in (status.get("odometry") or {}).items())
        + "   (the gate on what ArduPilot's EKF is given)",
        f"loop       ticks {loop.get('ticks', 0)}   late {loop.get('late_ticks', 0)}"
        f"   jitter p99 {_ms(loop.get('jitter_p99'))}   latency p50 {_ms(loop.get('latency_p50'))}",
        f"worker     {worker.get('solver', '?')}   answered {worker.get('answered', 0)}"
        f"   late {worker.get('late', 0)}   restarts {worker.get('restarts', 0)}",
    ]
    counters = status.get("counters") or {}
    if counters:
        lines.append("counters   " + "  ".join(f"{k}={v}" for k, v in sorted(counters.items())))
    return "\n".join(lines)


def _age(v: Any) -> str:
    return "-" if v is None else f"{float(v):.2f} s"


def _ms(v: Any) -> str:
    return "-" if v is None else f"{1000 * float(v):.1f} ms"
