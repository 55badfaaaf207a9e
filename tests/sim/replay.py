"""Replays recording A's command sequence (a real ArduCopter 4.7-dev SITL) against the stand-in.

``A_builtin_events.jsonl`` lists every command, parameter write and setpoint change the
recorder sent, with its time. From step 4 (GUIDED, arm, t = 42.48 s) on, each is sent to the
stand-in at the same time relative to that start, the 25 Hz SET_ATTITUDE_TARGET stream
included; the recorder's closed loops (climb-rate P loop to an altitude, PI altitude hold in
thrust mode) are re-run on the stand-in's own state with the recorded gains. Segments the
recorder started on an altitude (the disarm attempts during LAND) start on the same altitude
here, and the timeline continues from there. Skipped: the RC override from a second link
(the stand-in has no RC; its LOITER holds as with the stick centred, which the override did).

The result is a series at 50 Hz (truth and the stand-in's telemetry) plus every ack and
STATUSTEXT, for test_fidelity.py to measure as the recording's analysis did.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from landerd.sim.autopilot import ArduCopterStandIn
from landerd.sim.autopilot_arming import BootTimes
from landerd.sim.scenario import builtin
from landerd.sim.world import World
from tests.sim.standin_gcs import Gcs

DATA = Path(__file__).parent / "data" / "ardupilot_sitl"
STEP4 = 42.4819  # A: segment 4_guided_arm
REAL_HOVER_READ = 0.37519973516464233  # A: MOT_THST_HOVER read before the thrust-mode steps


def events(name: str = "A_builtin_events.jsonl") -> list[dict]:
    return [json.loads(line) for line in (DATA / name).read_text().splitlines()]


def summary(name: str = "A_builtin_summary.json") -> dict:
    return json.loads((DATA / name).read_text())


@dataclass
class Replay:
    vehicle: ArduCopterStandIn
    gcs: Gcs
    offset: float = 0.0  # stand-in time = recorded t + offset
    series: list[dict] = field(default_factory=list)
    segments: list[tuple[str, float, dict]] = field(default_factory=list)  # name, our t, event
    acks: list[tuple[str, int, int, float]] = field(default_factory=list)  # label, ours, real, t
    setpoint_sent: list[tuple[float, dict]] = field(default_factory=list)
    arm_t: float | None = None
    hover_read: float | None = None


REAL_HOVER_RATIO = 0.39 / 0.3675  # A: MOT_THST_HOVER at boot / the learned (true) hover


def _world(physics_rate: float) -> World:
    """The static scenario's airframe (mass +3 %, thrust -3 %, 30 ms motor lag, drag), no wind."""
    sc = builtin("static")
    sc = dataclasses.replace(
        sc,
        mocap=dataclasses.replace(sc.mocap, position_std=0.0, attitude_std=0.0),
        truth=dataclasses.replace(sc.truth, physics_rate=physics_rate),
    )
    return World(sc, seed=1)


def true_hover(world: World) -> float:
    veh, tr = world.truth_vehicle, world.scenario.truth
    return veh.mass * 9.80665 / (4 * world.vehicle.thrust_max * tr.thrust_scale)


class _Stream:
    """The recorder's SET_ATTITUDE_TARGET stream, open or closed loop."""

    def __init__(self) -> None:
        self.event: dict | None = None
        self.kind = "open"
        self.alt_ref = 0.0
        self.integral = 0.0
        self.hover = 0.5
        self.offset: float | None = None

    def set(self, e: dict, alt: float, hover: float) -> None:
        label = e.get("label", "")
        self.offset = None
        if e["thrust"] != "closed_loop" and (
            "MOT_THST_HOVER" in label or "hover+" in label or "hover-" in label
        ):
            self.offset = float(e["thrust"]) - REAL_HOVER_READ  # the recorder's hover +- 0.1
        keep_pi = self.kind == "pi" and "PI" in label
        self.event = e
        if e["thrust"] != "closed_loop":
            self.kind = "open"
        elif label.startswith("goto_alt"):
            self.kind = "goto"
            self.alt_ref = float(label.split()[1])
        else:
            self.kind = "pi"
            if not keep_pi:
                self.alt_ref, self.integral = alt, 0.0
        self.hover = hover

    def thrust(self, alt: float, vz_up: float, dt: float) -> float:
        e = self.event
        if self.kind == "open":
            return float(e["thrust"]) if self.offset is None else self.hover + self.offset
        vz_ref = float(np.clip(1.0 * (self.alt_ref - alt), -1.0, 1.0))
        if self.kind == "goto":  # climb-rate demand through the climb-rate mapping
            return 0.5 + vz_ref / 5.0 if vz_ref >= 0 else 0.5 + vz_ref / 3.0
        self.integral += 0.10 * (self.alt_ref - alt) * dt
        return float(np.clip(self.hover + 0.08 * (vz_ref - vz_up) + self.integral, 0.0, 1.0))


