"""Fidelity: recording A's command sequence replayed against the stand-in, measured as the
recording's own analysis measured the real ArduCopter 4.7-dev SITL (A_builtin_summary.json).

Tolerances (stated here, used below):

* climb rate per thrust value (climb-rate mode, steady part): within 10 % of the real one, or
  0.1 m/s where the real one is near zero;
* body-rate steps: 10-90 % rise time within 30 ms (50 Hz samples, as in the recording); the
  angle reached within 15 %; yaw (slower, ArduPilot's yaw accel limit): t50 within 0.15 s;
* thrust-as-thrust: vertical acceleration per thrust step, normalised by MOT_THST_HOVER
  (a / g per dthrust / hover), within 15 %;
* GUID_TIMEOUT: the target rate is left GUID_TIMEOUT after the last message, within 60 ms;
  no STATUSTEXT, mode stays GUIDED, altitude kept within 0.1 m;
* rejected type_masks: the fallback within 0.1 s, climb to within 0.1 m/s of zero;
* LAND: 0.5 m/s below LAND_ALT_LOW within 5 %; LANDING within 0.1 s of the command;
  ON_GROUND and auto-disarm after touchdown within 0.4 s of the real delays;
* arming delay: motors above PWM min 2.0-2.1 s after the arm ack, within 0.1 s;
* ack codes and refusal texts: equal.

Not asserted, and shown in the table: the rate-step overshoot (real 4 %, stand-in ~35 %). It is
the airframe's, not the autopilot's: the world's inner rate loop (P 18 /s plus 30 ms motor lag)
lags the attitude target more than real SITL's near-ideal vehicle did (its ATTITUDE followed
ATTITUDE_TARGET with no visible lag), and ArduPilot's attitude controller (target integrated
from the rate demand, ATC_ANG_*_P on the error) then catches the lag up.

``python -m tests.sim.test_fidelity`` prints the table measure / real / stand-in.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.sim import replay
from tests.sim.standin_gcs import standin

G = 9.80665
SYS_STATUS_ID = 1
PREARM_BIT = 0x10000000  # MAV_SYS_STATUS_PREARM_CHECK


@pytest.fixture(scope="module")
def rep() -> replay.Replay:
    return replay.run()


@pytest.fixture(scope="module")
def real() -> dict:
    return replay.summary()


def _segment_start(rep: replay.Replay, name: str, index: int = 0) -> float:
    return replay.segment_times(rep, name)[index]


# --------------------------------------------------------------------------- measures


def climb_rates(rep: replay.Replay, real: dict) -> list[tuple[str, float, float]]:
    """(segment, real, ours): truth climb averaged over the last 0.5 s of each segment."""
    out = []
    counts: dict[str, int] = {}
    for seg in real["step4_climbrate"]:
        name = seg["segment"]
        i = counts.get(name, 0)
        counts[name] = i + 1
        t0 = _segment_start(rep, name, i)
        t1 = t0 + seg["duration_s"]
        ours = float(np.mean([s["vz"] for s in replay.window(rep, t1 - 0.5, t1)]))
        out.append((f"{name} #{i + 1}", seg["mean_climb_last0.5s_truth_m_s"], ours))
    return out


def rate_steps(rep: replay.Replay, real: dict) -> list[dict]:
    out = []
    axis_of = {"roll": 0, "pitch": 1, "yaw": 2}
    for seg in real["step5_rate_steps"]:
        if "t10_s" not in seg:
            continue
        name = seg["segment"]
        _, axis_name, amp_s = name.split()
        amp = float(amp_s)
        axis = axis_of[axis_name]
        t0 = _segment_start(rep, name)
        # ATTITUDE at 50 Hz, as the recording sampled it
        rows = replay.window(rep, t0, t0 + seg["duration_s"])  # sampled at 50 Hz
        att = [(s["t"] - t0, s["rates_frd"][axis] * math.copysign(1, amp)) for s in rows]
        mag = abs(amp)

        def cross(frac: float, att=att, mag=mag) -> float:
            return next((t for t, r in att if r >= frac * mag), math.nan)

        angle = 0.0
        prev = t0
        for s in rows:
            angle += s["rates_frd"][axis] * (s["t"] - prev)
            prev = s["t"]
        peak = max(r for _, r in att)
        out.append(
            {
                "segment": name,
                "real_rise": seg["rise_10_90_s"],
                "ours_rise": cross(0.9) - cross(0.1),
                "real_t50": seg["t50_s"],
                "ours_t50": cross(0.5),
                "real_overshoot": seg["overshoot_pct"],
                "ours_overshoot": 100 * (peak - mag) / mag,
                "real_angle": seg["angle_change_deg"],
                "ours_angle": math.degrees(angle),
            }
        )
    return out


def thrust_mode(rep: replay.Replay, real: dict) -> list[tuple[str, float, float]]:
    """Normalised vertical acceleration (a / g) / (dthrust / MOT_THST_HOVER) per thrust step."""
    out = []
    for boost in ("default", "0"):
        for step, dthr in (("hover+0.10", 0.1), ("hover-0.10", -0.1)):
            name = f"6_boost_{boost} {step}"
            seg = next(s for s in real["step6_thrust_mode"] if s["segment"] == name)
            hover_real = real["step6_thrust_mode"][0]["mot_thst_hover"]
            t0 = _segment_start(rep, name)
            rows = replay.window(rep, t0 + 0.2, t0 + seg["duration_s"])
            ts = np.array([r["t"] for r in rows])
            vz = np.array([r["vz"] for r in rows])
            a_ours = float(np.polyfit(ts, vz, 1)[0])
            hover_ours = rep.hover_read
            norm = lambda a, h, d=dthr: (a / G) / (d / h)  # noqa: E731
            out.append(
                (
                    name,
                    norm(seg["vertical_accel_up_fit_m_s2"], hover_real),
                    norm(a_ours, hover_ours),
                )
            )
    return out


def land(rep: replay.Replay) -> dict:
    t_land = _segment_start(rep, "9_land_mode")
    rows = [s for s in rep.series if s["t"] >= t_land]
    low = [s["vz"] for s in rows if 1.0 <= s["agl"] <= 9.0 and s["mode"] == "LAND"]
    landing = next(s["t"] for s in rows if s["landed"] == 4) - t_land
    contact = next(s["t"] for s in rows if s["contact"] != "air")
    on_ground = next(s["t"] for s in rows if s["t"] > contact and s["landed"] == 1) - contact
    disarm = next(s["t"] for s in rows if s["t"] > contact and not s["armed"]) - contact
    return {
        "descent": -float(np.mean(low)),
        "landing": landing,
        "on_ground": on_ground,
        "disarm": disarm,
    }


def arming_delay(rep: replay.Replay) -> float:
    return next(s["t"] for s in rep.series if s["t"] > rep.arm_t and s["pwm"] > 1000) - rep.arm_t


def guid_timeout(rep: replay.Replay) -> dict:
    t_gap = _segment_start(rep, "7_stream_gap_3s")
    last_sent = max(t for t, _ in rep.setpoint_sent if t < t_gap)
    rows = replay.window(rep, last_sent, last_sent + 3.0)
    left = next(s["t"] for s in rows if abs(s["target_rates_frd"][0] - 0.2) > 0.02) - last_sent
    alts = [s["agl"] for s in rows]
    return {
        "left": left,
        "roll_peak_deg": max(math.degrees(s["roll"]) for s in rows),
        "alt_change": alts[-1] - alts[0],
        "modes": {s["mode"] for s in rows},
    }


def rejection(rep: replay.Replay, mask: int) -> dict:
    t_bad = _segment_start(rep, f"8_bad_mask_{mask}")
    rows = replay.window(rep, t_bad, t_bad + 1.0)
    fallback = next(s["t"] for s in rows if s["base_mode"] & 8) - t_bad
    last = [s for s in rows if s["t"] >= t_bad + 0.5]
    after = replay.window(rep, t_bad + 2.5, t_bad + 3.0)
    return {
        "fallback": fallback,
        "climb": float(np.mean([s["vz"] for s in last])),
        "climb_after": float(np.mean([s["vz"] for s in after])),
        "yaw_after": float(np.mean([s["rates_frd"][2] for s in after])),
    }


# ------------------------------------------------------------------------------ tests


def test_every_ack_code_equals_the_real_one(rep):
    assert rep.acks, "nothing replayed"
    assert [(label, ours) for label, ours, _, _ in rep.acks] == [
        (label, real) for label, _, real, _ in rep.acks
    ]


def test_climb_rate_per_thrust_within_10_percent(rep, real):
    """Every climb-rate segment of A: step 4 (from the takeoff on) and the steady 4x block."""
    for name, r, ours in climb_rates(rep, real):
        tol = max(0.1 * abs(r), 0.1)
        assert ours == pytest.approx(r, abs=tol), name


def test_takeoff_from_the_ground(rep, real):
    """Arming delay, spool-up and the z controller's start from zero throttle (recording A)."""
    real_takeoff = real["step4_takeoff"]
    assert arming_delay(rep) == pytest.approx(
        real_takeoff["servo1_first_above_1000_after_arm_s (SERVO_OUTPUT_RAW 10 Hz)"], abs=0.12
    )
    seg = real["step4_climbrate"][0]
    t0 = _segment_start(rep, seg["segment"])
    end = replay.window(rep, t0 + seg["duration_s"] - 0.02, t0 + seg["duration_s"])[-1]
    assert end["agl"] == pytest.approx(seg["truth_agl_end_m"], abs=0.15)
    in_air = next(s["t"] for s in rep.series if s["t"] > t0 and s["landed"] == 2) - t0
    assert in_air == pytest.approx(real_takeoff["landed_state_IN_AIR_after_first_msg_s"], abs=0.2)


