"""The fault matrix of issue 8: each row injects one fault into the real daemon flying the
simulated world (see :mod:`landerd.faults.harness`) and checks the defined behaviour and the
flight log. Rows that can honestly share a flight do (one daemon start each):

* ``descent``: pose lost 0.2 s / 1 s in descent, platform occluded, worker SIGKILL, solver
  failing and late, pose lost for good (the last: the autopilot lands the vehicle);
* ``link``: garbage, control socket, signing, MAVLink link cut, then daemon SIGKILL;
* ``disk``: a log directory that fills up during the flight.

Bad config files are a row of their own without a flight (a table, tests/test_bad_configs.py).
The tests in tests/faults call these same functions; ``landerd bench faults`` prints them.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import random
import signal
import socket
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from landerd.faults import fuzz
from landerd.faults.harness import (
    SIGNING_KEY,
    Bench,
    log_intact,
    read_flight_log,
    tmpfs_available,
)

ENDED = ("LANDED", "IDLE", "FAILSAFE")
# Outcome prefix of a row whose fault could not be injected because the flight never got to
# the phase it needs (a closed-loop flight problem, not the fault behaviour under test).
BLOCKED = "blocked:"


@dataclass
class Row:
    name: str
    expected: str
    outcome: str = "not run"
    ok: bool = False
    log_intact: bool = False

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)  # plain JSON types (checks may hand numpy bools)
        d["ok"], d["log_intact"], d["outcome"] = (
            bool(self.ok),
            bool(self.log_intact),
            str(self.outcome),
        )
        return d


EXPECTED = {
    "pose_lost_0.2s_in_descent": "coasts on the estimate, still lands",
    "pose_lost_1s_in_descent": "aborts to hold; lands after `land` again",
    "pose_lost_for_good": "FAILSAFE: ArduPilot LAND mode, touches down without us",
    "platform_occluded_in_descent": "go-around to hold altitude; re-land when it returns "
    "(mission.reland_attempts, default 2)",
    "worker_sigkill_mid_descent": "worker restarted, abort to hold, altitude loss bounded",
    "solver_fails_and_times_out": "previous plan shifted, then the solver-free fallback; "
    "no tick without a setpoint",
    "mavlink_link_cut_2s": "no stale commands replayed; state re-read before commanding",
    "daemon_sigkill_mid_flight": "the autopilot's GUID_TIMEOUT takes over; "
    "`landerd log recover` restores the MCAP",
    "log_directory_full": "control unaffected; the recorder says so and counts drops",
    "bad_config_files": "one clear error each, naming file and key",
    "vicon_json_control_garbage": "counted and dropped; the daemon lives",
    "third_party_unsigned_or_wrongly_signed": "ignored by the autopilot stand-in and by the daemon",
    "control_socket_oversized_unknown_permission": "error reply or refusal, no crash; "
    "socket mode 0660",
}


def _row(name: str) -> Row:
    return Row(name, EXPECTED[name])


class Watch:
    """Polls the daemon's phase (10 Hz) and keeps the changes with their times."""

    def __init__(self, bench: Bench) -> None:
        self.bench = bench
        self.changes: list[tuple[float, str]] = []
        self.last: dict[str, Any] = {}

    def poll(self) -> str:
        sim = self.bench.sim
        if sim is not None and sim.error is not None:  # the world stopped: no row can go on
            raise RuntimeError(f"the simulated world stopped: {sim.error_text[-600:]}")
        with contextlib.suppress(Exception):
            self.last = self.bench.status()
        phase = str(self.last.get("phase", "?"))
        if not self.changes or self.changes[-1][1] != phase:
            self.changes.append((time.monotonic(), phase))
        return phase

    def until(self, phases: tuple[str, ...], timeout: float) -> str:
        end = time.monotonic() + timeout
        phase = self.poll()
        while phase not in phases and time.monotonic() < end:
            time.sleep(0.1)
            phase = self.poll()
        return phase

    def since(self, t: float) -> list[str]:
        return [p for when, p in self.changes if when >= t]

    def wait(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.poll()
            time.sleep(0.1)


def _to_hold(bench: Bench, watch: Watch, timeout: float = 30.0) -> str:
    """From wherever the last row left the vehicle to HOLD (arm again if it is down). A flight
    that could not get there once is not tried again (each try costs the timeout)."""
    if bench.blocked:
        return bench.blocked
    phase = watch.poll()
    if phase in ("IDLE", "LANDED"):
        reply = bench.arm()
        if not reply.get("ok"):
            return f"{BLOCKED} arm refused: {reply.get('error')}"
    phase = watch.until(("HOLD", "IDLE", "FAILSAFE"), timeout)
    if phase != "HOLD":
        bench.blocked = (
            f"{BLOCKED} the flight did not reach HOLD (phase {phase}; "
            f"{' -> '.join(p for _, p in watch.changes[-8:])})"
        )
        return bench.blocked
    return ""


def _airborne(bench: Bench, watch: Watch, timeout: float = 20.0) -> str:
    """Wait until we fly the vehicle and it is in the air (any flying phase)."""
    flying = ("TAKEOFF", "HOLD", "APPROACH", "TRACK", "DESCEND", "ABORT")
    if watch.poll() in ("IDLE", "LANDED"):
        bench.arm()
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if (
            watch.poll() in flying
            and bench.sim.vehicle.armed
            and bench.sim.world.contact == "air"
            and bench.sim.z > 0.3
        ):
            return ""
        time.sleep(0.1)
    return f"{BLOCKED} never flying above 0.3 m (phase {watch.poll()}, z {bench.sim.z:.2f} m)"


def _descend(bench: Bench, watch: Watch, timeout: float = 30.0) -> tuple[str, float]:
    """HOLD -> land -> DESCEND; returns (problem or '', time DESCEND was seen)."""
    problem = _to_hold(bench, watch)
    if problem:
        return problem, math.nan
    reply = bench.command("land")
    if not reply.get("ok"):
        return f"{BLOCKED} land refused: {reply.get('error')}", math.nan
    phase = watch.until(("DESCEND", "ABORT", "HOLD", *ENDED), timeout)
    if phase != "DESCEND":
        bench.blocked = (
            f"{BLOCKED} the flight never reached DESCEND "
            f"({' -> '.join(p for _, p in watch.changes[-8:])})"
        )
        return bench.blocked, math.nan
    return "", time.monotonic()


def _phases(watch: Watch, t: float) -> str:
    return " -> ".join(watch.since(t))


# ------------------------------------------------------------------ flight 1: descent faults


def flight_descent(workdir: Path) -> list[Row]:
    rows = [
        _row(n)
        for n in (
            "pose_lost_0.2s_in_descent",
            "pose_lost_1s_in_descent",
            "platform_occluded_in_descent",
            "worker_sigkill_mid_descent",
            "solver_fails_and_times_out",
            "pose_lost_for_good",
        )
    ]
    by = {r.name: r for r in rows}
    windows: dict[str, tuple[float, float]] = {}
    with Bench(workdir / "descent") as bench:
        watch = Watch(bench)
        for row, step in (
            (by["pose_lost_0.2s_in_descent"], _pose_lost_short),
            (by["pose_lost_1s_in_descent"], _pose_lost_long),
            (by["platform_occluded_in_descent"], _platform_occluded),
            (by["worker_sigkill_mid_descent"], _worker_sigkill),
            (by["solver_fails_and_times_out"], _solver_fault),
            (by["pose_lost_for_good"], _pose_lost_for_good),
        ):
            t0 = time.monotonic()
            try:
                row.ok, row.outcome = step(bench, watch)
            except Exception as exc:
                row.ok, row.outcome = False, f"{type(exc).__name__}: {exc}"
            windows[row.name] = (t0, time.monotonic())
        code = bench.stop()
        path = bench.flight_log()
        intact, note = log_intact(path, bench.workdir)
        log = read_flight_log(path)
        solver_row = by["solver_fails_and_times_out"]
        if solver_row.ok:  # the log has the tick-by-tick story: check it there
            solver_row.ok, extra = _solver_fault_in_log(log.steps, bench.solver_window)
            solver_row.outcome += f"; log: {extra}"
        for row in rows:
            row.log_intact = intact and code == 0
            if not row.log_intact:
                row.outcome += f"; log: {note}, daemon exit {code}"
    return rows


def _pose_lost_short(bench: Bench, watch: Watch) -> tuple[bool, str]:
    problem, _ = _descend(bench, watch)
    if problem:
        return False, problem
    watch.wait(0.4)
    t = time.monotonic()
    bench.sim.dropout("drone", 0.2)
    end = watch.until(("LANDED", "ABORT", "IDLE", "FAILSAFE"), 30.0)
    seen = watch.since(t)
    ok = end == "LANDED" and "ABORT" not in seen and bench.sim.world.landed
    return ok, f"{_phases(watch, t)}; world {bench.sim.world.outcome}, fpe {bench.sim.world.fpe}"


def _pose_lost_long(bench: Bench, watch: Watch) -> tuple[bool, str]:
    problem, _ = _descend(bench, watch)
    if problem:
        return False, problem
    watch.wait(0.4)
    t = time.monotonic()
    bench.sim.dropout("drone", 1.0)
    phase = watch.until(("HOLD", "FAILSAFE", "IDLE", "LANDED"), 20.0)
    aborted = "ABORT" in watch.since(t) and phase == "HOLD"
    if not aborted:
        return False, f"no abort to hold: {_phases(watch, t)}"
    reply = bench.command("land")
    end = watch.until(("LANDED", "IDLE", "FAILSAFE", "HOLD"), 40.0)
    if end == "HOLD":  # aborted again: give it the full chance it has
        end = watch.until(("LANDED", "IDLE", "FAILSAFE"), 1.0)
    ok = bool(reply.get("ok")) and end == "LANDED"
    return ok, f"{_phases(watch, t)}; world {bench.sim.world.outcome}"


def _platform_occluded(bench: Bench, watch: Watch) -> tuple[bool, str]:
    problem, _ = _descend(bench, watch)
    if problem:
        return False, problem
    watch.wait(0.4)
    t = time.monotonic()
    z0 = bench.sim.z
    bench.sim.dropout("platform", 1.5)
    phase = watch.until(("HOLD", "FAILSAFE", "IDLE", "LANDED"), 20.0)
    seen = watch.since(t)
    if not ("ABORT" in seen and phase == "HOLD" and "FAILSAFE" not in seen):
        return False, f"no go-around to hold: {_phases(watch, t)}"
    z_hold = bench.sim.z
    # Configured (mission.reland_attempts, default 2): once the platform has been back for
    # mission.reland_delay the daemon lands again by itself; no operator command is sent here.
    end = watch.until(("LANDED", "IDLE", "FAILSAFE"), 45.0)
    after_hold = watch.since(t)[watch.since(t).index("HOLD") :]
    # the re-landing's phases after HOLD (polled at 10 Hz: a short APPROACH can pass unseen)
    relanded = any(p in after_hold for p in ("APPROACH", "TRACK", "DESCEND"))
    ok = end == "LANDED" and relanded and z_hold > z0
    return ok, (
        f"{_phases(watch, t)} (re-landed by itself, no `land` sent); climbed {z0:.2f} -> "
        f"{z_hold:.2f} m; world {bench.sim.world.outcome}"
    )


def _worker_sigkill(bench: Bench, watch: Watch) -> tuple[bool, str]:
    problem, _ = _descend(bench, watch)
    if problem:
        return False, problem
    watch.wait(0.4)
    before = bench.status()
    pid = before["worker"]["pid"]
    restarts = before["worker"]["restarts"]
    t = time.monotonic()
    z_kill = bench.sim.z
    os.kill(pid, signal.SIGKILL)
    after = bench.daemon.wait_status(
        lambda s: s["worker"]["restarts"] > restarts and s["worker"]["ready"], 60.0
    )
    phase = watch.until(("HOLD", "FAILSAFE", "IDLE", "LANDED"), 20.0)
    samples = bench.sim.since(t)
    z_min = min(s[2][2] for s in samples)
    touched = any(s[2][2] - bench.sim.world.vehicle.gear_height < 0.32 for s in samples) and (
        bench.sim.world.contact != "air"
    )
    loss = z_kill - z_min
    # While the previous plan is flown (up to shifted_plan_max_age) the descent goes on at up
    # to descent_rate; then the solver-free hover law arrests it (about 0.5 s).
    m = bench.config.mission
    bound = m.descent_rate * (m.shifted_plan_max_age + 0.5) + 0.05
    seen = watch.since(t)
    ok = (
        after["worker"]["pid"] != pid
        and "ABORT" in seen
        and phase == "HOLD"
        and loss <= bound
        and not touched
    )
    return ok, (
        f"worker {pid} -> {after['worker']['pid']}; {_phases(watch, t)}; altitude loss "
        f"{loss:.3f} m (bound {bound:.2f} m = descent_rate x (shifted_plan_max_age + 0.5 s) + 5 cm); "
        f"touched down: {touched}"
    )


def _solver_fault(bench: Bench, watch: Watch) -> tuple[bool, str]:
    problem = _airborne(bench, watch)
    if problem:
        return False, problem
    before = bench.status()
    t = time.monotonic()
    bench.switch_file.write_text("slow")  # answers after the tick's deadline: discarded
    watch.wait(0.35)
    bench.switch_file.write_text("fail")  # FAILED solutions
    watch.wait(1.5)
    bench.switch_file.write_text("")
    t_end = time.monotonic()
    bench.solver_window = (t, t_end)
    watch.wait(1.0)
    after = bench.status()
    late = after["worker"]["late"] - before["worker"]["late"]
    fails = after["counters"].get("solver_failure", 0) - before["counters"].get("solver_failure", 0)
    # k failures in a row abort: checked tick by tick in the flight log (_solver_fault_in_log),
    # not here: an abort held in HOLD above its hold point completes ABORT -> HOLD within one
    # 0.1 s status poll, and the watcher then saw no phase change at all
    ok = late >= 1 and fails >= 3
    return ok, f"{late} late answers, {fails} solver failures; {_phases(watch, t)}"


def _solver_fault_in_log(
    steps: list[dict[str, Any]], window: tuple[float, float]
) -> tuple[bool, str]:
    t0, t1 = window
    inside = [s for s in steps if t0 <= float(s.get("t", -1)) <= t1 + 0.2]
    if not inside:
        return False, "no steps in the fault window"
    fallbacks = [s.get("fallback", "") for s in inside]
    without = sum(1 for s in inside if s.get("setpoint") is None)
    first_shift = fallbacks.index("shifted_plan") if "shifted_plan" in fallbacks else -1
    first_hover = fallbacks.index("hover") if "hover" in fallbacks else -1
    # the k failures in a row abort (or the vehicle was aborting already)
    phases = [s.get("phase", "") for s in inside]
    aborted = "ABORT" in phases
    ok = without == 0 and 0 <= first_shift < first_hover and aborted
    return ok, (
        f"{len(inside)} ticks in the fault window, {without} without a setpoint; "
        f"fallbacks {fallbacks.count('shifted_plan')} shifted_plan then "
        f"{fallbacks.count('hover')} hover; ABORT in the log: {aborted}"
    )


def _pose_lost_for_good(bench: Bench, watch: Watch) -> tuple[bool, str]:
    problem = _airborne(bench, watch)
    if problem:
        return False, problem
    t = time.monotonic()
    bench.sim.dropout("drone", math.inf)
    phase = watch.until(("FAILSAFE", "IDLE", "LANDED"), 10.0)
    if phase != "FAILSAFE":
        return False, f"no FAILSAFE: {_phases(watch, t)}"
    t_fs = time.monotonic()
    v = bench.sim.vehicle
    end = time.monotonic() + 30.0
    while time.monotonic() < end and v.armed:
        watch.poll()
        time.sleep(0.2)
    modes = {s[3] for s in bench.sim.since(t_fs)}
    ours = bench.relay.messages("SET_ATTITUDE_TARGET", t_fs + 0.3)
    down = not v.armed and bench.sim.world.contact != "air"
    ok = "LAND" in modes and down and not ours
    return ok, (
        f"{_phases(watch, t)}; autopilot modes {sorted(modes)}; disarmed on the "
        f"{bench.sim.world.contact}: {down}; our setpoints after FAILSAFE: {len(ours)}"
    )


# ------------------------------------------------------- flight 2: link, garbage, signing


def flight_link(workdir: Path) -> list[Row]:
    rows = {
        n: _row(n)
        for n in (
            "vicon_json_control_garbage",
            "control_socket_oversized_unknown_permission",
            "third_party_unsigned_or_wrongly_signed",
            "mavlink_link_cut_2s",
            "daemon_sigkill_mid_flight",
        )
    }
    with Bench(workdir / "link") as bench:
        watch = Watch(bench)
        problem = _to_hold(bench, watch)
        steps: list[tuple[str, Callable[[Bench, Watch], tuple[bool, str]]]] = [
            ("vicon_json_control_garbage", _garbage),
            ("control_socket_oversized_unknown_permission", _control_socket),
            ("third_party_unsigned_or_wrongly_signed", _signing),
            ("mavlink_link_cut_2s", _link_cut),
        ]
        for name, step in steps:
            row = rows[name]
            if name == "mavlink_link_cut_2s":
                blocked = _airborne(bench, watch)
                if blocked:
                    row.outcome = blocked
                    continue
            try:
                row.ok, row.outcome = step(bench, watch)
            except Exception as exc:
                row.ok, row.outcome = False, f"{type(exc).__name__}: {exc}"
            if problem:
                row.outcome += f" (flown without HOLD: {problem})"
        kill = rows["daemon_sigkill_mid_flight"]
        try:
            kill.ok, kill.outcome = _daemon_sigkill(bench, watch)
        except Exception as exc:
            kill.ok, kill.outcome = False, f"{type(exc).__name__}: {exc}"
        path = bench.flight_log()
        intact, note = log_intact(path, bench.workdir)
        kill.log_intact = intact and "torn" in note
        kill.outcome += f"; {note}"
        for name in steps:
            rows[name[0]].log_intact = intact
    return list(rows.values())


def _garbage(bench: Bench, watch: Watch) -> tuple[bool, str]:
    before = bench.status()
    port = before["vicon"]["port"]
    rng = random.Random(8)
    receiver = fuzz._Receiver()
    sent = {"vicon": 0, "json_pose": 0}
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for target, check in (("vicon", fuzz.check_vicon), ("json_pose", fuzz.check_json_pose)):
            while sent[target] < 300:
                data = fuzz.draw(target, rng)
                with contextlib.suppress(Exception):
                    if check(data, receiver) == "accepted":
                        continue  # only garbage: a valid pose would be a (fake) pose
                if len(data) > 65000:
                    continue
                s.sendto(data, ("127.0.0.1", port))
                sent[target] += 1
                if sent[target] % 50 == 0:
                    time.sleep(0.05)
    replies = 0
    bad = 0
    for _ in range(4):
        lines = [fuzz.draw("control", rng) for _ in range(40)]
        payload = b"".join(
            line
            for line in lines
            if b'"arm"' not in line and b'"land"' not in line and b'"abort"' not in line
        )
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as c:
            c.settimeout(5)
            c.connect(str(bench.daemon.socket))
            c.sendall(payload)
            c.shutdown(socket.SHUT_WR)
            data = b""
            with contextlib.suppress(TimeoutError):
                while chunk := c.recv(65536):
                    data += chunk
        for line in data.splitlines():
            replies += 1
            with contextlib.suppress(ValueError):
                if not json.loads(line).get("ok"):
                    bad += 1
    watch.wait(1.0)
    after = bench.status()
    dropped = sum(after["vicon"]["dropped"].values()) - sum(before["vicon"]["dropped"].values())
    ticks = after["loop"]["ticks"] - before["loop"]["ticks"]
    errors = after["loop"]["step_errors"] - before["loop"]["step_errors"]
    phase_ok = after["phase"] == before["phase"]
    total = sent["vicon"] + sent["json_pose"]
    ok = (
        dropped >= total
        and ticks > 0
        and errors == 0
        and phase_ok
        and bench.daemon.proc.poll() is None
    )
    return ok, (
        f"{total} garbage datagrams sent, {dropped} counted as dropped "
        f"({ {k: v - before['vicon']['dropped'].get(k, 0) for k, v in after['vicon']['dropped'].items() if v} }); "
        f"{replies} control replies ({bad} errors); ticks went on ({ticks}), step errors {errors}, "
        f"phase {before['phase']} -> {after['phase']}"
    )


def _control_socket(bench: Bench, watch: Watch) -> tuple[bool, str]:
    from landerd.io.control import MAX_LINE

    path = bench.daemon.socket
    notes = []
    mode = path.stat().st_mode & 0o777
    notes.append(f"mode {mode:o}")
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as c:
        c.settimeout(5)
        c.connect(str(path))
        c.sendall(b'{"cmd":"status","pad":"' + b"x" * (MAX_LINE + 100) + b'"}\n{"cmd":"status"}\n')
        data = b""
        with contextlib.suppress(TimeoutError, ConnectionError):
            while chunk := c.recv(65536):
                data += chunk
    lines = data.splitlines()
    oversized = len(lines) == 1 and "longer than" in json.loads(lines[0]).get("error", "")
    notes.append(f"oversized: {lines[:1]!r}"[:160])
    reply = _raw_request(path, b'{"cmd":"self-destruct"}\n')
    unknown = reply.get("ok") is False and "unknown command" in reply.get("error", "")
    notes.append(f"unknown: {reply.get('error')!r}"[:120])
    refused, how = _refused_for_other_user(path)
    notes.append(f"other user: {how}")
    alive = bench.status().get("ok") is True and bench.daemon.proc.poll() is None
    ok = mode == 0o660 and oversized and unknown and refused and alive
    return ok, "; ".join(notes) + f"; daemon alive: {alive}"


def _raw_request(path: Path, line: bytes) -> dict[str, Any]:
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as c:
        c.settimeout(5)
        c.connect(str(path))
        c.sendall(line)
        data = c.makefile("rb").readline()
    return json.loads(data)


def _refused_for_other_user(path: Path) -> tuple[bool, str]:
    """The CLI's client as a user outside the socket's group (nobody): the kernel refuses."""
    if os.geteuid() != 0:
        return False, "not root: cannot act as another user"
    from landerd.io.control import ControlError, request

    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: drop to nobody, try the socket, report, exit at once
        code = 3
        try:
            os.close(read_fd)
            os.setgroups([])
            os.setgid(65534)
            os.setuid(65534)
            try:
                request(path, "status", timeout=3.0)
                message, code = "answered", 0
            except ControlError as exc:
                message, code = str(exc), 1
            os.write(write_fd, message.encode()[:500])
        finally:
            os._exit(code)
    os.close(write_fd)
    with os.fdopen(read_fd, "rb") as f:
        message = f.read().decode(errors="replace")
    _, status = os.waitpid(pid, 0)
    code = os.waitstatus_to_exitcode(status)
    refused = code == 1 and "permission denied" in message
    return refused, f"uid 65534: {message[:100]!r}"


def _forge(kind: str, key: bytes | None, system: int = 1, component: int = 1) -> Any:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 7
        mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)
    return mav