def run(loop_rate: float = 200.0, physics_rate: float = 200.0, until: float = 191.0) -> Replay:
    world = _world(physics_rate)
    # copter.parm defaults (GPS navigation), MOT_THST_HOVER off the true hover as much as in A
    v = ArduCopterStandIn(
        world,
        {"MOT_THST_HOVER": true_hover(world) * REAL_HOVER_RATIO},
        loop_rate=loop_rate,
        boot=BootTimes(gps_fix=3.0),  # A waited 40 s for GPS; the replay starts at step 4
    )
    g = Gcs(v)
    rep = Replay(v, g)
    for msg_id, hz in ((30, 50), (32, 50), (245, 5), (1, 2), (193, 2), (83, 50), (36, 50)):
        g.interval(msg_id, hz)
    # A's step 4 came 42 s after boot: the pre-arm checks had passed by then
    g.run(40.0, until=lambda: v.position_ok() and v.home_set and v.prearm_healthy)
    g.run(0.5)
    rep.offset = v.time - STEP4
    real_results = [e for e in events() if e["kind"] == "command_result" and e["t"] > STEP4]
    stream = _Stream()
    gear = world.vehicle.gear_height
    step = 1.0 / loop_rate
    next_send = next_sample = 0.0

    def agl() -> float:
        return float(world.truth[2] - gear)

    def advance_to(t_end: float, cond=None) -> None:
        nonlocal next_send, next_sample
        while v.time < t_end - 1e-9:
            if stream.event is not None and v.time >= next_send - 1e-9:
                send_setpoint()
            v.step(step)
            g._collect()
            if v.time >= next_sample - 1e-9:
                next_sample = v.time + 0.02
                sample()
            if cond is not None and cond():
                return

    def send_setpoint() -> None:
        nonlocal next_send
        e = stream.event
        x = world.truth
        thrust = stream.thrust(agl(), float(x[5]), 1.0 / 25.0)
        g.attitude_target(int(e["type_mask"]), tuple(e["rates"]), thrust)
        rep.setpoint_sent.append((v.time, {"mask": e["type_mask"], "thrust": thrust}))
        next_send = v.time + 1.0 / 25.0

    def sample() -> None:
        x = world.truth
        rep.series.append(
            {
                "t": v.time,
                "agl": float(x[2] - gear),
                "vz": float(x[5]),
                "rates_frd": (float(x[9]), -float(x[10]), -float(x[11])),
                "roll": float(x[6]),
                "tilt": float(np.degrees(np.arccos(np.cos(x[6]) * np.cos(x[7])))),
                "mode": v.mode,
                "armed": v.armed,
                "landed": int(v.landed_state()),
                "base_mode": v.base_mode(),
                "pwm": v.motor_pwm(),
                "contact": world.contact,
                "target_rates_frd": (
                    float(v._w_target[0]),
                    -float(v._w_target[1]),
                    -float(v._w_target[2]),
                ),
            }
        )

    result_i = 0
    for e in events():
        if e["t"] < STEP4 - 1e-6 or e["t"] > until:
            continue
        if e["kind"] == "segment" and "agl" in e:
            target = float(e["agl"])
            if target <= 0.0:
                advance_to(v.time + 30.0, cond=lambda: not v.armed)
            else:
                advance_to(v.time + 60.0, cond=lambda t=target: agl() <= t)
            rep.offset = v.time - e["t"]
        elif e["kind"] in ("segment", "tx", "setpoint", "setpoint_stop"):
            advance_to(e["t"] + rep.offset)
        else:
            continue
        if e["kind"] == "segment":
            rep.segments.append((e["name"], v.time, e))
        elif e["kind"] == "setpoint":
            stream.set(e, agl(), rep.hover_read or v.params["MOT_THST_HOVER"])
            send_setpoint()
        elif e["kind"] == "setpoint_stop":
            stream.event = None
        elif e["kind"] == "tx":
            f = e["fields"]
            if e["msg"] == "COMMAND_LONG":
                n = len(g.log)
                p = [f[f"param{i}"] for i in range(1, 8)]
                g.send(mavlink.MAVLink_command_long_message(1, 1, f["command"], 0, *p))
                ours = [m for _, m in g.log[n:] if m.get_type() == "COMMAND_ACK"]
                real = real_results[result_i]
                result_i += 1
                assert real["command"] == f["command"]
                rep.acks.append(
                    (real["label"], ours[-1].result if ours else -1, real["result"], v.time)
                )
                if f["command"] == 400 and f["param1"] == 1 and ours and ours[-1].result == 0:
                    rep.arm_t = v.time
            elif e["msg"] == "PARAM_SET":
                g.param_set(f["param_id"], f["param_value"])
            elif e["msg"] == "PARAM_REQUEST_READ":
                value = g.param_read(f["param_id"])
                if f["param_id"] == "MOT_THST_HOVER":
                    rep.hover_read = value
    return rep


def window(rep: Replay, t0: float, t1: float) -> list[dict]:
    return [s for s in rep.series if t0 <= s["t"] < t1]


def segment_times(rep: Replay, name: str) -> list[float]:
    return [t for n, t, _ in rep.segments if n == name]


__all__ = ["DATA", "Replay", "events", "run", "segment_times", "summary", "window"]


def _main() -> None:  # pragma: no cover - a quick look: python -m tests.sim.replay
    import time

    t0 = time.time()
    rep = run()
    print(f"replayed {rep.vehicle.time:.1f} s in {time.time() - t0:.1f} s wall")
    for label, ours, real, t in rep.acks:
        print(f"{t:7.2f} {label:<32} ours {ours} real {real}")


if __name__ == "__main__":  # pragma: no cover
    _main()