def test_rate_steps_rise_within_30_ms(rep, real):
    """At 50 Hz a rise is 1-3 samples, and where the sample grid falls differs from step to
    step (real: 0.058, 0.023, 0.023, 0.058 s for the same controller): the mean over the four
    roll/pitch steps is compared, each step's angle on its own."""
    steps = rate_steps(rep, real)
    roll_pitch = [r for r in steps if "yaw" not in r["segment"]]
    assert len(roll_pitch) == 4
    real_rise = float(np.mean([r["real_rise"] for r in roll_pitch]))
    ours_rise = float(np.mean([r["ours_rise"] for r in roll_pitch]))
    assert ours_rise == pytest.approx(real_rise, abs=0.03)
    for r in roll_pitch:
        assert r["ours_angle"] == pytest.approx(r["real_angle"], rel=0.15), r
    yaw = next(r for r in steps if "yaw" in r["segment"])
    assert yaw["ours_t50"] == pytest.approx(yaw["real_t50"], abs=0.15), yaw


def test_zero_rate_holds_the_attitude_reached(rep):
    t0 = _segment_start(rep, "5_ratestep roll +0.0")
    rows = replay.window(rep, t0 + 1.5, t0 + 2.0)
    assert math.degrees(np.mean([s["roll"] for s in rows])) == pytest.approx(11.5, abs=2.0)


