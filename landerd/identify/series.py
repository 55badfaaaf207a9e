"""Flight logs as the time series the identification needs, whatever wrote them.

Three sources, one :class:`FlightSeries`:

* a landerd MCAP flight file (``/landerd/step``): the setpoint sent each tick (body rates FLU,
  normalised thrust), the autopilot's telemetry (attitude and body rates with their own sample
  time ``attitude_t``) and the estimate (vertical velocity, attitude);
* an ArduPilot tlog (both directions): SET_ATTITUDE_TARGET sent by the companion (rates and
  thrust), ATTITUDE (body rates at the vehicle's ``time_boot_ms``), ATTITUDE_TARGET.thrust (the
  throttle applied), LOCAL_POSITION_NED (vz), PARAM_VALUE;
* an ArduPilot DataFlash log (.BIN): GUIA (the guided rate target as received), RATE (measured
  rates), CTUN.ThO (throttle out), XKF1.VD, ATT, PARM.

Rates are body FLU in rad/s (MAVLink's FRD converted here), times in seconds on one clock per
file. ``active`` holds the intervals in which the vehicle flew the rate commands (armed, in the
air, guided, commands fresh): only there is the command the input of the rate response.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

_FRD = np.array([1.0, -1.0, -1.0])  # FRD <-> FLU for body rates
_GUIDED = 4  # ArduCopter custom_mode
_MASK_ATTITUDE_IGNORE = 128
_MASK_RATES_IGNORE = 7
_FREE_AIR = 0.6  # m, centre height above which the thrust fit uses a sample (no ground effect)
_FLYING_PHASES = ("TAKEOFF", "HOLD", "IDENTIFY", "APPROACH", "TRACK", "DESCEND", "ABORT")


@dataclass
class FlightSeries:
    source: str
    cmd_t: np.ndarray  # (n,) s, when each rate command took effect
    cmd_rates: np.ndarray  # (n, 3) rad/s FLU
    meas_t: np.ndarray  # (m,) s
    meas_rates: np.ndarray  # (m, 3) rad/s FLU
    thr_t: np.ndarray  # (k,) s
    throttle: np.ndarray  # (k,) normalised throttle (thrust-as-thrust, 0..1)
    vz_t: np.ndarray  # (j,) s
    vz_up: np.ndarray  # (j,) m/s, climb positive
    tilt_cos: np.ndarray  # (j,) cos(roll) cos(pitch) at vz_t
    active: list[tuple[float, float]]  # intervals flown on the rate commands
    airborne: list[tuple[float, float]]  # intervals in the air (thrust fit)
    params: dict[str, float] = field(default_factory=dict)


def load_series(path: str | Path) -> FlightSeries:
    """Read a flight log by its kind (MCAP, tlog, DataFlash .BIN); ValueError if unknown."""
    path = Path(path)
    with open(path, "rb") as f:
        head = f.read(8)
    suffix = path.suffix.lower()
    if head.startswith(b"\x89MCAP"):
        return _from_mcap(path)
    if suffix == ".bin" or head[:2] == b"\xa3\x95":
        return _from_dataflash(path)
    if suffix == ".tlog":
        return _from_tlog(path)
    raise ValueError(f"{path}: not an MCAP flight file, a tlog or a DataFlash .BIN")


def _intervals(t: np.ndarray, ok: np.ndarray, max_gap: float) -> list[tuple[float, float]]:
    """Runs of ``ok`` samples (no gap over max_gap) as (start, end) intervals."""
    out: list[tuple[float, float]] = []
    start = prev = None
    for ti, oi in zip(t, ok, strict=True):
        if oi and start is not None and ti - prev <= max_gap:
            prev = ti
        elif oi:
            if start is not None and prev > start:
                out.append((start, prev))
            start = prev = ti
        else:
            if start is not None and prev > start:
                out.append((start, prev))
            start = prev = None
    if start is not None and prev > start:
        out.append((start, prev))
    return out


def _arrays(rows: Iterable[tuple[float, ...]], width: int) -> np.ndarray:
    a = np.array(list(rows), dtype=float)
    return a if a.size else np.zeros((0, width))


# -------------------------------------------------------------------------------- MCAP


def _from_mcap(path: Path) -> FlightSeries:
    from landerd.io.mcap_files import iter_messages

    cmd, meas, thr, vz, flying, identifying = [], {}, [], [], [], []
    # daemons that record them: every ATTITUDE as received, every setpoint when it was sent
    # (the step's setpoint carries the tick's start, a solve earlier)
    attitude: dict[float, Any] = {}
    sent: list[tuple[float, ...]] = []
    for m in iter_messages(path):
        if m.topic == "/mavlink/ATTITUDE" and isinstance(m.data, dict):
            if m.data.get("body_rates") is not None:
                boot = m.data.get("time_boot_ms")
                attitude[float(m.data["t"])] = (boot, m.data["body_rates"])
            continue
        if m.topic == "/mavlink/SET_ATTITUDE_TARGET" and isinstance(m.data, dict):
            sent.append((float(m.data["t"]), *m.data["body_rates"]))
            continue
        if m.topic != "/landerd/step" or not isinstance(m.data, dict):
            continue
        d = m.data
        t = float(d.get("t", math.nan))
        phase = str(d.get("phase", ""))
        sp = d.get("setpoint")
        tel = (d.get("observed") or {}).get("telemetry")
        est = d.get("estimate")
        fly = phase in _FLYING_PHASES and isinstance(sp, dict)
        flying.append((t, fly and isinstance(tel, dict) and bool(tel.get("armed"))))
        identifying.append((t, flying[-1][1] and phase == "IDENTIFY"))
        if isinstance(sp, dict):
            cmd.append((float(sp.get("t", t)), *sp["body_rates"]))
            thr.append((float(sp.get("t", t)), float(sp["thrust_norm"])))
        if isinstance(tel, dict) and tel.get("body_rates") is not None:
            ta = float(tel.get("attitude_t", tel.get("t", t)))
            meas[ta] = tel["body_rates"]
        if est is not None and len(est) == 12 and est[2] > _FREE_AIR:  # out of ground effect
            vz.append((t, est[5], math.cos(est[6]) * math.cos(est[7])))
    if len(attitude) > len(meas):
        # at their arrival: mapping time_boot_ms onto our clock (as for a tlog) did worse on
        # the stand-in, whose clock is a world thread that stalls and catches up under load
        meas = {t: rates for t, (_boot, rates) in attitude.items()}
    if sent:
        cmd = sent
    fl = _arrays(flying, 2)
    active = _intervals(fl[:, 0], fl[:, 1] > 0, max_gap=0.3) if fl.size else []
    airborne = active
    # a flight with the IDENTIFY phase (`identify --fly`): its steps only, in free air; takeoff
    # and landing add ground contact, where the rates do not follow the commands
    idf = _arrays(identifying, 2)
    if idf.size and np.any(idf[:, 1] > 0):
        active = _intervals(idf[:, 0], idf[:, 1] > 0, max_gap=0.3)
    c, th, v = _arrays(cmd, 4), _arrays(thr, 2), _arrays(vz, 3)
    mt = np.array(sorted(meas))
    mr = np.array([meas[k] for k in mt]) if mt.size else np.zeros((0, 3))
    return FlightSeries(
        source=f"mcap {path.name}",
        cmd_t=c[:, 0],
        cmd_rates=c[:, 1:4],
        meas_t=mt,
        meas_rates=mr,
        thr_t=th[:, 0],
        throttle=th[:, 1],
        vz_t=v[:, 0],
        vz_up=v[:, 1],
        tilt_cos=v[:, 2],
        active=active,
        airborne=airborne,
    )


# -------------------------------------------------------------------------------- tlog


def _from_tlog(path: Path) -> FlightSeries:
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    link = mavutil.mavlink_connection(str(path), robust_parsing=True)
    cmd, att, thr, pos, params, state = [], [], [], [], {}, []
    armed = guided = False
    landed = 0
    while True:
        msg = link.recv_match()
        if msg is None:
            break
        kind = msg.get_type()
        t = float(getattr(msg, "_timestamp", 0.0))
        src = msg.get_srcSystem(), msg.get_srcComponent()
        if kind == "SET_ATTITUDE_TARGET" and src != (1, 1):
            if msg.type_mask & _MASK_ATTITUDE_IGNORE and not msg.type_mask & _MASK_RATES_IGNORE:
                rates = np.array([msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate])
                cmd.append((t, *(rates * _FRD)))
            continue
        if src != (1, 1):
            continue
        if kind == "HEARTBEAT" and msg.type != 6:
            armed = bool(msg.base_mode & 128)
            guided = msg.custom_mode == _GUIDED
        elif kind == "EXTENDED_SYS_STATE":
            landed = msg.landed_state
        elif kind == "ATTITUDE":
            rates = np.array([msg.rollspeed, msg.pitchspeed, msg.yawspeed]) * _FRD
            att.append((t, msg.time_boot_ms / 1e3, *rates, msg.roll, msg.pitch))
            state.append((t, armed and guided and landed == 2))
        elif kind == "ATTITUDE_TARGET":
            thr.append((t, msg.time_boot_ms / 1e3, msg.thrust))
        elif kind == "LOCAL_POSITION_NED":
            pos.append((t, msg.time_boot_ms / 1e3, -msg.vz))
        elif kind == "PARAM_VALUE":
            params[msg.param_id] = float(msg.param_value)
    a, th, p, st = _arrays(att, 7), _arrays(thr, 3), _arrays(pos, 3), _arrays(state, 2)
    c = _arrays(cmd, 4)
    # the vehicle's clock on the tlog's: the least-delayed arrivals (a recorder stall delays
    # messages, never advances them), as a running minimum over 10 s windows
    offset = _clock_offset(a[:, 0], a[:, 1])
    t_att = a[:, 1] + offset(a[:, 1])
    # commands stay in force for GUID_TIMEOUT after the last one (no fresher than that)
    timeout = params.get("GUID_TIMEOUT", 3.0)
    fresh = np.zeros(len(t_att), dtype=bool)
    if c.size:
        j = np.searchsorted(c[:, 0], t_att) - 1
        fresh = (j >= 0) & (t_att - c[np.maximum(j, 0), 0] < min(timeout, 0.5))
    ok = (st[:, 1] > 0) & fresh
    airborne_ok = st[:, 1] > 0
    roll_pitch = {
        round(float(tb), 3): (r, q) for tb, r, q in zip(a[:, 1], a[:, 5], a[:, 6], strict=True)
    }
    tb_att = np.array(sorted(roll_pitch))
    tilt = np.array([math.cos(roll_pitch[k][0]) * math.cos(roll_pitch[k][1]) for k in tb_att])
    return FlightSeries(
        source=f"tlog {path.name}",
        cmd_t=c[:, 0],
        cmd_rates=c[:, 1:4],
        meas_t=t_att,
        meas_rates=a[:, 2:5],
        thr_t=th[:, 1] + offset(th[:, 1]),
        throttle=th[:, 2],
        vz_t=p[:, 1] + offset(p[:, 1]),
        vz_up=p[:, 2],
        tilt_cos=np.interp(p[:, 1], tb_att, tilt) if tb_att.size else np.ones(len(p)),
        active=_intervals(t_att, ok, max_gap=0.1),
        airborne=_intervals(t_att, airborne_ok, max_gap=0.1),
        params=params,
    )


def _clock_offset(
    t_recv: np.ndarray, t_boot: np.ndarray, window: float = 10.0
) -> Callable[[np.ndarray], np.ndarray]:
    """t_recv - t_boot's lower envelope per window, as a function of t_boot (interpolated)."""
    d = t_recv - t_boot
    if not d.size:
        return lambda tb: np.zeros_like(tb)
    edges = np.arange(t_boot.min(), t_boot.max() + window, window)
    centres, mins = [], []
    for lo in edges:
        sel = (t_boot >= lo) & (t_boot < lo + window)
        if sel.any():
            centres.append(lo + window / 2)
            mins.append(float(d[sel].min()))
    return lambda tb: np.interp(tb, centres, mins)