def _signing(bench: Bench, watch: Watch) -> tuple[bool, str]:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    wrong = bytes(reversed(SIGNING_KEY))
    v = bench.sim.vehicle
    mode0, armed0 = v.mode, v.armed
    bad0 = bench.sim.server.bad_signatures
    before = bench.status()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for key in (None, wrong):
            # to the autopilot (another telemetry port): LAND, then a forced disarm
            gcs = _forge("gcs", key, system=255, component=190)
            for msg in (
                mavlink.MAVLink_command_long_message(
                    1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 9, 0, 0, 0, 0, 0
                ),
                mavlink.MAVLink_command_long_message(
                    1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0
                ),
                mavlink.MAVLink_set_mode_message(1, 1, 9),
            ):
                s.sendto(msg.pack(gcs), ("127.0.0.1", bench.sim.other_port))
            # to the daemon, posing as the autopilot: disarmed, in LAND
            fake = _forge("autopilot", key)
            hb = mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_QUADROTOR,
                mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                1,
                9,
                mavlink.MAV_STATE_ACTIVE,
                3,
            )
            if bench.relay.daemon_addr is not None:
                for _ in range(3):
                    s.sendto(hb.pack(fake), bench.relay.daemon_addr)
            time.sleep(0.05)
    watch.wait(1.0)
    after = bench.status()
    rejected_ap = bench.sim.server.bad_signatures - bad0
    rejected_us = after["link"]["counters"].get("bad_signature", 0) - before["link"][
        "counters"
    ].get("bad_signature", 0)
    ap_ok = v.mode == mode0 and v.armed == armed0 and rejected_ap >= 6
    us_ok = (
        after["link"]["mode"] == before["link"]["mode"]
        and after["link"]["armed"] == before["link"]["armed"]
        and rejected_us >= 6
    )
    ok = ap_ok and us_ok and bench.relay.daemon_addr is not None
    return ok, (
        f"stand-in: {rejected_ap} rejected, mode {mode0} -> {v.mode}, armed {armed0} -> {v.armed}; "
        f"daemon: {rejected_us} rejected, sees mode {after['link']['mode']}, armed {after['link']['armed']}"
    )


