"""The NMPC in its own process, so that a slow, stuck or crashed solve never stalls the loop.

The child is started with the *spawn* method (no forked copy of the daemon's sockets, threads
or asyncio loop) and builds its own solver from the configs, as ``make_nmpc`` allows.

Protocol over one ``multiprocessing`` pipe (pickled tuples):

    parent -> child   ("solve", seq, ControlProblem) | ("reset",) | ("stop",)
    child -> parent   ("ready", solver_name) | ("solved", seq, Solution)
                      | ("error", seq, text) | ("fatal", text)

At most one problem is at the worker at a time. A tick whose answer is not back by its deadline
gets ``reason="late"`` (counted; the caller passes ``solution=None`` to the control step so its
fallback flies); the answer, when it does come, is discarded and counted. A tick that finds the
previous problem still at the worker does not queue another (``reason="busy"``): queuing would
only make every later answer later. A dead child (EOF on the pipe or an exit code), a child that
sits on one problem for ``hang_timeout`` or that is not ready within ``start_timeout`` is killed
and replaced; :meth:`SolverWorker.check` reports each of these as an :class:`Event` so the caller
can abort the mission (the daemon does: ``Pilot.command(now, Command.ABORT)``).
"""

from __future__ import annotations

import asyncio
import contextlib
import importlib
import multiprocessing as mp
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

from landerd.config import ControllerConfig, VehicleConfig
from landerd.types import ControlProblem, Event, Solution

DEFAULT_FACTORY = "landerd.controller.nmpc:make_nmpc"
_RESPAWN_MIN_INTERVAL = 1.0  # s; a child that dies at start-up must not spin the CPU


@dataclass(frozen=True, slots=True)
class WorkerOutcome:
    """One tick's answer from the worker."""

    solution: Solution | None  # None: use the control step's fallback
    reason: str  # "" answered in time | "late" | "busy" | "starting" | "dead" | "error"
    latency: float  # s, submit to answer (or to the deadline)
    seq: int = -1


@dataclass
class WorkerStats:
    """Counters, for status and logs."""

    submitted: int = 0
    answered: int = 0  # answers delivered in time
    late: int = 0  # deadlines missed
    discarded: int = 0  # answers that came after their deadline
    busy: int = 0  # ticks that found the previous problem still at the worker
    not_ready: int = 0  # ticks while the child was (re)starting
    errors: int = 0  # exceptions inside solve (the solver should not raise; counted if it does)
    deaths: int = 0
    hangs: int = 0
    start_timeouts: int = 0
    restarts: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


def _load_factory(spec: str) -> Callable[[VehicleConfig, ControllerConfig], Any]:
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


def _child_main(
    conn: Connection, vehicle: VehicleConfig, controller: ControllerConfig, factory: str
) -> None:
    """The worker process: build the solver, then answer problems until the pipe closes."""
    # Ctrl-C reaches the whole foreground process group; the parent decides when we stop.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        nmpc = _load_factory(factory)(vehicle, controller)
    except Exception as exc:
        conn.send(("fatal", f"{type(exc).__name__}: {exc}"))
        return
    conn.send(("ready", str(getattr(nmpc, "name", factory))))
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return  # parent gone
        kind = msg[0]
        if kind == "solve":
            seq, problem = msg[1], msg[2]
            try:
                conn.send(("solved", seq, nmpc.solve(problem)))
            except Exception as exc:
                conn.send(("error", seq, f"{type(exc).__name__}: {exc}"))
        elif kind == "reset":
            nmpc.reset()
        elif kind == "stop":
            return