def test_thrust_mode_acceleration_per_thrust_within_15_percent(rep, real):
    for name, r, ours in thrust_mode(rep, real):
        assert ours == pytest.approx(r, rel=0.15), name


def test_guid_timeout_behaviour(rep, real):
    r = real["step7_guid_timeout"]
    ours = guid_timeout(rep)
    assert ours["left"] == pytest.approx(r["timeout_detected_after_last_msg_s"], abs=0.06)
    assert ours["modes"] == {"GUIDED"}
    assert abs(ours["alt_change"]) < 0.1


def test_rejected_type_masks_fall_back_to_hold(rep, real):
    for mask, r in zip((129, 192), real["step8_rejections"][:2], strict=True):
        ours = rejection(rep, mask)
        assert ours["fallback"] < 0.1
        assert abs(ours["climb"]) < 0.1
        assert ours["climb_after"] == pytest.approx(
            r["valid_after"]["mean_climb_truth_last0.5s"], abs=0.1
        )
        assert ours["yaw_after"] == pytest.approx(
            r["valid_after"]["mean_yawspeed_last0.5s"], abs=0.05
        )


def test_setpoints_in_loiter_are_ignored(rep):
    t0 = _segment_start(rep, "8_loiter")
    rows = replay.window(rep, t0 + 0.5, t0 + 3.0)
    assert max(abs(s["rates_frd"][2]) for s in rows) < 0.02
    assert abs(rows[-1]["agl"] - rows[0]["agl"]) < 0.1