def _link_cut(bench: Bench, watch: Watch) -> tuple[bool, str]:
    before = bench.status()
    lost0 = before["link"]["counters"].get("link_lost", 0)
    t_cut, t_back = bench.relay.cut(2.0)
    watch.wait(2.0)
    watch.wait(3.0)  # the link comes back; streams and parameters re-read; commanding again
    after = bench.status()
    lost = after["link"]["counters"].get("link_lost", 0) - lost0
    sent = [(t, k, m) for t, k, m in list(bench.relay.sent) if t >= t_back]
    first_sp = next((t for t, k, _ in sent if k == "SET_ATTITUDE_TARGET"), None)
    reread = [
        k
        for t, k, _ in sent
        if first_sp is not None and t < first_sp and k in ("PARAM_REQUEST_READ", "COMMAND_LONG")
    ]
    # every setpoint carries the daemon's clock (time_boot_ms): one made during the cut and
    # sent later would stand out against its arrival time
    sps = bench.relay.messages("SET_ATTITUDE_TARGET", t_cut - 3.0)
    offsets = np.array([t - m.time_boot_ms / 1000.0 for t, m in sps])
    spread = float(offsets.max() - offsets.min()) if len(offsets) else math.nan
    burst = len(
        bench.relay.messages("SET_ATTITUDE_TARGET", first_sp or t_back, (first_sp or t_back) + 0.5)
    )
    ok = (
        lost == 1
        and first_sp is not None
        and "PARAM_REQUEST_READ" in reread
        and spread < 0.1
        and burst <= 7
        and not bench.relay.messages("SET_ATTITUDE_TARGET", t_cut + 0.05, t_back)
    )
    return ok, (
        f"link lost {lost}x; first setpoint {((first_sp or math.nan) - t_back):.2f} s after the "
        f"link returned, after {reread.count('PARAM_REQUEST_READ')} parameter reads and "
        f"{reread.count('COMMAND_LONG')} stream requests; setpoint clock vs arrival spread "
        f"{spread * 1000:.0f} ms; {burst} setpoints in the first 0.5 s; phase {after['phase']}"
    )