class SolverWorker:
    """Owns one solver child process at a time and replaces it when it fails."""

    def __init__(
        self,
        vehicle: VehicleConfig,
        controller: ControllerConfig,
        *,
        factory: str = DEFAULT_FACTORY,
        start_timeout: float = 120.0,
        hang_timeout: float = 2.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._vehicle = vehicle
        self._controller = controller
        self._factory = factory
        self.start_timeout = start_timeout
        self.hang_timeout = hang_timeout
        self._clock = clock
        self._ctx = mp.get_context("spawn")
        self.stats = WorkerStats()
        self.solver_name = ""
        self._proc: Any = None
        self._conn: Connection | None = None
        self._ready = False
        self._spawned_at = 0.0
        self._seq = 0
        self._outstanding: tuple[int, float] | None = None  # (seq, submit time) at the child
        self._waiting: int | None = None  # seq whose caller still waits
        self._answer: tuple[str, Any] | None = None
        self._future: asyncio.Future[None] | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._pending_events: list[Event] = []
        self._dead = False

    # ------------------------------------------------------------------ lifecycle

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    @property
    def ready(self) -> bool:
        return self._ready and not self._dead

    def start(self) -> None:
        """Spawn the child (does not wait for it to build its solver)."""
        self._spawn()

    def attach(self, loop: asyncio.AbstractEventLoop) -> None:
        """Read answers from inside ``loop`` (needed by :meth:`solve`)."""
        self._loop = loop
        if self._conn is not None and not self._dead:
            loop.add_reader(self._conn.fileno(), self._on_readable)

    def wait_ready(self, timeout: float) -> bool:
        """Block until the child has built its solver (start-up, tests, benches)."""
        end = self._clock() + timeout
        while not self.ready:
            remaining = end - self._clock()
            if remaining <= 0 or self._conn is None or self._dead:
                return False
            self._pump(min(remaining, 0.1))
        return True

    def close(self, timeout: float = 1.0) -> None:
        """Stop the child (politely, then by force)."""
        proc, conn = self._proc, self._conn
        self._detach()
        if conn is not None:
            with contextlib.suppress(OSError, ValueError):
                conn.send(("stop",))
        if proc is not None:
            proc.join(timeout)
            if proc.is_alive():
                proc.kill()
                proc.join(timeout)
        if conn is not None:
            conn.close()
        self._proc = self._conn = None
        self._ready = False

    def reset(self) -> None:
        """Make the solver forget its warm start (e.g. after a long gap)."""
        self._send(("reset",))

    def _spawn(self) -> None:
        parent, child = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(
            target=_child_main,
            args=(child, self._vehicle, self._controller, self._factory),
            name="landerd-solver",
            daemon=True,
        )
        proc.start()
        child.close()  # the child's end lives in the child only: EOF when it dies
        self._proc, self._conn = proc, parent
        self._ready = False
        self._dead = False
        self._outstanding = None
        self._spawned_at = self._clock()
        if self._loop is not None:
            self._loop.add_reader(parent.fileno(), self._on_readable)

    def _detach(self) -> None:
        if self._loop is not None and self._conn is not None:
            with contextlib.suppress(ValueError, OSError):
                self._loop.remove_reader(self._conn.fileno())

    def _kill(self) -> None:
        self._detach()
        if self._proc is not None and self._proc.is_alive():
            self._proc.kill()
        if self._proc is not None:
            self._proc.join(1.0)
        if self._conn is not None:
            self._conn.close()
        self._proc = self._conn = None
        self._ready = False
        self._dead = True
        self._outstanding = None
        self._resolve(("dead", None))

    def check(self, now: float | None = None) -> tuple[Event, ...]:
        """Detect a dead, hung or never-ready child and replace it. Call once per tick."""
        now = self._clock() if now is None else now
        events, self._pending_events = self._pending_events, []
        if self._proc is None and not self._dead:
            return tuple(events)  # never started, or closed
        if not self._dead:
            if self._proc is not None and not self._proc.is_alive():
                code = self._proc.exitcode
                self.stats.deaths += 1
                events.append(Event(now, "worker_died", f"solver process exited ({code})"))
                self._kill()
            elif self._outstanding is not None and now - self._outstanding[1] > self.hang_timeout:
                self.stats.hangs += 1
                events.append(
                    Event(now, "worker_hung", f"no answer for {now - self._outstanding[1]:.1f} s")
                )
                self._kill()
            elif not self._ready and now - self._spawned_at > self.start_timeout:
                self.stats.start_timeouts += 1
                events.append(
                    Event(now, "worker_start_timeout", f"not ready after {self.start_timeout} s")
                )
                self._kill()
        if self._dead and now - self._spawned_at >= _RESPAWN_MIN_INTERVAL:
            self.stats.restarts += 1
            self._spawn()
            events.append(
                Event(now, "worker_restarted", "solver process restarted", {"pid": self.pid})
            )
        return tuple(events)

    # ------------------------------------------------------------------ solving

    def _send(self, msg: tuple) -> bool:
        if self._conn is None or self._dead:
            return False
        try:
            self._conn.send(msg)
            return True
        except (OSError, ValueError):  # broken pipe: the child is gone
            self._mark_dead("pipe closed on send")
            return False

    def _submit(self, problem: ControlProblem) -> WorkerOutcome | int:
        self._drain()  # an answer that came late may have freed the worker
        if self._dead or self._conn is None:
            return WorkerOutcome(None, "dead", 0.0)
        if not self._ready:
            self.stats.not_ready += 1
            return WorkerOutcome(None, "starting", 0.0)
        if self._outstanding is not None:
            self.stats.busy += 1
            return WorkerOutcome(None, "busy", 0.0)
        self._seq += 1
        seq = self._seq
        if not self._send(("solve", seq, problem)):
            return WorkerOutcome(None, "dead", 0.0)
        self.stats.submitted += 1
        self._outstanding = (seq, self._clock())
        self._waiting = seq
        self._answer = None
        return seq

    def _finish(self, seq: int, started: float) -> WorkerOutcome:
        latency = self._clock() - started
        answer, self._answer = self._answer, None
        self._waiting = None
        if answer is None:
            self.stats.late += 1
            return WorkerOutcome(None, "late", latency, seq)
        kind, payload = answer
        if kind == "solved":
            self.stats.answered += 1
            return WorkerOutcome(payload, "", latency, seq)
        return WorkerOutcome(None, kind, latency, seq)  # "error" or "dead"

    async def solve(self, problem: ControlProblem, deadline: float) -> WorkerOutcome:
        """Submit and await the answer until ``deadline`` (monotonic); never raises."""
        started = self._clock()
        submitted = self._submit(problem)
        if isinstance(submitted, WorkerOutcome):
            return submitted
        if self._loop is None:
            self.attach(asyncio.get_running_loop())
        self._future = asyncio.get_running_loop().create_future()
        try:
            await asyncio.wait_for(self._future, timeout=max(0.0, deadline - self._clock()))
        except TimeoutError:
            pass
        finally:
            self._future = None
        return self._finish(submitted, started)

    def solve_blocking(self, problem: ControlProblem, timeout: float) -> WorkerOutcome:
        """As :meth:`solve`, blocking the calling thread (tests, benches)."""
        started = self._clock()
        submitted = self._submit(problem)
        if isinstance(submitted, WorkerOutcome):
            return submitted
        end = started + timeout
        while self._answer is None and not self._dead:
            remaining = end - self._clock()
            if remaining <= 0:
                break
            self._pump(remaining)
        return self._finish(submitted, started)

    # ------------------------------------------------------------------ receiving

    def _pump(self, timeout: float) -> None:
        conn = self._conn
        if conn is None:
            return
        try:
            if conn.poll(timeout):
                self._drain()
        except (OSError, ValueError):
            self._mark_dead("pipe error")

    def _on_readable(self) -> None:
        self._drain()

    def _drain(self) -> None:
        conn = self._conn
        while conn is not None and not self._dead:
            try:
                if not conn.poll(0):
                    return
                msg = conn.recv()
            except (EOFError, OSError, ValueError):
                self._mark_dead("pipe closed")
                return
            except Exception as exc:  # unpicklable garbage: a bug, not a reason to die
                self.stats.errors += 1
                self._pending_events.append(Event(self._clock(), "worker_bad_message", repr(exc)))
                continue
            self._handle(msg)

    def _handle(self, msg: tuple) -> None:
        kind = msg[0]
        if kind == "ready":
            self._ready = True
            self.solver_name = msg[1]
            self._pending_events.append(
                Event(self._clock(), "worker_ready", f"solver {msg[1]} ready", {"pid": self.pid})
            )
        elif kind in ("solved", "error"):
            seq = msg[1]
            if self._outstanding is not None and self._outstanding[0] == seq:
                self._outstanding = None
            if kind == "error":
                self.stats.errors += 1
                self._pending_events.append(Event(self._clock(), "solver_exception", msg[2]))
            if seq == self._waiting:
                self._resolve((kind, msg[2] if kind == "solved" else None))
            else:
                self.stats.discarded += 1
        elif kind == "fatal":
            self._pending_events.append(Event(self._clock(), "worker_fatal", msg[1]))
            self._mark_dead("fatal: " + msg[1])

    def _mark_dead(self, why: str) -> None:
        """EOF or a broken pipe: reap now so the next :meth:`check` restarts the child."""
        if self._dead:
            return
        self.stats.deaths += 1
        code = None
        if self._proc is not None:
            self._proc.join(0.05)
            code = self._proc.exitcode
        self._pending_events.append(
            Event(self._clock(), "worker_died", f"solver process lost: {why} (exit {code})")
        )
        self._kill()

    def _resolve(self, answer: tuple[str, Any]) -> None:
        if self._waiting is None:
            return
        self._answer = answer
        if self._future is not None and not self._future.done():
            self._future.set_result(None)