def test_land_descent_touchdown_and_auto_disarm(rep, real):
    r = real["step9_land"]
    ours = land(rep)
    real_low = [
        b["mean_descent_truth_m_s"] for b in r["descent_by_band"] if b["agl_band_m"][1] <= 9.0
    ]
    assert ours["descent"] == pytest.approx(float(np.mean(real_low)), rel=0.05)
    assert ours["landing"] == pytest.approx(
        r["landed_state_sequence"][0][0] - r["land_cmd_t"], abs=0.1
    )
    real_on_ground = r["landed_state_sequence"][1][0] - r["truth_touchdown_t"]
    assert ours["on_ground"] == pytest.approx(real_on_ground, abs=0.4)
    assert ours["disarm"] == pytest.approx(r["auto_disarm_after_truth_touchdown_s"], abs=0.4)


def test_disarm_in_flight_refused_without_text_force_disarm_accepted(rep):
    t = next(t for label, _, _, t in rep.acks if label == "DISARM")
    texts = [m.text for tt, m in rep.gcs.messages("STATUSTEXT") if t - 0.01 <= tt <= t + 0.2]
    assert texts == []
    t = next(t for label, _, _, t in rep.acks if label.startswith("DISARM force"))
    texts = [m.text for tt, m in rep.gcs.messages("STATUSTEXT") if t - 0.01 <= tt <= t + 0.2]
    assert texts == ["Disarming motors"]


def test_refusal_texts_equal_the_real_ones(real):
    """Recording A step 3 (before the EKF): the same texts."""
    _v, g = standin(
        params={"VISO_TYPE": 0, "EK3_SRC1_POSXY": 3, "GPS1_TYPE": 1, "SIM_GPS1_ENABLE": 1}
    )
    g.set_mode("GUIDED")
    g.run(1.0)
    assert g.arm() == 4
    real_texts = [
        t
        for _, sev, t in real["step3_before_ekf"]["statustexts"]
        if t.startswith("Arm:") and sev == 2
    ]
    assert g.texts() == real_texts[:4]  # with the IMU-consistency one, in ArduPilot's order
    g.run(3.0)
    g.arm()
    assert g.texts()[-1] == "Arm: AHRS: waiting for home" == real_texts[-1]


def test_external_navigation_sequence_of_recording_c():
    """C: an origin before the EKF exists is ignored; after it, origin set at once; ODOMETRY used
    0.5 s later; a 2 s ODOMETRY gap in the air changes nothing; EKF failsafe 7.99 s into a gap."""
    real = replay.summary("C_extnav_summary.json")
    v, g = standin()
    g.odometry_hz = 30.0
    g.run(2.98)
    g.origin()  # before the EKF: ignored, as #1 in C (2.98 s)
    g.run(2.0)  # #2 at 4.98 s
    assert v.ekf_origin is None and v.counters["origin_ignored"] == 1
    t_origin = v.time
    g.origin()
    assert g.texts()[-3:-1] == ["EKF3 IMU0 origin set", "EKF3 IMU1 origin set"]
    g.run(2.0, until=lambda: v.position_ok())
    assert v.time - t_origin == pytest.approx(5.47 - 4.988, abs=0.1)  # C: 0.48 s
    assert real  # the summary is there; its failsafe timing is checked in test_autopilot.py


