"""The daemon: one asyncio process wiring VICON, MAVLink, the control step, the solver worker,
the flight recorder and the control socket. Only this module knows both the core and ``io``.

One tick (``daemon.rate_hz``, on a monotonic schedule ``t0 + k / rate``, so no drift):

    worker.check -> Observations (newest poses, telemetry) -> Pilot.prepare -> worker.solve
    (until the tick's deadline) -> Pilot.finish -> setpoint to ArduPilot, actions carried out
    -> recorder.record_step -> WATCHDOG=1 and "healthy" for the companion heartbeat.

Besides the tick: every accepted VICON pose is recorded raw and the drone's, once it passes
the estimator's plausibility gate (landerd/estimator/pose_gate.py), is forwarded as ODOMETRY
at ``daemon.odometry_rate_hz`` (sent as it arrives, so that it adds no latency; the link
limits the rate), and the control socket answers ``arm``/``land``/``abort``/``identify``/``status``.

Safety rules that live here:
- on start the vehicle may already be airborne: nothing is commanded until an operator command
  is accepted, and ``ARM`` is carried out only within ``_ARM_WINDOW`` of an operator ``arm``;
- a parameter check the link refuses (GUID_OPTIONS, angle boost) refuses ``arm``/``land``
  with the link's message, which names the parameter and the value needed;
- a lost solver process aborts the mission (``Pilot.command(ABORT)``: go-around to hold, the
  pilot's fallback flying until the new worker is ready); three losses within a minute, or ten
  control-step exceptions in a row, hand the vehicle to ArduPilot's LAND (no more setpoints);
- SIGTERM/SIGINT: stop commanding; an airborne vehicle in GUIDED is switched to LAND or to
  the hold mode (``daemon.shutdown_mode``), and ODOMETRY keeps flowing while it is airborne
  (``daemon.shutdown_odometry``); the flight log is closed. A daemon that starts and
  finds the vehicle airborne in GUIDED (it was restarted mid-flight) does the same;
- every failure is a counted, logged event and the loop carries on.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import signal
import sys
import time
from collections import Counter, deque
from collections.abc import Callable
from typing import Any

import numpy as np
import structlog

from landerd.config import Config, config_warnings, to_dict
from landerd.controller.worker import DEFAULT_FACTORY, SolverWorker, WorkerOutcome
from landerd.estimator.pose_gate import GateLimits, PoseGate
from landerd.io.autopilot_readiness import Readiness
from landerd.io.control import ControlServer
from landerd.io.jsonable import to_jsonable
from landerd.io.mavlink import MavlinkLink
from landerd.io.recorder import Recorder
from landerd.io.sdnotify import Notifier
from landerd.io.vicon import ViconReceiver
from landerd.mission.machine import not_ready_reason
from landerd.pilot import Pilot
from landerd.types import Action, Command, Event, LandedState, Observations, Pose, StepResult

log = structlog.get_logger("landerd.daemon")

_ARM_WINDOW = 10.0  # s beyond mission.arm_retry_time in which an ARM action is carried out
_WORKER_LOST = ("worker_died", "worker_hung", "worker_start_timeout")
_WARNING_KINDS = frozenset(
    (
        *_WORKER_LOST,
        "worker_fatal",
        "worker_bad_message",
        "solver_exception",
        "solver_failure",
        "pilot_error",
        "link_lost",
        "statustext",
        "abort",
        "bad_parameter",
        "odometry_gate_burst",
    )
)
_STATS_WINDOW = 3000  # ticks of jitter / latency kept for the percentiles
_STEP_FAILURES_HANDOVER = 10  # consecutive control-step exceptions: hand the vehicle to ArduPilot
_WORKER_LOSSES_HANDOVER = (3, 60.0)  # this many solver losses within this many s: LAND
_GATE_BURST = (10, 1.0)  # this many poses kept from the EKF within this many s: a warning
_SHUTDOWN_MODE_WAIT = 2.0  # s to see the mode change acknowledged on the way out


class TickStats:
    """Tick schedule error and VICON-to-setpoint latency over a sliding window."""

    def __init__(self) -> None:
        self.ticks = 0
        self.late_ticks = 0  # started more than max_tick_lag ticks late
        self.skipped_slots = 0  # schedule slots dropped to catch up (no burst of ticks)
        self.setpoints = 0
        self.step_errors = 0
        # (tick start, value) pairs, so that a window can be asked for (``since``)
        self.jitter: deque[tuple[float, float]] = deque(maxlen=_STATS_WINDOW)
        self.latency: deque[tuple[float, float]] = deque(maxlen=_STATS_WINDOW)
        self.tick_time: deque[tuple[float, float]] = deque(maxlen=_STATS_WINDOW)

    def summary(self, since: float = -math.inf) -> dict[str, Any]:
        def values(pairs: deque[tuple[float, float]]) -> list[float]:
            return [v for t, v in pairs if t >= since]

        def pct(pairs: deque[tuple[float, float]], q: float) -> float | None:
            v = values(pairs)
            return float(np.percentile(v, q)) if v else None

        jitter = values(self.jitter)
        return {
            "ticks": self.ticks,
            "late_ticks": self.late_ticks,
            "skipped_slots": self.skipped_slots,
            "setpoints": self.setpoints,
            "step_errors": self.step_errors,
            "jitter_p50": pct(self.jitter, 50),
            "jitter_p99": pct(self.jitter, 99),
            "jitter_max": max(jitter) if jitter else None,
            "window_ticks": len(jitter),
            "latency_p50": pct(self.latency, 50),
            "latency_p99": pct(self.latency, 99),
            "tick_time_p99": pct(self.tick_time, 99),
        }


class Daemon:
    """Owns every adapter and the loop; ``await Daemon(config).run()`` until SIGTERM/SIGINT."""

    def __init__(
        self,
        config: Config,
        *,
        worker_factory: str = DEFAULT_FACTORY,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.cfg = config
        self.clock = clock
        d = config.daemon
        self.period = 1.0 / d.rate_hz
        self.counters: Counter[str] = Counter()
        self.stats = TickStats()
        self.notifier = Notifier()
        self.pilot = Pilot(config)
        self.worker = SolverWorker(
            config.vehicle,
            config.controller,
            factory=worker_factory,
            start_timeout=d.worker_start_timeout,
            hang_timeout=max(2.0, 10 * self.period),
            clock=clock,
        )
        self.vicon = ViconReceiver(config.vicon, listener=self._on_pose, clock=clock)
        self.link = MavlinkLink(config.mavlink, odometry_rate_hz=d.odometry_rate_hz, clock=clock)
        self.odometry_gate = PoseGate(GateLimits.drone(config.estimator))
        self._gate_burst_t = -math.inf
        self.recorder: Recorder | None = None  # opened in run(): its thread starts at once
        self.live: Any = None  # the Foxglove live view (io/foxglove_process), if configured
        self.control = ControlServer(d.socket, self._on_command)
        self.ready = False
        self._stop = asyncio.Event()
        self._stop_reason = ""
        self._arm_requested_at: float | None = None
        self._commanding = False  # an operator command was accepted: we fly the vehicle
        self._healthy = False
        self._step_failures = 0
        self._worker_losses: list[float] = []
        self._handed_over = False  # we gave the vehicle to ArduPilot's LAND: send nothing
        self._flights = 0
        self._velocity: tuple[float, np.ndarray] | None = None  # (t, world velocity estimate)
        self._drone_arrival: dict[float, float] = {}  # pose.t -> arrival (for latency)
        self._actions: dict[Action, asyncio.Task[Any]] = {}
        self._tasks: list[asyncio.Task[Any]] = []

    # ------------------------------------------------------------------ running

    async def run(self) -> int:
        """Start everything, fly until told to stop, leave the vehicle safe. Exit code."""
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, self.request_stop, sig.name)
        try:
            await self._start()
        except Exception as exc:
            log.error("start_failed", error=str(exc))
            await self._close()
            return 1
        self._tasks = [
            asyncio.create_task(self._control_loop(), name="control-loop"),
            asyncio.create_task(self._readiness(), name="readiness"),
        ]
        for task in self._tasks:
            task.add_done_callback(self._task_ended)
        await self._stop.wait()
        log.info("stopping", reason=self._stop_reason)
        await self._shutdown()
        return 0 if self._stop_reason in ("SIGTERM", "SIGINT", "requested") else 1

    def _task_ended(self, task: asyncio.Task[Any]) -> None:
        """A core task must not end on its own; if one does, stop (systemd restarts us)."""
        if task.cancelled() or self._stop.is_set():
            return
        exc = task.exception()
        if exc is None and task.get_name() == "readiness":
            return  # its job is done
        self._count("task_died", f"{task.get_name()}: {exc!r}")
        self.request_stop(f"{task.get_name()} ended")

    def request_stop(self, reason: str = "requested") -> None:
        self._stop_reason = reason
        self._stop.set()

    async def _start(self) -> None:
        d = self.cfg.daemon
        self.live = self._open_live_view()
        self.recorder = Recorder(
            self.cfg.recorder,
            metadata={"config": to_dict(self.cfg)},
            sinks=[self.live.publish] if self.live is not None else [],
        )
        self.link.on_attitude = self._record_attitude
        self.worker.start()
        self.worker.attach(asyncio.get_running_loop())
        await self.vicon.start()
        await self.control.start()
        await self.link.open()
        log.info(
            "started",
            rate_hz=d.rate_hz,
            mavlink=self.cfg.mavlink.url,
            vicon_port=self.vicon.port,
            socket=d.socket,
            log_file=str(self.recorder.path),
            worker_pid=self.worker.pid,
        )

    def _open_live_view(self) -> Any:
        """The Foxglove server fed by the recorder, if configured; failing to serve is counted
        and logged, never fatal (a viewer must not keep the daemon from flying)."""
        fg = self.cfg.foxglove
        if not fg.enabled:
            return None
        from landerd.io.foxglove_process import FoxgloveProcess

        for key, message in config_warnings(fg, "foxglove."):
            log.warning("config_warning", key=key, message=message)
        try:
            return FoxgloveProcess(fg).start()
        except OSError as exc:
            self._count("foxglove_failed", f"{fg.host}:{fg.port}: {exc}")
            return None

    async def _readiness(self) -> None:
        """READY=1 once the autopilot is linked (parameters read and checked) and poses arrive."""
        while await self.link.wait_ready(5.0) is None:
            log.info("waiting_for_autopilot", url=self.link.url)
        self._adopt(self.link.readiness)
        await self._secure_orphan()
        while not self._drone_pose_fresh(self.clock()):
            await asyncio.sleep(0.05)
        self.ready = True
        refused = self.refused
        self.notifier.ready(f"refused: {refused}" if refused else "linked, receiving poses")
        log.info("ready", refused=refused)

    async def _secure_orphan(self) -> None:
        """Found airborne in GUIDED with nobody commanding it (we were restarted mid-flight):
        after GUID_TIMEOUT ArduPilot only levels it, so hand it to LAND / hold as on SIGTERM.
        A mode change to a safer mode, never an arm."""
        if self._commanding or not self._airborne() or self.link.telemetry.mode != "GUIDED":
            return
        self._count("orphaned_guided", "airborne in GUIDED at start: handing it to ArduPilot")
        await self._safe_mode("start")

    async def _safe_mode(self, why: str) -> bool:
        """LAND or the hold mode (daemon.shutdown_mode), acknowledged within a bound."""
        land = self.cfg.daemon.shutdown_mode == "land"
        mode = "LAND" if land else self.cfg.mavlink.hold_mode
        try:
            result = await asyncio.wait_for(
                self.link.land() if land else self.link.hold(), _SHUTDOWN_MODE_WAIT
            )
            ok, text = result.ok, str(result)
        except Exception as exc:
            ok, text = False, f"{type(exc).__name__}: {exc}"
        log.warning("safe_mode", why=why, mode=mode, acknowledged=ok, result=text)
        if self.recorder is not None:
            self.recorder.record(
                "/landerd/actions", self.clock(), {"safe_mode": mode, "why": why, "ok": ok}
            )
        return ok

    def _adopt(self, readiness: Readiness | None) -> None:
        """Take a parameter verdict: the hover throttle for the pilot, a refusal counted."""
        if readiness is None:
            return
        if readiness.hover_throttle is not None:
            self.pilot.set_hover_throttle(readiness.hover_throttle)
        if not readiness.ok:
            self._count("autopilot_refused", readiness.message())
        for warning in readiness.warnings:
            log.warning("autopilot_warning", message=warning)

    @property
    def refused(self) -> str | None:
        """The parameter refusal (names the parameter and the value needed), or None."""
        r = self.link.readiness  # re-read by the link after every cut, and by _recheck_params
        return None if r is None or r.ok else r.message()

    async def _recheck_params(self) -> None:
        """A refused operator command re-reads the parameters (configure-autopilot may have run)."""
        self._adopt(await self.link.recheck_readiness())

    def _drone_pose_fresh(self, now: float) -> bool:
        pose = self.vicon.drone
        return pose is not None and now - pose.t < self.cfg.daemon.pose_timeout

    # ------------------------------------------------------------------ the loop

    async def _control_loop(self) -> None:
        d = self.cfg.daemon
        t0 = self.clock()
        k = 0
        while not self._stop.is_set():
            k += 1
            scheduled = t0 + k * self.period
            # always yield, however late: a loop whose ticks overran never let the signal
            # handlers, the control socket or the link run (SIGTERM went unanswered)
            await asyncio.sleep(max(0.0, scheduled - self.clock()))
            start = self.clock()
            lag = start - scheduled
            self.stats.jitter.append((start, lag))
            if lag >= self.period:  # missed whole slots: drop them, never a burst of ticks
                missed = int(lag // self.period)
                k += missed
                scheduled += missed * self.period
                self.stats.skipped_slots += missed
            late = lag > d.max_tick_lag * self.period
            if late:
                self.stats.late_ticks += 1
            # The solve gets its budget from when the tick really started (a tick woken late
            # must not hand the worker an expired deadline), but never the next tick's slot.
            deadline = min(start + d.solve_budget * self.period, scheduled + 0.95 * self.period)
            ok = False
            try:
                ok = await self._tick(start, deadline)
            except Exception as exc:  # a bug in the wiring: counted, the loop lives
                self.stats.step_errors += 1
                self._count("tick_failed", f"{type(exc).__name__}: {exc}")
            self.stats.ticks += 1
            self.stats.tick_time.append((start, self.clock() - start))
            self._healthy = ok and not late
            self.link.report_health(self._healthy, self.clock())
            if self._healthy:
                self.notifier.watchdog()

    async def _tick(self, now: float, deadline: float) -> bool:
        """One control step; True if it ran clean (the loop is healthy)."""
        for event in self.worker.check(now):
            self._event(event)
            if event.kind in _WORKER_LOST:
                self._worker_lost(now, event.kind)
        for event in self.link.drain_events():
            self._event(event)
        tel = self.link.telemetry
        self._record_telemetry(now)
        obs = Observations(
            drone=self.vicon.drone,
            platform=self.vicon.platform,
            obstacles=self.vicon.obstacles(now, max_age=self.cfg.mission.platform_lost_age),
            telemetry=tel if self.link.connected else None,
        )
        clean = True
        problem = None
        try:
            problem = self.pilot.prepare(now, obs)
        except Exception as exc:
            clean = False
            self._count("prepare_failed", f"{type(exc).__name__}: {exc}")
        outcome: WorkerOutcome | None = None
        if problem is not None:
            outcome = await self.worker.solve(problem, deadline)
            if outcome.reason:
                self.counters[f"solve_{outcome.reason}"] += 1
        try:
            result = self.pilot.finish(now, outcome.solution if outcome is not None else None)
        except Exception as exc:
            self._step_failed(now, exc)
            return False
        self._step_failures = 0 if clean else self._step_failures
        self._carry_out(now, result, obs.drone)
        if result.estimate is not None:
            self._velocity = (now, np.array(result.estimate[3:6]))
        assert self.recorder is not None
        if not self.recorder.record_step(result, obs):
            self.counters["record_dropped"] += 1
        for event in result.events:
            self._event(event)
        self.recorder.record("/landerd/health", now, self._pilot_health(now))
        if outcome is not None and outcome.reason:
            self.recorder.record(
                "/landerd/solve", now, {"reason": outcome.reason, "latency": outcome.latency}
            )
        return clean

    def _pilot_health(self, now: float) -> dict[str, Any]:
        try:
            return dict(self.pilot.health(now))
        except Exception as exc:  # status must answer even if the pilot cannot
            return {"error": f"{type(exc).__name__}: {exc}"}

    def _record_attitude(
        self, now: float, euler: np.ndarray, rates: np.ndarray, time_boot_ms: int
    ) -> None:
        """Each ATTITUDE at its arrival (50 Hz): the rate response `landerd identify` fits."""
        if self.recorder is not None:
            self.recorder.record_mavlink(
                "ATTITUDE", now, {"euler": euler, "body_rates": rates, "time_boot_ms": time_boot_ms}
            )

    def _record_telemetry(self, now: float) -> None:
        assert self.recorder is not None
        tel = self.link.telemetry
        st = self.link.status
        self.recorder.record_mavlink(
            "TELEMETRY",
            now,
            {
                "connected": st.connected,
                "armed": tel.armed,
                "mode": tel.mode,
                "landed": tel.landed.name,
                "euler": tel.euler,
                "body_rates": tel.body_rates,
                "attitude_t": tel.attitude_t,
                "specific_force": tel.specific_force,
                "imu_t": tel.imu_t,
                "ekf_position": st.position,
                "ekf_velocity": st.velocity,
                "ekf_flags": st.ekf_flags,
            },
        )

    def _step_failed(self, now: float, exc: Exception) -> None:
        self.stats.step_errors += 1
        self._step_failures += 1
        self._count("step_failed", f"{type(exc).__name__}: {exc}")
        if self._step_failures == _STEP_FAILURES_HANDOVER and self._airborne():
            self._hand_over("the control step keeps failing")

    def _carry_out(self, now: float, result: StepResult, drone: Pose | None) -> None:
        sp = result.setpoint
        if sp is not None and self.refused is None and self._commanding and not self._handed_over:
            sent = self.clock()
            if self.link.send_setpoint(sp, sent):
                self.stats.setpoints += 1
                if self.recorder is not None:  # when it left (the tick's t is the solve's start)
                    self.recorder.record_mavlink(
                        "SET_ATTITUDE_TARGET",
                        sent,
                        {"body_rates": sp.body_rates, "thrust_norm": sp.thrust_norm},
                    )
                arrival = self._drone_arrival.get(drone.t) if drone is not None else None
                if arrival is not None:
                    self.stats.latency.append((now, self.clock() - arrival))
            else:
                self.counters["setpoint_not_sent"] += 1
        for action in result.actions:
            self._start_action(action)

    # ------------------------------------------------------------------ actions

    def _start_action(self, action: Action) -> None:
        if self._handed_over and action in (Action.ARM, Action.SET_MODE_GUIDED):
            self._count("action_ignored", f"{action.value}: the vehicle was handed to LAND")
            return
        if action is Action.ARM:
            t = self._arm_requested_at
            window = self.cfg.mission.arm_retry_time + _ARM_WINDOW
            if t is None or self.clock() - t > window:
                self._count("arm_ignored", "ARM requested without an operator arm command")
                return
        running = self._actions.get(action)
        if running is not None and not running.done():
            return  # the same request is still being acknowledged
        self._actions[action] = asyncio.create_task(self._action(action), name=action.value)

    async def _action(self, action: Action) -> None:
        try:
            result = await self.link.perform(action)
            ok, text = result.ok, str(result)
        except Exception as exc:  # the link should not raise; if it does, it is counted
            ok, text = False, f"{type(exc).__name__}: {exc}"
            result = None
        if action is Action.ARM:
            # the mission decides: wait for telemetry, ask again later, or give up in ArduPilot's
            # words (its texts; our own reason when it never answered)
            texts = (result.texts or (result.reason,)) if result is not None else (text,)
            transient = result.transient if result is not None else True
            self.pilot.arm_result(self.clock(), ok, () if ok else texts, transient)
        assert self.recorder is not None
        self.recorder.record(
            "/landerd/actions", self.clock(), {"action": action.value, "ok": ok, "result": text}
        )
        if ok:
            log.info("action_done", action=action.value, result=text)
        else:
            self._count(f"action_failed_{action.value}", text)

    def _worker_lost(self, now: float, kind: str) -> None:
        """First rung: abort to hold on the fallback; a solver that keeps dying: LAND."""
        n, window = _WORKER_LOSSES_HANDOVER
        self._worker_losses = [t for t in self._worker_losses if now - t < window] + [now]
        if len(self._worker_losses) >= n and self._airborne():
            self._hand_over(f"solver lost {n} times in {window:g} s")
        else:
            self._abort(now, f"solver process lost ({kind})")

    def _hand_over(self, why: str) -> None:
        """The last rung: ArduPilot's LAND; no more setpoints until an operator command."""
        self._count("handover_to_autopilot", f"{why}: LAND")
        self._handed_over = True
        self._start_action(Action.SET_MODE_LAND)

    def _abort(self, now: float, why: str) -> None:
        accepted, reason = self.pilot.command(now, Command.ABORT)
        self._event(Event(now, "abort", why, {"accepted": accepted, "reason": reason}), count=False)

    def _airborne(self) -> bool:
        tel = self.link.telemetry
        return tel.armed and tel.landed is not LandedState.ON_GROUND

    # ------------------------------------------------------------------ VICON

    def _on_pose(self, role: str, name: str, pose: Pose) -> None:
        arrival = self.clock()
        if self.recorder is not None and not self.recorder.record_pose(name, pose):
            self.counters["record_dropped"] += 1
        if role != "drone" or not self._plausible(pose, arrival):
            return
        self._drone_arrival[pose.t] = arrival
        if len(self._drone_arrival) > 64:
            for t in list(self._drone_arrival)[:32]:
                del self._drone_arrival[t]
        # Forwarded as it arrives (no added latency); the link limits it to odometry_rate_hz.
        # The velocity is the estimator's, while fresh (ArduPilot wants one with every pose).
        vel = None
        if self._velocity is not None and arrival - self._velocity[0] < 3 * self.period:
            vel = self._velocity[1]
        self.link.send_odometry(pose, vel, arrival)

    def _plausible(self, pose: Pose, arrival: float) -> bool:
        """The estimator's gate on the pose ArduPilot's EKF would be given; rejections are
        counted by reason (status ``odometry``), a burst of them is a warning event."""
        verdict = self.odometry_gate.check(pose.t, pose.position, pose.euler, arrival)
        if verdict.kind == "reset":  # a new stream (VICON re-calibrated): tell the EKF
            self.link.odometry_reset()
            self._count("odometry_gate_reset", f"forwarding a new pose stream: {verdict.why}")
        if verdict.accepted:
            return True
        gate = self.odometry_gate
        if gate.counts[verdict.kind] == 1:  # the first of each kind is worth a line
            log.warning("odometry_rejected", reason=verdict.kind, message=verdict.why)
        n, window = _GATE_BURST
        if gate.rejections_since(arrival - window) >= n and arrival - self._gate_burst_t > window:
            self._gate_burst_t = arrival
            rejected = {k: v for k, v in gate.counts.items() if v}
            self._count(
                "odometry_gate_burst", f"{n}+ poses not forwarded in {window:g} s: {rejected}"
            )
        return False

    # ------------------------------------------------------------------ control socket

    async def _on_command(self, cmd: str, args: dict[str, Any]) -> dict[str, Any]:
        if cmd == "status":
            since = args.get("since")
            return self.status(float(since) if isinstance(since, (int, float)) else -math.inf)
        now = self.clock()
        if cmd in ("arm", "land"):
            if not self.ready:
                return {"ok": False, "error": "not ready: waiting for the autopilot link and poses"}
            if self.refused:
                with contextlib.suppress(Exception):
                    await self._recheck_params()
            if self.refused:
                return {"ok": False, "error": self.refused}
        command = Command(cmd)
        accepted, reason = self.pilot.command(now, command)
        self._event(
            Event(now, "operator_command", cmd, {"accepted": accepted, "reason": reason}),
            count=False,
        )
        if not accepted:
            return {"ok": False, "error": reason}
        self._commanding = True
        self._handed_over = False
        if command is Command.ARM:
            self._arm_requested_at = now
            self._flights += 1
            if self._flights > 1 and self.recorder is not None:
                self.recorder.new_flight()  # one file per flight
            return await self._arm_outcome(reason)
        return {"ok": True, "message": reason or "accepted", "phase": self.pilot.phase}

    async def _arm_outcome(self, accepted: str) -> dict[str, Any]:
        """The reply to `arm` waits for the vehicle's answer: armed, or refused for good (in
        ArduPilot's words), within the mission's retry time and arm timeout."""
        m = self.cfg.mission
        end = self.clock() + m.arm_retry_time + m.arm_timeout + 1.0
        while self.clock() < end:
            if self.link.telemetry.armed:
                return {"ok": True, "message": f"{accepted}: armed", "phase": self.pilot.phase}
            if self.pilot.phase != "TAKEOFF":
                return {"ok": False, "error": self.pilot.phase_reason, "phase": self.pilot.phase}
            await asyncio.sleep(0.05)
        return {"ok": False, "error": "arming not confirmed", "phase": self.pilot.phase}

    def status(self, since: float = -math.inf) -> dict[str, Any]:
        """Everything ``landerd status`` shows; loop percentiles over ticks from ``since``."""
        now = self.clock()
        tel = self.link.telemetry
        st = self.link.status
        drone, platform = self.vicon.drone, self.vicon.platform
        blocker = self.arm_blocker()
        return to_jsonable(
            {
                "phase": self.pilot.phase,
                "phase_reason": self.pilot.phase_reason,
                "ready": self.ready,
                "ready_to_arm": blocker is None,
                "arm_blocker": blocker,
                "refused": self.refused,
                "healthy": self._healthy,
                "commanding": self._commanding,
                "rate_hz": self.cfg.daemon.rate_hz,
                "link": {
                    "connected": st.connected,
                    "can_command": self.link.can_command,
                    "state_stale": st.state_stale,
                    "heartbeat_age": st.heartbeat_age,
                    "armed": tel.armed,
                    "mode": tel.mode,
                    "landed": tel.landed.name,
                    "ekf_position": st.position,
                    "prearm_ok": st.prearm_ok,
                    "prearm_reason": st.prearm_reason,
                    "statustexts": [text for _, _, text in st.statustexts[-5:]],
                    "counters": st.counters,
                },
                "vicon": self.vicon.status(),
                "odometry": {"accepted": self.odometry_gate.accepted, **self.odometry_gate.counts},
                "drone_pose_age": now - drone.t if drone else None,
                "platform_pose_age": now - platform.t if platform else None,
                "worker": {
                    "pid": self.worker.pid,
                    "ready": self.worker.ready,
                    "solver": self.worker.solver_name,
                    **self.worker.stats.as_dict(),
                },
                "loop": self.stats.summary(since),
                "pilot": self._pilot_health(now),
                "recorder": self.recorder.stats() if self.recorder is not None else None,
                "foxglove": self.live.stats() if self.live is not None else None,
                "counters": dict(self.counters),
            }
        )

    def arm_blocker(self) -> str | None:
        """Why `arm` would be refused now (None: it would be tried)."""
        if not self.ready:
            return "not ready: waiting for the autopilot link and poses"
        if self.refused:
            return self.refused
        # the last tick's telemetry, which the mission decides `arm` on: status never says
        # ready a tick before the mission would accept
        tel = self.pilot.telemetry
        if tel is None:
            return "not ready: no autopilot telemetry yet"
        if tel.prearm_ok is False and not tel.armed:
            return not_ready_reason(tel)
        return None

    # ------------------------------------------------------------------ events

    def _count(self, kind: str, message: str) -> None:
        """A failure of the daemon's own: counted, logged as a warning, recorded."""
        self._event(Event(self.clock(), kind, message), warn=True)

    def _event(self, event: Event, count: bool = True, warn: bool = False) -> None:
        if count:
            self.counters[event.kind] += 1
        warn = warn or event.kind in _WARNING_KINDS
        (log.warning if warn else log.info)(
            event.kind, message=event.message, t=round(event.t, 3), **event.data
        )
        if self.recorder is not None:
            self.recorder.record(
                "/landerd/events",
                event.t,
                {"kind": event.kind, "message": event.message, "data": event.data},
            )

    # ------------------------------------------------------------------ shutdown

    async def _shutdown(self) -> None:
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        # No more setpoints from here on. Leave an airborne vehicle we flew in a safe mode.
        self.link.report_health(False, self.clock())  # companion heartbeat stops too
        tel = self.link.telemetry
        if self._airborne() and tel.mode == "GUIDED":
            await self._safe_mode("shutdown")
        # ArduPilot's LAND / hold navigates on our ODOMETRY: keep the poses flowing (the VICON
        # receiver forwards them) until it is down or daemon.shutdown_odometry has passed.
        end = self.clock() + self.cfg.daemon.shutdown_odometry
        while self._airborne() and self.link.connected and self.clock() < end:
            await asyncio.sleep(0.1)
        if self._airborne():
            log.warning("shutdown_while_airborne", mode=self.link.telemetry.mode)
        for task in self._actions.values():
            task.cancel()
        await self._close()

    async def _close(self) -> None:
        self.notifier.stopping()
        with contextlib.suppress(Exception):
            await self.control.close()
        with contextlib.suppress(Exception):
            self.vicon.close()
        with contextlib.suppress(Exception):
            self.worker.close()
        with contextlib.suppress(Exception):
            await self.link.close()
        if self.recorder is not None:
            try:
                self.recorder.close()
                log.info("log_closed", file=str(self.recorder.path), **self.recorder.stats())
            except Exception as exc:
                log.error("log_close_failed", error=str(exc))
        if self.live is not None:
            with contextlib.suppress(Exception):
                self.live.close()
        self.notifier.close()


def serve(cfg: Config, log_level: str = "info", worker_factory: str = DEFAULT_FACTORY) -> int:
    """Run the daemon until SIGTERM/SIGINT (``landerd run``, :mod:`landerd.cli.run`).
    ``worker_factory`` is for the fault harness (landerd/cli/faults_daemon.py), never a
    command-line option: the production daemon imports no code named on its command line."""
    from landerd.io.logs import configure_logging, flush_logs

    configure_logging(log_level)
    # The recorder and log threads encode JSON; a 5 ms GIL switch interval would let them
    # delay the control loop's wake-up by that much. 1 ms keeps the tick on time.
    sys.setswitchinterval(0.001)
    try:
        daemon = Daemon(cfg, worker_factory=worker_factory)
        code = asyncio.run(daemon.run())
    except Exception as exc:  # a failure to even build the daemon: say what, exit non-zero
        log.exception("daemon_failed", error=str(exc))
        code = 1
    flush_logs()
    return code