# --------------------------------------------------------------------------- DataFlash


def _from_dataflash(path: Path) -> FlightSeries:
    from pymavlink import DFReader

    log = DFReader.DFReader_binary(str(path))
    cmd, rate, thr, vz, att, params, modes, armed_t = [], [], [], [], [], {}, [], []
    while True:
        m = log.recv_match(type=["GUIA", "RATE", "CTUN", "XKF1", "ATT", "PARM", "MODE", "EV"])
        if m is None:
            break
        kind = m.get_type()
        t = m.TimeUS / 1e6
        if kind == "GUIA":
            rates = np.radians([m.RollRt, m.PitchRt, m.YawRt]) * _FRD
            cmd.append((t, *rates))
        elif kind == "RATE":
            rate.append((t, *(np.radians([m.R, m.P, m.Y]) * _FRD)))
        elif kind == "CTUN":
            thr.append((t, m.ThO))
        elif kind == "XKF1" and getattr(m, "C", 0) == 0:
            vz.append((t, -m.VD))
        elif kind == "ATT":
            att.append((t, math.cos(math.radians(m.Roll)) * math.cos(math.radians(m.Pitch))))
        elif kind == "PARM":
            params[m.Name] = float(m.Value)
        elif kind == "MODE":
            modes.append((t, m.Mode))
        elif kind == "EV":
            armed_t.append((t, m.Id))
    c, r, th, v, at = (
        _arrays(cmd, 4),
        _arrays(rate, 4),
        _arrays(thr, 2),
        _arrays(vz, 2),
        _arrays(att, 2),
    )
    # in guided with fresh GUIA targets and throttle up (airborne)
    thr_at = np.interp(r[:, 0], th[:, 0], th[:, 1]) if th.size else np.zeros(len(r))
    mode_at = np.zeros(len(r))
    for tm, mode in modes:
        mode_at[r[:, 0] >= tm] = mode
    fresh = np.zeros(len(r), dtype=bool)
    if c.size:
        j = np.searchsorted(c[:, 0], r[:, 0]) - 1
        fresh = (j >= 0) & (r[:, 0] - c[np.maximum(j, 0), 0] < 0.5)
    airborne = thr_at > 0.2
    ok = airborne & fresh & (mode_at == _GUIDED)
    return FlightSeries(
        source=f"dataflash {path.name}",
        cmd_t=c[:, 0],
        cmd_rates=c[:, 1:4],
        meas_t=r[:, 0],
        meas_rates=r[:, 1:4],
        thr_t=th[:, 0],
        throttle=th[:, 1],
        vz_t=v[:, 0],
        vz_up=v[:, 1],
        tilt_cos=np.interp(v[:, 0], at[:, 0], at[:, 1]) if at.size else np.ones(len(v)),
        active=_intervals(r[:, 0], ok, max_gap=0.3),
        airborne=_intervals(r[:, 0], airborne, max_gap=0.3),
        params=params,
    )