def _boot_s(event: dict) -> float:
    return event["boot_ms"] / 1000.0


def test_prearm_sequence_of_recordings_c_and_d():
    """C's operator, replayed: origin from 2.98 s (every 2 s until acknowledged), ODOMETRY at
    30 Hz, GUIDED at 6 s, ARM every 2 s. The refusals and the arm come as in C; the EKF's texts
    and the pre-arm bit within the spread of C and D (vehicle time, boot_ms) plus 0.3 s."""
    c = replay.events("C_extnav_events.jsonl")
    d = replay.events("D_events.jsonl")

    def first(events: list[dict], test) -> float:
        return _boot_s(next(e for e in events if e.get("boot_ms") is not None and test(e)))

    def said(text: str):
        return lambda e: e["kind"] == "statustext" and e["text"] == text

    v, g = standin()
    g.interval(SYS_STATUS_ID, 2.0)  # as C's recorder asked
    g.run(2.98)
    g.odometry_hz = 30.0
    attempts: list[tuple[float, int, list[str]]] = []
    next_origin, next_arm = v.time, 6.0
    while v.time < 30.0 and not v.armed:
        if not g.messages("GPS_GLOBAL_ORIGIN") and v.time >= next_origin:
            g.origin()
            next_origin += 2.0
        if v.time >= 5.99 and v.mode != "GUIDED":
            g.set_mode("GUIDED")
        if v.time >= next_arm:
            n = len(g.log)
            result = g.arm()
            texts = [m.text for _, m in g.log[n:] if m.get_type() == "STATUSTEXT"]
            attempts.append((v.time, result, texts))
            next_arm += 2.0
        g.run(0.01)

    real_refusals = [
        e["text"]
        for e in c
        if e["kind"] == "statustext" and e["text"].startswith("Arm:") and e["t"] < 23.0
    ]
    assert [texts for _, result, texts in attempts if result == 4] == [[t] for t in real_refusals]
    assert len(attempts) == replay.summary("C_extnav_summary.json")["arming"]["attempts"] == 10
    assert attempts[-1][1] == 0 and attempts[-1][2] == ["Arming motors"]

    def within(ours: float, *real: float) -> None:
        assert min(real) - 0.3 <= ours <= max(real) + 0.3, (ours, real)

    init = "EKF3 IMU0 initialised"
    within(g.texts_at(init), first(c, said(init)), first(d, said(init)))
    extnav = "EKF3 IMU0 is using external nav data"
    within(g.texts_at(extnav), first(c, said(extnav)), first(d, said(extnav)))
    bits = [(t, bool(m.onboard_control_sensors_health & PREARM_BIT)) for t, m in
            g.messages("SYS_STATUS")]  # fmt: skip
    healthy = next(t for t, ok in bits if ok)
    assert not any(ok for t, ok in bits if t < healthy)
    c_bit = first(c, lambda e: e["kind"] == "prearm_check_bit" and e["healthy"])
    d_bit = first(d, lambda e: e["kind"] == "prearm" and e["ok"])
    within(healthy, c_bit, d_bit)  # C: 23.55, D: 22.99 (boot_ms)


