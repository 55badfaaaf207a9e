"""ArduPilot over MAVLink: :class:`MavlinkLink`, the asyncio link the daemon and
``landerd configure-autopilot`` use (its docstring is the API).

Frames convert in ``frames.py``, messages are built and read by ``mavlink_codec.py``, the
parameters' verdict is ``autopilot_readiness.py``; bytes move in ``mavlink_transport.py``;
pymavlink (MAVLink 2, ardupilotmega) packs, parses and signs.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections import Counter, deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from landerd.io.autopilot_readiness import READINESS_PARAMS, Readiness, readiness_verdict
from landerd.io.mavlink_codec import (
    COPTER_MODES,
    FORCE_DISARM_MAGIC,
    MAV_RESULT_NAMES,
    decode_attitude,
    decode_highres_imu,
    decode_local_position,
    encode_odometry,
    encode_setpoint,
    heartbeat_state,
    load_signing_key,
)
from landerd.io.mavlink_transport import Transport, make_transport
from landerd.types import (
    ARMING_TEXT_PREFIXES,
    Action,
    Event,
    LandedState,
    Pose,
    Setpoint,
    Telemetry,
)

if TYPE_CHECKING:
    from landerd.config import LinkConfig


@dataclass(frozen=True, slots=True)
class CommandResult:
    """The outcome of one command. ``result`` is the MAV_RESULT (None: refused locally / no ack)."""

    ok: bool
    command: str
    result: int | None = None
    texts: tuple[str, ...] = ()  # STATUSTEXTs that arrived with a refusal ("Arm: ...")
    reason: str = ""
    final: bool = False  # refused here for a reason that asking again will not change

    @property
    def transient(self) -> bool:
        """Not accepted, but worth asking again later: the autopilot's FAILED or
        TEMPORARILY_REJECTED, no answer at all, or a link still re-reading state."""
        if self.ok or self.final:
            return False
        return self.result is None or self.result in (
            mavlink2.MAV_RESULT_FAILED,
            mavlink2.MAV_RESULT_TEMPORARILY_REJECTED,
        )

    def __str__(self) -> str:
        if self.ok:
            return f"{self.command}: ACCEPTED"
        extra = f" ({'; '.join(self.texts)})" if self.texts else ""
        return f"{self.command}: {self.reason}{extra}"


@dataclass(frozen=True, slots=True)
class LinkStatus:
    """What the link knows beyond Telemetry (position from the EKF, health, counters)."""

    connected: bool  # an autopilot HEARTBEAT within link_timeout
    state_stale: bool  # True until streams and parameters are (re-)read after connect / a cut
    heartbeat_age: float | None
    position: np.ndarray | None  # world, from LOCAL_POSITION_NED (the autopilot's EKF)
    velocity: np.ndarray | None
    position_t: float | None
    system_status: int | None
    ekf_flags: int | None
    origin_acknowledged: bool  # GPS_GLOBAL_ORIGIN seen
    prearm_ok: bool | None  # SYS_STATUS pre-arm check health (None: not reported)
    prearm_reason: str  # the newest "PreArm: ..." / "Arm: ..." STATUSTEXT
    statustexts: tuple[tuple[float, int, str], ...]  # newest last: (t, severity, text)
    counters: dict[str, int]


_STATUSTEXT_KEEP = 50
_EVENT_KEEP = 500
_REFUSAL_TEXT_GRACE = 0.1  # s: ArduPilot sends "Arm: ..." texts ~1 ms after the FAILED ack
# s without a GPS_GLOBAL_ORIGIN after sending ours: ask whether it took (REQUEST_MESSAGE); it is
# sent again only when the autopilot has none (recording C's first, before the EKF, was ignored)
_ORIGIN_CHECK = 2.0
_ORIGIN_ANSWER = 1.0  # s for the GPS_GLOBAL_ORIGIN that answers the request
_PREARM_ASK = 5.0  # s between RUN_PREARM_CHECKS while the pre-arm checks fail (fresh reasons)
_SENSOR_PREARM = mavlink2.MAV_SYS_STATUS_PREARM_CHECK
_SUPERVISE_PERIOD = 0.1  # s
_REBOOT_STEP_MS = 1000  # time_boot_ms falling by more than this = the autopilot restarted


class MavlinkLink:
    """ArduPilot over MAVLink 2 for the daemon and the tools; never raises into the event loop.

    API::

        link = MavlinkLink(cfg.mavlink, odometry_rate_hz=cfg.daemon.odometry_rate_hz)
        await link.open()                     # TransportError on a bad URL/device, else runs
        readiness = await link.wait_ready(10) # first HEARTBEAT, streams requested, params read
                                              # -> Readiness (None: no autopilot in time)
        link.report_health(True, now)         # every tick; the 1 Hz HEARTBEAT flows only while
                                              # the last report is healthy and < health_timeout
        link.telemetry                        # Telemetry, world/FLU (mode, armed, landed, ...)
        link.status                           # LinkStatus: position, ekf, counters, stale flag
        link.can_command                      # linked and state re-read since the last cut
        link.send_setpoint(sp, now)           # SET_ATTITUDE_TARGET 0x80; False = not sent
        link.send_odometry(pose, vel, now)    # ODOMETRY, limited to odometry_rate_hz
        await link.perform(Action.ARM)        # or set_mode("GUIDED"), arm(), disarm(),
                                              # force_disarm(), land(), hold() -> CommandResult
        await link.arm_until_accepted(30)     # ARM re-tried every 2 s while pre-arm fails
        await link.read_params(names) / set_param(name, value)
        await link.recheck_readiness()        # re-read the four parameters -> Readiness | None
        link.drain_events()                   # Events since the last call (link lost, texts)
        await link.close()

    The constructor raises ValueError for an unreadable signing key file, ``open()``
    TransportError for a bad URL or device; nothing raises after that.

    After a link cut (no HEARTBEAT for ``link_timeout``, or an autopilot reboot seen in
    ATTITUDE.time_boot_ms) ``can_command`` is False until the
    link has re-requested the streams and re-read the parameters; meanwhile ARM, GUIDED and
    setpoints are refused, LAND / hold / disarm are still tried. Every malformed, foreign or
    unexpected message only increments ``status.counters``.
    """

    def __init__(
        self,
        config: LinkConfig,
        *,
        odometry_rate_hz: float = 40.0,
        clock: Callable[[], float] = time.monotonic,
        url: str | None = None,
    ) -> None:
        self.config = config
        self.url = url or config.url
        self.odometry_rate_hz = odometry_rate_hz
        self._clock = clock
        self._t0 = clock()
        self._mav = mavlink2.MAVLink(
            _FrameWriter(self), config.source_system, config.source_component
        )
        self._mav.robust_parsing = True
        self._transport: Transport | None = None
        self._tasks: list[asyncio.Task] = []
        self.counters: Counter[str] = Counter()
        self._events: deque[Event] = deque(maxlen=_EVENT_KEEP)
        # autopilot state
        self._mode = "UNKNOWN"
        self._armed = False
        self._landed = LandedState.UNDEFINED
        self._euler: np.ndarray | None = None
        self._rates: np.ndarray | None = None
        self._attitude_t: float | None = None
        self._specific_force: np.ndarray | None = None  # the newest HIGHRES_IMU's, FLU
        self._imu_t: float | None = None
        # every ATTITUDE as it arrives (t, euler, body rates FLU, time_boot_ms): the recorder's,
        # for `landerd identify` (the tick's telemetry has the rates at 10 Hz only)
        self.on_attitude: Callable[[float, np.ndarray, np.ndarray, int], None] | None = None
        self._position: np.ndarray | None = None
        self._velocity: np.ndarray | None = None
        self._position_t: float | None = None
        self._system_status: int | None = None
        self._ekf_flags: int | None = None
        self._last_heartbeat: float | None = None
        self._connected = False
        self._stale = True
        self._refreshing: asyncio.Task | None = None
        self._ready = asyncio.Event()
        self.readiness: Readiness | None = None
        self.params: dict[str, float] = {}
        self._param_types: dict[str, int] = {}
        self._param_waiters: dict[str, list[asyncio.Future]] = {}
        self._pending: dict[int, asyncio.Future] = {}
        self._command_locks: dict[int, asyncio.Lock] = {}
        self._texts: deque[tuple[float, int, str]] = deque(maxlen=_STATUSTEXT_KEEP)
        self._text_seq = 0
        self._text_chunks: dict[int, list[str]] = {}
        self._origin_ack = False
        self._origin_sent_t: float | None = None
        self._origin_checking: asyncio.Task | None = None
        self._prearm_ok: bool | None = None
        self._prearm_reason = ""
        self._prearm_asked_t = -math.inf
        self._prearm_asking: asyncio.Task | None = None
        self._prearm_cmd_ok = True  # False once the autopilot says it has no RUN_PREARM_CHECKS
        self._boot_ms_seen: int | None = None
        # our side
        self._healthy = False
        self._health_t = -math.inf
        self._odom_due = -math.inf
        self._odom_last_t = -math.inf
        self._odom_reset = 0
        if config.signing_key_file:
            self._setup_signing(load_signing_key(config.signing_key_file))

    # ------------------------------------------------------------------ lifecycle

    async def open(self) -> None:
        """Open the transport and start the heartbeat and supervisor tasks."""
        self._transport = make_transport(self.url)
        await self._transport.start(self._on_bytes)
        loop = asyncio.get_running_loop()
        self._tasks = [
            loop.create_task(self._heartbeat_loop(), name="mavlink-heartbeat"),
            loop.create_task(self._supervise_loop(), name="mavlink-supervise"),
        ]

    async def close(self) -> None:
        for task in [*self._tasks, self._refreshing, self._origin_checking, self._prearm_asking]:
            if task is not None:
                task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        self._tasks = []
        if self._transport is not None:
            self._transport.close()
            self._transport = None

    async def wait_ready(self, timeout: float) -> Readiness | None:
        """Wait for the first full state read after connect; None if it did not happen in time."""
        try:
            await asyncio.wait_for(self._ready.wait(), timeout)
        except TimeoutError:
            return None
        return self.readiness

    async def recheck_readiness(self) -> Readiness | None:
        """Re-read the readiness parameters now (after configure-autopilot ran, say)."""
        values = await self.read_params(READINESS_PARAMS)
        if any(v is None for v in values.values()):
            return None
        self.readiness = readiness_verdict(values, self.config.guid_timeout)
        return self.readiness

    # ------------------------------------------------------------------ state

    @property
    def telemetry(self) -> Telemetry:
        return Telemetry(
            t=self._last_heartbeat if self._last_heartbeat is not None else self._clock(),
            armed=self._armed,
            mode=self._mode,
            landed=self._landed,
            euler=None if self._euler is None else self._euler.copy(),
            body_rates=None if self._rates is None else self._rates.copy(),
            attitude_t=self._attitude_t,
            specific_force=None if self._specific_force is None else self._specific_force.copy(),
            imu_t=self._imu_t,
            prearm_ok=self._prearm_ok,
            prearm_reason=self._prearm_reason,
        )

    @property
    def connected(self) -> bool:
        return self._connected

    @property
    def local_address(self) -> tuple[str, int] | None:
        """The bound UDP address (``udpin:HOST:0`` picks a free port)."""
        return getattr(self._transport, "local_address", None)

    @property
    def can_command(self) -> bool:
        return self._connected and not self._stale

    @property
    def hover_throttle(self) -> float | None:
        return self.readiness.hover_throttle if self.readiness is not None else None

    @property
    def status(self) -> LinkStatus:
        now = self._clock()
        counters = dict(self.counters)
        if self._transport is not None:
            counters.update({f"transport_{k}": v for k, v in self._transport.counters.items()})
        return LinkStatus(
            connected=self._connected,
            state_stale=self._stale,
            heartbeat_age=None if self._last_heartbeat is None else now - self._last_heartbeat,
            position=None if self._position is None else self._position.copy(),
            velocity=None if self._velocity is None else self._velocity.copy(),
            position_t=self._position_t,
            system_status=self._system_status,
            ekf_flags=self._ekf_flags,
            origin_acknowledged=self._origin_ack,
            prearm_ok=self._prearm_ok,
            prearm_reason=self._prearm_reason,
            statustexts=tuple(self._texts),
            counters=counters,
        )

    def drain_events(self) -> list[Event]:
        out = list(self._events)
        self._events.clear()
        return out

    def report_health(self, healthy: bool, now: float | None = None) -> None:
        """The daemon's verdict on its control loop; gates the companion HEARTBEAT."""
        self._healthy = bool(healthy)
        self._health_t = self._clock() if now is None else now

    # ------------------------------------------------------------------ streams out

    def send_setpoint(self, setpoint: Setpoint, now: float | None = None) -> bool:
        """SET_ATTITUDE_TARGET (type_mask 0x80, FRD rates, thrust_norm). False: not sent."""
        now = self._clock() if now is None else now
        if not self.can_command:
            self.counters["setpoint_refused_link"] += 1
            return False
        if now - setpoint.t > self.config.guid_timeout:
            # Mirror of GUID_TIMEOUT: never re-send a command the control loop stopped renewing.
            self.counters["setpoint_stale"] += 1
            return False
        values = np.append(np.asarray(setpoint.body_rates, dtype=float), setpoint.thrust_norm)
        if values.shape != (4,) or not np.all(np.isfinite(values)):
            self.counters["setpoint_invalid"] += 1
            return False
        msg = encode_setpoint(
            setpoint, self._boot_ms(now), self.config.target_system, self.config.target_component
        )
        return self._send(msg, "setpoints_sent")

    def send_odometry(
        self, pose: Pose, velocity_world: np.ndarray | None = None, now: float | None = None
    ) -> bool:
        """Forward a mocap pose as ODOMETRY, at most ``odometry_rate_hz``; False: not sent."""
        now = self._clock() if now is None else now
        if pose.t <= self._odom_last_t:
            self.counters["odometry_not_newer"] += 1
            return False
        if now < self._odom_due:
            return False  # rate limit, not an error
        arrays = [pose.position, pose.euler] + ([] if velocity_world is None else [velocity_world])
        if not all(np.all(np.isfinite(np.asarray(a, dtype=float))) for a in arrays):
            self.counters["odometry_invalid"] += 1
            return False
        period = 1.0 / self.odometry_rate_hz
        # Keep the average rate when poses arrive off-beat, but never two closer than half a
        # period (no burst at the start or after a gap).
        self._odom_due = max(self._odom_due + period, now + 0.5 * period)
        self._odom_last_t = pose.t
        if velocity_world is None:
            self.counters["odometry_without_velocity"] += 1
        msg = encode_odometry(pose, velocity_world, int(pose.t * 1e6), self._odom_reset)
        return self._send(msg, "odometry_sent")

    def odometry_reset(self) -> None:
        """Tell ArduPilot the pose source jumped (increments ODOMETRY.reset_counter)."""
        self._odom_reset = (self._odom_reset + 1) % 256

    def send_gps_origin(self) -> bool:
        c = self.config
        msg = mavlink2.MAVLink_set_gps_global_origin_message(
            c.target_system,
            round(c.origin_lat * 1e7),
            round(c.origin_lon * 1e7),
            round(c.origin_alt * 1000),
            0,
        )
        self._origin_sent_t = self._clock()
        return self._send(msg, "origin_sent")

    # ------------------------------------------------------------------ commands

    async def perform(self, action: Action) -> CommandResult:
        """Carry out a control-step Action."""
        if action is Action.ARM:
            return await self.arm()
        if action is Action.DISARM:
            return await self.disarm()
        if action is Action.FORCE_DISARM:
            return await self.force_disarm()
        if action is Action.SET_MODE_GUIDED:
            return await self.set_mode("GUIDED")
        if action is Action.SET_MODE_LAND:
            return await self.land()
        if action is Action.SET_MODE_HOLD:
            return await self.hold()
        return CommandResult(False, str(action), reason="unknown action")

    async def set_mode(self, name: str) -> CommandResult:
        if name not in COPTER_MODES:
            return CommandResult(False, f"SET_MODE {name}", reason="unknown ArduCopter mode")
        # Entering GUIDED hands us the vehicle: only with a fresh view of its state.
        return await self.command(
            f"SET_MODE {name}",
            mavlink2.MAV_CMD_DO_SET_MODE,
            (mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, COPTER_MODES[name]),
            needs_fresh_state=name == "GUIDED",
        )

    async def land(self) -> CommandResult:
        return await self.set_mode("LAND")

    async def hold(self) -> CommandResult:
        return await self.set_mode(self.config.hold_mode)

    async def arm(self) -> CommandResult:
        return await self.command(
            "ARM", mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, (1,), needs_fresh_state=True
        )

    async def arm_until_accepted(self, within: float, interval: float = 2.0) -> CommandResult:
        """ARM, tried again every ``interval`` s while ArduPilot answers FAILED or
        TEMPORARILY_REJECTED, for at most ``within`` s. Its pre-arm checks take time to settle
        after the EKF is ready: recording C needed 10 attempts, 18.5 s ("Arm: Accels
        inconsistent", then "Arm: Gyros inconsistent"). A local refusal returns at once."""
        end = self._clock() + within
        retry = (mavlink2.MAV_RESULT_FAILED, mavlink2.MAV_RESULT_TEMPORARILY_REJECTED)
        while True:
            result = await self.arm()
            if result.ok or result.result not in retry or self._clock() + interval > end:
                return result
            self.counters["arm_retries"] += 1
            await asyncio.sleep(interval)

    async def disarm(self) -> CommandResult:
        return await self.command("DISARM", mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, (0, 0))

    async def force_disarm(self) -> CommandResult:
        """Motors off now, even in flight (touchdown)."""
        return await self.command(
            "FORCE_DISARM", mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, (0, FORCE_DISARM_MAGIC)
        )

    async def request_message_interval(self, msg_id: int, rate_hz: float) -> CommandResult:
        return await self.command(
            f"SET_MESSAGE_INTERVAL {msg_id}",
            mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
            (msg_id, round(1e6 / rate_hz)),
        )

    async def command(
        self,
        name: str,
        command: int,
        params: Sequence[float],
        *,
        needs_fresh_state: bool = False,
    ) -> CommandResult:
        """COMMAND_LONG with ack tracking: ``command_retries`` attempts of ``command_timeout``."""
        if self._transport is None:
            return CommandResult(False, name, reason="link not open", final=True)
        if needs_fresh_state:
            if not self.can_command:
                why = "no autopilot heartbeat" if not self._connected else "state not re-read yet"
                return CommandResult(False, name, reason=f"refused: {why} (after connect or a cut)")
            if self.readiness is None or not self.readiness.ok:
                # ARM and GUIDED are how landerd starts to fly: never with the wrong parameters.
                if self.readiness is None:
                    return CommandResult(False, name, reason="parameters not read yet")
                return CommandResult(False, name, reason=self.readiness.message(), final=True)
        # An ack names only the command id: one of each in flight, later ones queue behind it.
        lock = self._command_locks.setdefault(command, asyncio.Lock())
        async with lock:
            return await self._command_once(name, command, params)

    async def _command_once(
        self, name: str, command: int, params: Sequence[float]
    ) -> CommandResult:
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        loop = asyncio.get_running_loop()
        future: asyncio.Future = loop.create_future()
        self._pending[command] = future
        text_seq = self._text_seq
        result: int | None = None
        try:
            for attempt in range(self.config.command_retries):
                msg = mavlink2.MAVLink_command_long_message(
                    self.config.target_system,
                    self.config.target_component,
                    command,
                    min(attempt, 255),
                    *p,
                )
                self._send(msg, "commands_sent")
                try:
                    result = await asyncio.wait_for(
                        asyncio.shield(future), self.config.command_timeout
                    )
                    break
                except TimeoutError:
                    self.counters["command_timeouts"] += 1
        finally:
            self._pending.pop(command, None)
        if result is None:
            return CommandResult(
                False, name, reason=f"no COMMAND_ACK after {self.config.command_retries} attempts"
            )
        if result == mavlink2.MAV_RESULT_ACCEPTED:
            return CommandResult(True, name, result)
        await asyncio.sleep(_REFUSAL_TEXT_GRACE)
        new = self._text_seq - text_seq
        texts = tuple(t for _, _, t in list(self._texts)[-new:]) if new > 0 else ()
        return CommandResult(False, name, result, texts, MAV_RESULT_NAMES.get(result, str(result)))

    # ------------------------------------------------------------------ parameters

    async def read_params(self, names: Iterable[str]) -> dict[str, float | None]:
        """PARAM_REQUEST_READ by name, ``param_retries`` rounds; None for what never came."""
        names = list(dict.fromkeys(names))
        got: dict[str, float | None] = dict.fromkeys(names)
        for _ in range(self.config.param_retries):
            missing = [n for n in names if got[n] is None]
            if not missing:
                break
            waits = {n: self._param_future(n) for n in missing}
            for n in missing:
                self._send(
                    mavlink2.MAVLink_param_request_read_message(
                        self.config.target_system, self.config.target_component, n.encode(), -1
                    ),
                    "param_requests_sent",
                )
            done, _ = await asyncio.wait(waits.values(), timeout=self.config.param_timeout)
            for n, fut in waits.items():
                if fut in done and not fut.cancelled():
                    got[n] = fut.result()
                else:
                    self._drop_param_future(n, fut)
        return got

    async def set_param(self, name: str, value: float) -> float | None:
        """PARAM_SET, confirmed by the PARAM_VALUE echo; returns the echoed value (None: none)."""
        ptype = self._param_types.get(name, mavlink2.MAV_PARAM_TYPE_REAL32)
        for _ in range(self.config.param_retries):
            fut = self._param_future(name)
            self._send(
                mavlink2.MAVLink_param_set_message(
                    self.config.target_system,
                    self.config.target_component,
                    name.encode(),
                    float(value),
                    ptype,
                ),
                "param_sets_sent",
            )
            try:
                return await asyncio.wait_for(fut, self.config.param_timeout)
            except TimeoutError:
                self._drop_param_future(name, fut)
        return None

    def _param_future(self, name: str) -> asyncio.Future:
        fut = asyncio.get_running_loop().create_future()
        self._param_waiters.setdefault(name, []).append(fut)
        return fut

    def _drop_param_future(self, name: str, fut: asyncio.Future) -> None:
        waiters = self._param_waiters.get(name, [])
        if fut in waiters:
            waiters.remove(fut)
        fut.cancel()

    # ------------------------------------------------------------------ background tasks

    async def _heartbeat_loop(self) -> None:
        period = 1.0 / self.config.heartbeat_hz
        msg = mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
            mavlink2.MAV_AUTOPILOT_INVALID,
            0,
            0,
            mavlink2.MAV_STATE_ACTIVE,
            3,
        )
        while True:
            now = self._clock()
            if self._healthy and now - self._health_t <= self.config.health_timeout:
                self._send(msg, "heartbeats_sent")
            else:
                self.counters["heartbeats_withheld"] += 1
            await asyncio.sleep(period)

    async def _supervise_loop(self) -> None:
        while True:
            try:
                self._supervise(self._clock())
            except Exception:  # a bug here must not stop the link
                self.counters["supervisor_errors"] += 1
            await asyncio.sleep(_SUPERVISE_PERIOD)

    def _supervise(self, now: float) -> None:
        if (
            self._connected
            and self._last_heartbeat is not None
            and now - self._last_heartbeat > self.config.link_timeout
        ):
            self._connected = False
            self._stale = True
            self.counters["link_lost"] += 1
            self._event(
                now, "link_lost", f"no autopilot HEARTBEAT for {self.config.link_timeout} s"
            )
        if (
            self._connected
            and self._stale
            and (self._refreshing is None or self._refreshing.done())
        ):
            self._refreshing = asyncio.get_running_loop().create_task(self._refresh())
        if self.config.send_origin and self._connected and not self._origin_ack:
            if self._origin_sent_t is None:
                self.send_gps_origin()
            elif now - self._origin_sent_t >= _ORIGIN_CHECK and _idle(self._origin_checking):
                self._origin_checking = self._spawn(self._check_origin())
        if (
            self.can_command
            and self._prearm_ok is False
            and not self._armed
            and self._prearm_cmd_ok
            and now - self._prearm_asked_t >= _PREARM_ASK
            and _idle(self._prearm_asking)
        ):
            self._prearm_asked_t = now
            self._prearm_asking = self._spawn(self._ask_prearm())

    def _spawn(self, coro: Any) -> asyncio.Task:
        return asyncio.get_running_loop().create_task(coro)

    async def _check_origin(self) -> None:
        """Did our origin take? Ask for GPS_GLOBAL_ORIGIN; send it again only if none comes."""
        await self.command(
            "REQUEST_MESSAGE GPS_GLOBAL_ORIGIN",
            mavlink2.MAV_CMD_REQUEST_MESSAGE,
            (mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,),
        )
        end = self._clock() + _ORIGIN_ANSWER
        while not self._origin_ack and self._clock() < end:
            await asyncio.sleep(0.05)
        if not self._origin_ack and self._connected:
            self.counters["origin_resent"] += 1
            self.send_gps_origin()

    async def _ask_prearm(self) -> None:
        """MAV_CMD_RUN_PREARM_CHECKS: ArduPilot answers with "PreArm: <reason>" texts, so the
        operator sees today's reason, not the one of its 30 s periodic report."""
        result = await self.command("RUN_PREARM_CHECKS", mavlink2.MAV_CMD_RUN_PREARM_CHECKS, ())
        if result.result in (mavlink2.MAV_RESULT_UNSUPPORTED, mavlink2.MAV_RESULT_DENIED):
            self._prearm_cmd_ok = False

    async def _refresh(self) -> None:
        """(Re-)read what we must know before commanding: stream rates and parameters."""
        c = self.config
        streams = (
            (mavlink2.MAVLINK_MSG_ID_ATTITUDE, c.attitude_hz),
            (mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU, c.imu_hz),
            (mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, c.local_position_hz),
            (mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, c.extended_sys_state_hz),
            (mavlink2.MAVLINK_MSG_ID_SYS_STATUS, c.sys_status_hz),
            (mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT, c.ekf_status_hz),
        )
        for msg_id, rate in streams:
            result = await self.request_message_interval(msg_id, rate)
            if not result.ok:
                self.counters["stream_request_failed"] += 1
        values = await self.read_params(READINESS_PARAMS)
        if any(v is None for v in values.values()):
            self.counters["refresh_failed"] += 1
            return  # the supervisor retries while the link stays up
        self.readiness = readiness_verdict(values, c.guid_timeout)
        if not self._connected:
            return
        self._stale = False
        self._ready.set()
        self._event(self._clock(), "link_ready", self.readiness.message())

    # ------------------------------------------------------------------ receive

    def feed(self, data: bytes, now: float | None = None) -> None:
        """Bytes as received (the transport calls this; a tlog replay may too)."""
        self._on_bytes(data, now)

    def _on_bytes(self, data: bytes, now: float | None = None) -> None:
        now = self._clock() if now is None else now
        try:
            msgs = self._mav.parse_buffer(data) or []
        except Exception:
            self.counters["bad_data"] += 1
            return
        for msg in msgs:
            try:
                self._dispatch(msg, now)
            except Exception:
                self.counters["handler_errors"] += 1

    def _dispatch(self, msg: Any, now: float) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            self.counters["bad_signature" if "signature" in reason else "bad_data"] += 1
            return
        c = self.config
        if msg.get_srcSystem() != c.target_system or msg.get_srcComponent() != c.target_component:
            self.counters["foreign_source"] += 1
            return
        self.counters["received"] += 1
        handler = self._handlers.get(kind)
        if handler is None:
            self.counters["unhandled"] += 1
            return
        handler(self, msg, now)

    def _on_heartbeat(self, msg: Any, now: float) -> None:
        if msg.autopilot == mavlink2.MAV_AUTOPILOT_INVALID:
            self.counters["unexpected"] += 1  # another companion on the autopilot's ids
            return
        self._mode, self._armed = heartbeat_state(msg)
        self._system_status = int(msg.system_status)
        self._last_heartbeat = now
        pin = getattr(self._transport, "pin_peer", None)
        if pin is not None:
            pin()
        if not self._connected:
            self._connected = True
            self._event(now, "link_up", f"autopilot heartbeat, mode {self._mode}")

    def _on_attitude(self, msg: Any, now: float) -> None:
        raw = [msg.roll, msg.pitch, msg.yaw, msg.rollspeed, msg.pitchspeed, msg.yawspeed]
        if not all(math.isfinite(v) for v in raw):
            self.counters["invalid_value"] += 1
            return
        self._check_reboot(int(msg.time_boot_ms), now)
        self._euler, self._rates = decode_attitude(msg)
        self._attitude_t = now
        if self.on_attitude is not None:
            self.on_attitude(now, self._euler, self._rates, int(msg.time_boot_ms))

    def _on_highres_imu(self, msg: Any, now: float) -> None:
        force = decode_highres_imu(msg)
        if force is None:
            self.counters["invalid_value"] += 1
            return
        self._specific_force, self._imu_t = force, now

    def _check_reboot(self, boot_ms: int, now: float) -> None:
        """time_boot_ms going back means the autopilot restarted faster than link_timeout: its
        origin and streams are gone, so treat it as a cut (re-read, re-send the origin)."""
        last, self._boot_ms_seen = self._boot_ms_seen, boot_ms
        if last is None or boot_ms >= last - _REBOOT_STEP_MS:
            return
        self.counters["autopilot_reboots"] += 1
        self._stale = True
        self._origin_ack = False
        self._origin_sent_t = None
        self._prearm_ok = None
        self._event(now, "autopilot_rebooted", f"time_boot_ms went from {last} to {boot_ms}")

    def _on_local_position(self, msg: Any, now: float) -> None:
        raw = [msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz]
        if not all(math.isfinite(v) for v in raw):
            self.counters["invalid_value"] += 1
            return
        self._position, self._velocity = decode_local_position(msg)
        self._position_t = now

    def _on_extended_sys_state(self, msg: Any, now: float) -> None:
        try:
            self._landed = LandedState(msg.landed_state)
        except ValueError:
            self.counters["invalid_value"] += 1
            self._landed = LandedState.UNDEFINED

    def _on_statustext(self, msg: Any, now: float) -> None:
        text = _text(msg.text)
        chunk_id = int(getattr(msg, "id", 0) or 0)
        if chunk_id:
            parts = self._text_chunks.setdefault(chunk_id, [])
            parts.append(text)
            if len(text) >= 50 and len(parts) < 20:
                return  # more chunks follow
            text = "".join(self._text_chunks.pop(chunk_id))
        self._texts.append((now, int(msg.severity), text))
        self._text_seq += 1
        if text.startswith(ARMING_TEXT_PREFIXES):
            self._prearm_reason = text
        if msg.severity <= mavlink2.MAV_SEVERITY_WARNING:
            self._event(now, "statustext", text, {"severity": int(msg.severity)})

    def _on_command_ack(self, msg: Any, now: float) -> None:
        ours = (self.config.source_system, self.config.source_component)
        if msg.target_system and (msg.target_system, msg.target_component) != ours:
            self.counters["foreign_ack"] += 1  # the answer to another component's command
            return
        future = self._pending.get(msg.command)
        if future is None or future.done():
            self.counters["unexpected_ack"] += 1
            return
        if msg.result == mavlink2.MAV_RESULT_IN_PROGRESS:
            return
        future.set_result(int(msg.result))

    def _on_param_value(self, msg: Any, now: float) -> None:
        name = _text(msg.param_id)
        value = _float32(msg.param_value)
        if not math.isfinite(value):
            self.counters["invalid_value"] += 1
            return
        self.params[name] = value
        self._param_types[name] = int(msg.param_type)
        waiters = self._param_waiters.pop(name, [])
        for fut in waiters:
            if not fut.done():
                fut.set_result(value)

    def _on_gps_global_origin(self, msg: Any, now: float) -> None:
        if not self._origin_ack:
            self._event(now, "origin_set", "autopilot reports GPS_GLOBAL_ORIGIN")
        self._origin_ack = True

    def _on_ekf_status(self, msg: Any, now: float) -> None:
        self._ekf_flags = int(msg.flags)

    def _on_sys_status(self, msg: Any, now: float) -> None:
        """The pre-arm bit: ArduPilot runs its arming checks at 1 Hz and reports the verdict
        here (the reasons come as STATUSTEXTs)."""
        if not int(msg.onboard_control_sensors_present) & _SENSOR_PREARM:
            return  # this autopilot does not say: ARM will tell
        ok = bool(int(msg.onboard_control_sensors_health) & _SENSOR_PREARM)
        if ok != self._prearm_ok:
            self._event(
                now,
                "prearm_ready" if ok else "prearm_failing",
                "autopilot ready to arm" if ok else "autopilot pre-arm checks failing",
            )
            if ok:
                self._prearm_reason = ""  # yesterday's reason is no reason
            else:
                self._prearm_asked_t = -math.inf  # ask for the reason now
        self._prearm_ok = ok

    _handlers: ClassVar[dict[str, Callable[[MavlinkLink, Any, float], None]]] = {
        "HEARTBEAT": _on_heartbeat,
        "ATTITUDE": _on_attitude,
        "HIGHRES_IMU": _on_highres_imu,
        "LOCAL_POSITION_NED": _on_local_position,
        "EXTENDED_SYS_STATE": _on_extended_sys_state,
        "STATUSTEXT": _on_statustext,
        "COMMAND_ACK": _on_command_ack,
        "PARAM_VALUE": _on_param_value,
        "GPS_GLOBAL_ORIGIN": _on_gps_global_origin,
        "EKF_STATUS_REPORT": _on_ekf_status,
        "SYS_STATUS": _on_sys_status,
    }

    # ------------------------------------------------------------------ send plumbing

    def _write(self, buf: bytes | bytearray) -> None:
        if self._transport is None or not self._transport.send(bytes(buf)):
            self.counters["send_dropped"] += 1

    def _send(self, msg: Any, counter: str) -> bool:
        if self._transport is None:
            self.counters["send_dropped"] += 1
            return False
        before = self.counters["send_dropped"]
        try:
            self._mav.send(msg)
        except Exception:  # a packing error (e.g. a value out of its type's range)
            self.counters["send_errors"] += 1
            return False
        if self.counters["send_dropped"] != before:
            return False
        self.counters[counter] += 1
        return True

    def _setup_signing(self, key: bytes) -> None:
        signing = self._mav.signing
        signing.secret_key = key
        signing.sign_outgoing = True
        signing.allow_unsigned_callback = None  # unsigned and wrongly signed: rejected
        signing.link_id = self.config.signing_link_id
        # 10 us units since 2015-01-01, as the MAVLink signing spec and ArduPilot use
        signing.timestamp = int((time.time() - 1420070400) * 1e5)

    def _boot_ms(self, now: float) -> int:
        return int((now - self._t0) * 1000)

    def _event(self, t: float, kind: str, message: str, data: dict | None = None) -> None:
        self._events.append(Event(t, kind, message, data or {}))


class _FrameWriter:
    """The file pymavlink's MAVLink object writes each packed frame to."""

    def __init__(self, link: MavlinkLink) -> None:
        self._link = link

    def write(self, buf: bytes | bytearray) -> None:
        self._link._write(buf)


def _idle(task: asyncio.Task | None) -> bool:
    return task is None or task.done()


def _text(raw: Any) -> str:
    if isinstance(raw, (bytes, bytearray)):
        raw = raw.decode("utf-8", errors="replace")
    return str(raw).split("\x00", 1)[0]


def _float32(value: float) -> float:
    """A parameter's float32 as the shortest decimal that is the same float32 (0.39, not 0.38999)."""
    if not math.isfinite(value):
        return float(value)
    return float(np.format_float_positional(np.float32(value), unique=True, trim="-"))