def _steady(bench: Bench, watch: Watch, timeout: float = 20.0) -> str:
    """Wait for steady flight: we command it, above 0.5 m, nearly level, not climbing or falling."""
    problem = _airborne(bench, watch, timeout)
    if problem:
        return problem
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        x = bench.sim.world.truth
        level = max(abs(x[6]), abs(x[7])) < 0.15
        if x[2] > 0.5 and level and abs(x[5]) < 0.3 and bench.sim.vehicle.armed:
            return ""
        time.sleep(0.05)
    x = bench.sim.world.truth
    return (
        f"{BLOCKED} never in steady flight (z {x[2]:.2f} m, tilt "
        f"{max(abs(x[6]), abs(x[7])):.2f} rad, vz {x[5]:+.2f} m/s; phase {watch.poll()})"
    )


def _daemon_sigkill(bench: Bench, watch: Watch) -> tuple[bool, str]:
    v = bench.sim.vehicle
    problem = _steady(bench, watch)
    if problem:
        return False, problem
    timeouts0 = v.counters.get("guid_timeout", 0)
    z0 = bench.sim.z
    t = time.monotonic()
    bench.daemon.proc.send_signal(signal.SIGKILL)
    bench.daemon.proc.wait(10)
    time.sleep(3.5)
    samples = bench.sim.since(t)
    zs = [s[2][2] for s in samples]
    # after GUID_TIMEOUT (0.5 s) and a second to level: the autopilot holds altitude
    settled = [s[2][2] for s in samples if s[0] >= t + 1.5]
    drift = max(settled) - min(settled) if settled else math.inf
    x = bench.sim.world.truth
    tilt = max(abs(x[6]), abs(x[7]))
    took_over = v.counters.get("guid_timeout", 0) > timeouts0
    airborne = bench.sim.world.contact == "air"
    ok = took_over and v.mode == "GUIDED" and v.armed and airborne and drift < 0.15 and tilt < 0.1
    return ok, (
        f"GUID_TIMEOUT took over: {took_over}; mode {v.mode}, armed {v.armed}, in the air "
        f"{airborne}; altitude {z0:.2f} -> {min(zs):.2f}..{max(zs):.2f} m, then held within "
        f"{drift:.3f} m; tilt {tilt:.3f} rad after 3.5 s"
    )