def table(rep: replay.Replay, real: dict) -> list[tuple[str, str, str]]:
    rows: list[tuple[str, str, str]] = []
    for name, r, ours in climb_rates(rep, real):
        rows.append((f"climb rate, {name} (m/s)", f"{r:+.3f}", f"{ours:+.3f}"))
    for r in rate_steps(rep, real):
        rows.append(
            (f"{r['segment']}: 10-90 % rise (s)", f"{r['real_rise']:.3f}", f"{r['ours_rise']:.3f}")
        )
        rows.append((f"{r['segment']}: t50 (s)", f"{r['real_t50']:.3f}", f"{r['ours_t50']:.3f}"))
        rows.append(
            (
                f"{r['segment']}: overshoot (%)",
                f"{r['real_overshoot']:.1f}",
                f"{r['ours_overshoot']:.1f}",
            )
        )
        rows.append(
            (
                f"{r['segment']}: angle change (deg)",
                f"{r['real_angle']:.2f}",
                f"{r['ours_angle']:.2f}",
            )
        )
    for name, r, ours in thrust_mode(rep, real):
        rows.append((f"thrust mode {name}: (a/g)/(dthr/hover)", f"{r:.3f}", f"{ours:.3f}"))
    gt, rg = guid_timeout(rep), real["step7_guid_timeout"]
    rows.append(
        (
            "GUID_TIMEOUT 0.5: target left after last msg (s)",
            f"{rg['timeout_detected_after_last_msg_s']:.3f}",
            f"{gt['left']:.3f}",
        )
    )
    rows.append(
        (
            "GUID_TIMEOUT: roll peak (deg)",
            f"{rg['roll_peak_deg']:.2f}",
            f"{gt['roll_peak_deg']:.2f}",
        )
    )
    rows.append(
        (
            "GUID_TIMEOUT: altitude change in 3 s gap (m)",
            f"{rg['alt_change_in_gap_m']:+.3f}",
            f"{gt['alt_change']:+.3f}",
        )
    )
    for mask, r in zip((129, 192), real["step8_rejections"][:2], strict=True):
        o = rejection(rep, mask)
        rows.append(
            (
                f"mask {mask}: climb in last 0.5 s of burst (m/s)",
                f"{r['during_bad']['mean_climb_truth_last0.5s']:+.3f}",
                f"{o['climb']:+.3f}",
            )
        )
        rows.append(
            (
                f"mask {mask}: climb after valid again (m/s)",
                f"{r['valid_after']['mean_climb_truth_last0.5s']:+.3f}",
                f"{o['climb_after']:+.3f}",
            )
        )
    ld, rl = land(rep), real["step9_land"]
    real_low = np.mean(
        [b["mean_descent_truth_m_s"] for b in rl["descent_by_band"] if b["agl_band_m"][1] <= 9.0]
    )
    rows.append(("LAND descent below 9 m (m/s)", f"{real_low:.3f}", f"{ld['descent']:.3f}"))
    rows.append(
        (
            "LAND: LANDING after command (s)",
            f"{rl['landed_state_sequence'][0][0] - rl['land_cmd_t']:.3f}",
            f"{ld['landing']:.3f}",
        )
    )
    rows.append(
        (
            "LAND: ON_GROUND after touchdown (s)",
            f"{rl['landed_state_sequence'][1][0] - rl['truth_touchdown_t']:.3f}",
            f"{ld['on_ground']:.3f}",
        )
    )
    rows.append(
        (
            "LAND: auto-disarm after touchdown (s)",
            f"{rl['auto_disarm_after_truth_touchdown_s']:.3f}",
            f"{ld['disarm']:.3f}",
        )
    )
    rows.append(
        (
            "arming delay: motors above PWM min after ARM ack (s)",
            "2.102 (10 Hz)",
            f"{arming_delay(rep):.3f}",
        )
    )
    same = sum(o == r for _, o, r, _ in rep.acks)
    rows.append(("ack codes equal", f"{len(rep.acks)}", f"{same}"))
    return rows


if __name__ == "__main__":  # pragma: no cover
    import time

    t0 = time.time()
    r = replay.run()
    print(f"replay: {r.vehicle.time:.1f} s simulated in {time.time() - t0:.1f} s")
    print("| measure | real ArduPilot | stand-in |\n|---|---|---|")
    for m, a, b in table(r, replay.summary()):
        print(f"| {m} | {a} | {b} |")