# ------------------------------------------------------------------ flight 3: disk full

LOG_TMPFS_BYTES = 160 * 1024


def flight_disk_full(workdir: Path) -> list[Row]:
    row = _row("log_directory_full")
    if not tmpfs_available():
        row.outcome = "cannot mount a tmpfs here (needs root): not run"
        return [row]
    with Bench(workdir / "disk", log_dir_bytes=LOG_TMPFS_BYTES) as bench:
        watch = Watch(bench)
        t = time.monotonic()
        problem = _to_hold(bench, watch)
        if not problem:
            bench.command("land")
        end = time.monotonic() + 40.0
        failed_at = None
        while time.monotonic() < end:
            watch.poll()
            rec = watch.last.get("recorder") or {}
            if failed_at is None and rec.get("error"):
                failed_at = time.monotonic()
            if (
                failed_at is not None
                and time.monotonic() - failed_at > 3.0
                and watch.poll() in (*ENDED, "HOLD")
            ):
                break
            time.sleep(0.1)
        status = bench.status()
        rec = status["recorder"]
        if failed_at is None:
            row.outcome = f"the log directory never filled ({rec})"
            return [row]
        sps = bench.relay.messages("SET_ATTITUDE_TARGET", failed_at, failed_at + 3.0)
        code = bench.stop()
        said = _logged_recorder_failure(bench.daemon.stdout_path)
        dropped = rec["dropped_write_failed"] + rec["lost_unflushed"]
        loop = status["loop"]
        ok = (
            len(sps) >= 25
            and dropped > 0
            and bool(rec["error"])
            and said
            and code == 0
            and loop["step_errors"] == 0
        )
        row.ok = ok
        row.outcome = (
            f"recorder error {rec['error']!r:.90}; {rec['dropped_write_failed']} dropped + "
            f"{rec['lost_unflushed']} unflushed; {len(sps)} setpoints in the 3 s after the disk "
            f"filled (10 Hz); late ticks {loop['late_ticks']}, step errors {loop['step_errors']}; "
            f"said so in the log: {said}; {_phases(watch, t)}; exit {code}"
        )
        path = bench.flight_log()
        intact, note = log_intact(path, bench.workdir)
        row.log_intact = intact
        row.outcome += f"; {note}"
    return [row]


def _logged_recorder_failure(path: Path) -> bool:
    """The daemon's own log (JSON lines on stdout) has the recorder's error line."""
    with contextlib.suppress(OSError):
        for line in path.read_text(errors="replace").splitlines():
            with contextlib.suppress(ValueError):
                entry = json.loads(line)
                if entry.get("event") == "recorder_failed" and entry.get("level") == "error":
                    return True
    return False


# ------------------------------------------------------------------- bad configs (no flight)


def bad_configs(workdir: Path) -> list[Row]:
    """Every case of landerd/faults/bad_configs.py loaded as the daemon loads it, and some
    through ``check-config`` and ``run``; "log intact" here: ``run`` left no socket and no
    flight log behind (it refused before starting anything)."""
    from landerd.faults.bad_configs import CASES, CLI_CASES, cli_problem, loaded_problem

    row = _row("bad_config_files")
    workdir.mkdir(parents=True, exist_ok=True)
    problems = [p for case in CASES if (p := loaded_problem(workdir, case))]
    left_behind = []
    for case in (c for c in CASES if c[0] in CLI_CASES):
        problem, started = cli_problem(workdir, case)
        if problem:
            problems.append(problem)
        if started:
            left_behind.append(case[0])
    row.ok = not problems
    row.log_intact = not left_behind
    row.outcome = (
        f"{len(CASES)} bad files, each one error naming file and key; {len(CLI_CASES)} through "
        f"check-config and run: exit 2, one line"
        + (f"; PROBLEMS: {' | '.join(problems)}" if problems else "")
        + (f"; run left files behind for {left_behind}" if left_behind else "; nothing started")
    )
    return [row]


FLIGHTS: dict[str, Callable[[Path], list[Row]]] = {
    "descent": flight_descent,
    "link": flight_link,
    "disk": flight_disk_full,
    "configs": bad_configs,
}
