"""Configuration: YAML loaded into typed, frozen dataclasses.

Every section is a dataclass whose fields carry their constraints in ``metadata`` (see
:func:`param`). Loading checks unknown keys, types and values and raises one
:class:`ConfigError` that names the file and the dotted key, e.g.
``configs/x.yaml: controller.horizon_steps: must be >= 1, got 0``. A section may add
cross-field checks in a ``_check(self)`` method yielding ``(key, message)`` pairs.
"""

from __future__ import annotations

import dataclasses
import ipaddress
import math
import os
import types
import typing
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from landerd.types import GRAVITY

DEFAULT_CONFIG = Path(__file__).resolve().parent.parent / "configs" / "default.yaml"


class ConfigError(ValueError):
    """A bad configuration value: names the file and the dotted key."""

    def __init__(self, file: str | Path | None, key: str, message: str) -> None:
        self.file = str(file) if file is not None else "<config>"
        self.key = key
        self.message = message
        super().__init__(f"{self.file}: {key}: {message}" if key else f"{self.file}: {message}")


def param(
    default: Any,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    length: int | None = None,
    doc: str = "",
) -> Any:
    """A config field with its constraints (applied to each element of a tuple)."""
    meta = {"gt": gt, "ge": ge, "lt": lt, "le": le, "length": length, "doc": doc}
    if isinstance(default, (list, tuple)):
        value = tuple(default)
        return field(default_factory=lambda: value, metadata=meta)
    return field(default=default, metadata=meta)


def section(cls: type) -> Any:
    """A nested section field with its defaults."""
    return field(default_factory=cls)


# ----------------------------------------------------------------------------- vehicle


@dataclass(frozen=True)
class VehicleConfig:
    """The airframe as the controller models it (the paper's 1.5 kg quadrotor)."""

    mass: float = param(1.5, gt=0, doc="kg")
    arm_lx: float = param(0.16, gt=0, doc="m, rotor x offset from the centre (torque matrix l_x)")
    arm_ly: float = param(0.16, gt=0, doc="m, rotor y offset from the centre (torque matrix l_y)")
    inertia: tuple[float, ...] = param((0.0152, 0.0152, 0.0272), gt=0, length=3, doc="kg m^2")
    rotor_radius: float = param(0.127, gt=0, doc="m (10 inch propellers)")
    k_t: float = param(0.016, gt=0, doc="m, yaw torque per newton of rotor thrust")
    thrust_min: float = param(0.0, ge=0, doc="N per rotor")
    thrust_max: float = param(8.0, gt=0, doc="N per rotor")
    radius: float = param(0.25, gt=0, doc="m, the drone's own radius (collision checks)")
    hover_throttle: float = param(0.39, gt=0, lt=1, doc="MOT_THST_HOVER until the autopilot says")
    gear_height: float = param(0.08, ge=0, doc="m, centre (rotor plane) above the landing feet")
    ground_effect_floor: float = param(
        0.06, gt=0, doc="m, smooth floor of the rotor height in the ground-effect ratio"
    )
    # identified (landerd identify, horizontal) on a moving_fast flight of the stand-in: 0.293.
    # Tuning set: 139/150 landed with it, 123/150 without. The dives of envelope runs 507 and
    # 228 with it were the look-ahead bug fixed in 9c6fd23 (both fly clean with it since)
    drag: tuple[float, ...] = param(
        (0.29, 0.29, 0.0),
        ge=0,
        length=3,
        doc="1/s, air drag per unit mass along world x y z, a = -drag v (landerd identify)",
    )

    def _check(self) -> Iterator[tuple[str, str]]:
        if self.thrust_max <= self.thrust_min:
            yield "thrust_max", f"must exceed thrust_min ({self.thrust_min})"
        if 4 * self.thrust_max <= self.mass * GRAVITY:
            yield "thrust_max", "four rotors at thrust_max cannot lift the mass"
        if self.ground_effect_floor <= self.rotor_radius / 4:
            yield (
                "ground_effect_floor",
                f"must exceed rotor_radius / 4 ({self.rotor_radius / 4:.4f})",
            )


# -------------------------------------------------------------------------- controller


@dataclass(frozen=True)
class BoundsConfig:
    """State bounds of the OCP (stage 1 on; stage 0 is the measurement)."""

    tilt_max: float = param(0.6, gt=0, lt=1.5, doc="rad, |roll| and |pitch|")
    rate_max: float = param(
        1.0,
        gt=0,
        doc="rad/s, |body rate| per axis; ArduCopter integrates rate commands into an attitude "
        "target, and with 3 rad/s a 10 Hz plan's lunges left no margin for 30 ms of extra delay",
    )
    speed_max: float = param(4.0, gt=0, doc="m/s per axis")
    thrust_floor: float = param(
        0.5,
        ge=0,
        lt=1,
        doc="x m g, the least collective thrust a plan may ask (loop model): a plan never "
        "drops the drone faster than (1 - floor) g to win a cost elsewhere; 0: the rotors' own",
    )
    thrust_ceiling: float = param(
        0.8,
        gt=0,
        le=1,
        doc="x the rotors' full collective, the most a plan may ask (loop model): the rest is "
        "the rate loop's to turn with. Planned up to the rotors' limit, a chase's collective "
        "left the mixer no torque, the attitude lagged its target, caught up at 2.8 rad/s when "
        "the plan asked 1, and the drone tilted past its bounds into a pole (envelope run 728). "
        "0.8 chosen on tune2.yaml; 1: the rotors' own",
    )
    z_min: float = param(-0.5, doc="m")
    z_max: float = param(20.0, doc="m")


@dataclass(frozen=True)
class LoopModelConfig:
    """The autopilot's body-rate response as the ``loop`` model has it (``landerd identify``).

    Per axis (roll, pitch, yaw, body FLU): w_dot = a tanh((w_cmd - w) / (tau a)), a first-order
    response with time constant tau whose angular acceleration saturates at a (ArduPilot's
    ATC_ACCEL_R/P/Y_MAX shaping of a rate input).
    """

    rate_tau: tuple[float, ...] = param(
        (0.075, 0.075, 0.25),
        gt=0,
        length=3,
        doc="s, rate response time constant per axis. `landerd identify`: real ArduCopter SITL "
        "flying this airframe over JSON physics (reference B_json.tlog) 0.081/0.080, yaw 0.26; a "
        "stand-in flight 0.076/0.077; a real-SITL landing through the daemon (reference D) "
        "0.041/0.050 (mcap), 0.059/0.058 (.BIN); SITL's built-in airframe 0.042/0.038, yaw 0.32. "
        "0.05 for roll/pitch landed 38/40 on the non-paper built-ins (two timed out in "
        "three_obstacles), 0.075 40/40",
    )
    rate_accel_max: tuple[float, ...] = param(
        (19.2, 19.2, 4.71), gt=0, length=3, doc="rad/s^2, angular acceleration limit per axis"
    )
    r: tuple[float, ...] = param(
        (0.125, 2.0, 2.0, 2.0),
        ge=0,
        length=4,
        doc="input weights: collective thrust (per N^2; 1/16 of a rotor's), rate commands (2: "
        "tuned on the circle/gusts/inner_loop/moving_fast/random/three_obstacles/waypoints/"
        "dropouts bench, mean FPE 2.9 cm with 0.5, 1.3 cm with 2)",
    )


@dataclass(frozen=True)
class ControllerConfig:
    """The NMPC-CBF of the paper (section III) and the solver that runs it."""

    horizon_steps: int = param(10, ge=1, le=200, doc="N")
    dt: float = param(0.1, gt=0, le=1.0, doc="s, shooting interval")
    solver: Literal["ipopt", "rti", "fatrop", "sqp"] = param("rti")
    q: tuple[float, ...] = param(
        (20, 20, 30, 4, 4, 6, 1, 1, 1, 0.2, 0.2, 0.2), ge=0, length=12, doc="stage state weights"
    )
    r: tuple[float, ...] = param((0.5, 0.5, 0.5, 0.5), ge=0, length=4, doc="input weights")
    q_terminal: tuple[float, ...] = param(
        (60, 60, 80, 10, 10, 12, 2, 2, 2, 0.4, 0.4, 0.4), ge=0, length=12
    )
    lambdas: tuple[float, ...] = param((0.0, 0.0, 0.0), ge=0, length=3, doc="J_pos weights")
    gamma: float = param(0.4, gt=0, le=1, doc="CBF decay rate")
    safety_margin: float = param(0.30, ge=0, doc="m, added to each obstacle radius")
    cbf_buffer: float = param(
        0.26,
        ge=0,
        doc="m, planned on top of safety_margin: what the loop's miss of its own plan takes off "
        "the barrier, measured by `landerd bench margin` (tuning campaign seed 1414: 25.0 cm)",
    )
    cbf_braking: float = param(
        3.0,
        ge=0,
        doc="m/s^2: the barrier's radius grows by closing speed^2 / (2 x this), the distance "
        "to stop short of it (0: the paper's barrier, distance alone). A 1 s plan closing at "
        "speed ended where no later plan could brake in time (a tilt reversal at the rate "
        "bound): the plans cut thrust to the floor and dove into a pole (tune_poles run 199 "
        "without it)",
    )
    max_obstacles: int = param(4, ge=0, le=32, doc="obstacle slots in the OCP")
    cbf: Literal["soft", "hard"] = param("soft", doc="soft: exact L1+L2 penalty slack")
    guard_buffer: float = param(
        0.1,
        ge=0,
        doc="m beyond safety_margin that the stop guard keeps (controller/guard.py): the command "
        "flies only if braking after it stays this far out, else the braking law flies",
    )
    guard_horizon: float = param(
        2.0,
        ge=0,
        doc="s of braking the stop guard rolls out after the candidate command (0: no guard)",
    )
    guard_delay: float = param(
        0.0,
        ge=0,
        doc="s the stop guard's rollout holds the candidate beyond its control period before "
        "it brakes: the loop's lag the model misses, as distance at the closing speed",
    )
    slack_l1: float = param(1e4, ge=0, doc="L1 weight on the CBF slack (exact penalty)")
    slack_l2: float = param(1e3, ge=0, doc="L2 weight on the CBF slack")
    height_slack_scale: float = param(
        1.0,
        gt=0,
        doc="RTI: the height box's slack weighs this many times slack_l1/l2 (the other boxes' "
        "and the barrier's). At 1 a chase's tilt bought with a dive below the plan floor can "
        "be cheaper than the chase it wins (tune2.yaml runs 183, 185, 234 hit the ground at "
        "1.2-1.4 m/s). At 10 those three did not, but run 43's RTI, thrashing between thrust "
        "floor and ceiling near a pole, came 3 cm from the margin (95 cm at 1; the set's closest "
        "22 cm): not the default",
    )
    slack_decay: float = param(
        1.0,
        gt=0,
        le=1,
        doc="stage k's CBF slack weights are slack_l1/l2 x slack_decay^k (1: the exact penalty "
        "on every stage). Below 1 the later stages' slack is cheap enough that a plan toward a "
        "target beyond a pole goes through it (0.5: head-on at 2.5 m/s, the drone passed 7 mm "
        "from the pole's axis); the dive 0.5 once stopped is cbf_braking's now",
    )
    max_iter: int = param(100, ge=1, doc="NLP iterations; RTI: Gauss-Newton steps of a cold start")
    tolerance: float = param(1e-6, gt=0, doc="NLP KKT tolerance; RTI/SQP: on the max step")
    codegen: bool = param(
        True, doc="RTI: compile the linearisation with the C compiler (cached); false: CasADi VM"
    )
    cold_start_budget: float = param(
        0.025, ge=0, doc="s, RTI: wall time of a cold start's iterations (0: max_iter only)"
    )
    rti_steps: int = param(
        1,
        ge=1,
        doc="RTI: Gauss-Newton steps per warm tick at most (fewer once a step is below "
        "tolerance); 1 is the classic real-time iteration. tune2.yaml (300 runs): 1 step landed "
        "293 (FPE p95 7.0 cm, 1 contact over 1 m/s), 2 steps 287 (7.9 cm, 3), 3 steps 287 "
        "(7.5 cm, 2, and 4 cm off the margin against 25): the plan that converges each tick is "
        "more bang-bang than the loop follows",
    )
    model: Literal["paper", "loop"] = param(
        "loop",
        doc="loop: collective thrust and commanded body rates through the autopilot's rate "
        "response (controller.loop); paper: the four rotor thrusts on the rigid body of "
        "vehicle.inertia (NMPC-Lander), for comparison",
    )
    loop: LoopModelConfig = section(LoopModelConfig)
    bounds: BoundsConfig = section(BoundsConfig)

    @property
    def input_weights(self) -> tuple[float, ...]:
        """The R of the model's inputs (``r`` for paper, ``loop.r`` for loop)."""
        return self.loop.r if self.model == "loop" else self.r


# ----------------------------------------------------------- owned by their packages


@dataclass(frozen=True)
class EstimatorConfig:
    """Drone and platform estimation (landerd/estimator)."""

    # drone poses
    pose_latency: float = param(0.0, ge=0, doc="s, latency not already in the pose timestamps")
    pose_std: float = param(0.002, gt=0, doc="m, mocap position noise")
    attitude_std: float = param(0.005, gt=0, doc="rad, mocap attitude noise")
    accel_noise: float = param(0.5, gt=0, doc="m^2/s^3, density of unmodelled acceleration")
    attitude_rate_noise: float = param(20.0, gt=0, doc="rad^2/s^3, density of angular accel")
    velocity_init_std: float = param(1.0, gt=0, doc="m/s, velocity uncertainty at start")
    pose_max_speed: float = param(15.0, gt=0, doc="m/s, a pose implying more is an outlier")
    pose_max_accel: float = param(30.0, gt=0, doc="m/s^2, widens the gate with the gap")
    pose_gate: float = param(0.10, gt=0, doc="m, innovation beyond gate + a dt^2/2 is an outlier")
    pose_max_rate: float = param(20.0, gt=0, doc="rad/s, an attitude jump implying more is one")
    pose_future_tolerance: float = param(0.05, ge=0, doc="s, a pose stamped later is rejected")
    pose_max_abs: float = param(1e4, gt=0, doc="m, a coordinate beyond this is garbage")
    pose_reset_after: int = param(20, ge=1, doc="consecutive rejections that re-initialise")
    rates_max_age: float = param(
        0.1, gt=0, doc="s, autopilot body rates and roll/pitch older are not used"
    )
    reacquire_gap: float = param(
        0.15, gt=0, doc="s, after a longer gap in the poses the disturbance is not learned"
    )
    reacquire_hold: float = param(0.5, ge=0, doc="s, ... for this long after the gap")
    control_delay: float = param(
        0.0, ge=0, le=0.5, doc="s, solve + link time: the NMPC's x0 is predicted this far ahead"
    )
    # offset-free: slowly varying external acceleration from the model residual
    disturbance_model: Literal["acceleration", "thrust_scale"] = param(
        "thrust_scale",
        doc="z residual as a thrust-scale error (the OCP's u_hover follows it: no offset) or a_ext",
    )
    disturbance_noise: float = param(1.0, gt=0, doc="m^2/s^5, random-walk density")
    disturbance_init_std: float = param(1.0, gt=0, doc="m/s^2")
    disturbance_max: float = param(4.0, gt=0, doc="m/s^2 per axis, clip")
    learn_min_height: float = param(0.10, ge=0, doc="m, feet above the surface before learning")
    imu_drag: bool = param(
        False,
        doc="the horizontal drag measured by the autopilot's accelerometer (HIGHRES_IMU: body x-y "
        "specific force) enters the model's acceleration as it happens; d learns what is left. "
        "tune2.yaml: FPE p50 / p95 2.7 / 7.0 cm without, 2.3 / 5.9 cm with (statics' p95 4.9 "
        "-> 3.8 cm), but contacts over 1 m/s in 3 runs against 1; the envelope's first 700 runs "
        "with it: 4 collisions and 2 margin violations against 1 and 0. Off until the RTI's "
        "dives are understood",
    )
    imu_drag_tau: float = param(
        0.05,
        gt=0,
        doc="s, low-pass of the accelerometer's drag (tune2's gusty statics: 0.01-0.1 s hold "
        "alike, 5.0-5.5 cm RMS; FPE p95 4.1 cm at 0.05, 4.4-4.8 cm at the others)",
    )
    # platform tracker
    platform_model: Literal["cv", "ca", "imm"] = param(
        "imm", doc="see landerd/estimator/platform.py (imm: landerd/estimator/turn_imm.py)"
    )
    platform_std: float = param(0.002, gt=0, doc="m, mocap position noise of the platform")
    platform_accel_tau: float = param(
        0.0, ge=0, doc="s, ca: the acceleration fades over the horizon after this (0: never)"
    )
    platform_accel_noise: float = param(0.01, gt=0, doc="m^2/s^3, cv: acceleration density")
    platform_jerk_noise: float = param(0.02, gt=0, doc="m^2/s^5, ca: jerk density")
    platform_imm_accel_noise: float = param(
        0.01, gt=0, doc="m^2/s^3, imm: acceleration density of the straight and the turn mode"
    )
    platform_manoeuvre_noise: float = param(
        1.0, gt=0, doc="m^2/s^3, imm: acceleration density of the manoeuvre mode (a push)"
    )
    platform_turn_noise: float = param(
        0.02, gt=0, doc="rad^2/s^3, imm: density of the turn mode's turn-rate random walk"
    )
    platform_wander_noise: float = param(
        0.5,
        gt=0,
        doc="rad^2/s^3, imm: turn-rate density of the wander mode (a pushed cart's steering). "
        "Chosen on the built-in random push at 0.8-2.3 m/s, seeds 5000-5004 (landerd bench "
        "tracker's measure): 0.5 s prediction error 10.2 -> 9.1 cm at 2.3 m/s, circles unchanged",
    )
    platform_wander_tau: float = param(
        1.0,
        ge=0,
        doc="s, imm: the wander mode's turn rate relaxes to straight with this time constant "
        "(0: a random walk, held over the horizon). Chosen on the tuning campaign tune2.yaml",
    )
    platform_mode_switch: float = param(
        0.5, gt=0, doc="1/s, imm: rate of leaving a mode (straight, turn, wander, manoeuvre)"
    )
    platform_check_ahead: float = param(
        0.5, gt=0, le=5.0, doc="s, the tracker scores its own predictions this far ahead"
    )
    platform_check_window: float = param(
        1.0, gt=0, doc="s, horizon_error: RMS of the scores of this last stretch"
    )
    platform_max_speed: float = param(5.0, gt=0, doc="m/s, a platform pose implying more is out")
    platform_gate: float = param(0.10, gt=0, doc="m, innovation gate (grows with the gap)")
    platform_max_accel: float = param(5.0, gt=0, doc="m/s^2, widens the gate with the gap")
    platform_offset: tuple[float, ...] = param(
        (0.0, 0.0, 0.0), length=3, doc="m, world offset from the platform marker to the deck top"
    )


@dataclass(frozen=True)
class MissionConfig:
    """The landing state machine (landerd/mission) and the references it hands the NMPC."""

    hold_altitude: float = param(1.5, gt=0, doc="m above ground (centre height)")
    ground_z: float = param(0.0, doc="m, height of the ground in the world frame")
    arm_timeout: float = param(
        5.0, gt=0, doc="s after the last ARM attempt within which telemetry must confirm arming"
    )
    arm_retry_time: float = param(
        20.0, ge=0, doc="s after `arm` within which an ARM refused for a passing reason is retried"
    )
    arm_retry_interval: float = param(2.0, gt=0, doc="s between ARM attempts")
    guided_modes: tuple[str, ...] = param(
        ("GUIDED",), doc="autopilot modes we fly in; leaving them for another hands control over"
    )
    takeoff_climb_rate: float = param(0.6, gt=0, doc="m/s, rate of the takeoff reference")
    takeoff_tolerance: float = param(0.10, gt=0, doc="m, within this of hold altitude: HOLD")
    approach_height: float = param(1.0, gt=0, doc="m, centre above the deck top while tracking")
    approach_speed: float = param(1.0, gt=0, doc="m/s, reference speed relative to the platform")
    approach_radius: float = param(0.30, gt=0, doc="m, horizontal error that starts TRACK")
    approach_height_tolerance: float = param(0.25, gt=0, doc="m")
    track_tolerance: float = param(0.06, gt=0, doc="m, horizontal error held for the dwell")
    plan_floor_height: float = param(
        0.4,
        gt=0,
        doc="m above the surface below: the lowest the plan may go outside the descent and "
        "the take-off (mission/reference.py plan_floor)",
    )
    track_speed_tolerance: float = param(
        0.25, gt=0, doc="m/s, relative horizontal speed, the mean over the last track_dwell"
    )
    track_dwell: float = param(0.5, ge=0, doc="s")
    commit: Literal["dwell", "predicted"] = param(
        "predicted",
        doc="TRACK -> DESCEND: dwell, the error within track_tolerance for track_dwell; "
        "predicted, the predicted deck error within commit_error for track_dwell",
    )
    commit_error: float = param(
        0.14,
        gt=0,
        doc="m, predicted: error to the deck plus the deck's horizon prediction error (RMS)",
    )
    track_lost_distance: float = param(0.8, gt=0, doc="m, TRACK falls back to APPROACH")
    descent_rate: float = param(0.35, gt=0, doc="m/s, bound of the descent reference")
    descent_undershoot: float = param(
        0.15, ge=0, doc="m, descent aims this far below the resting height (ground effect)"
    )
    descent_abort_distance: float = param(
        0.25, gt=0, doc="m, horizontal error that ends a descent (back to TRACK, or ABORT)"
    )
    descent_retracks: int = param(
        3,
        ge=0,
        doc="a descent that drifts descent_abort_distance goes back to TRACK this often per "
        "land command (climbing to approach_height over the deck it still follows) before a "
        "drift aborts (0: every drift aborts, the go-around to a hold over where the deck was)",
    )
    descent_gate_height: float = param(
        0.15,
        ge=0,
        doc="m, feet above the deck the descent waits at while off by > touchdown_radius",
    )
    touchdown_height: float = param(0.02, gt=0, doc="m, feet above the deck top")
    touchdown_max_age: float = param(
        0.1,
        gt=0,
        doc="s, the drone's and the deck's newest accepted poses at most this old for the "
        "motors to go off (mocap latency up to 50 ms plus a few frames: the campaigns' range)",
    )
    touchdown_radius: float = param(0.03, gt=0, doc="m, horizontal error at touchdown")
    touchdown_patience: float = param(
        4.0, gt=0, doc="s of descent after which touchdown_radius_late is enough"
    )
    touchdown_radius_late: float = param(
        0.05, gt=0, doc="m, horizontal error at touchdown after touchdown_patience"
    )
    touchdown_radius_erratic: float = param(
        0.10,
        gt=0,
        doc="m, the same over a deck the tracker predicted worse than touchdown_radius_late "
        "(or not at all) at any tick of the descent",
    )
    touchdown_patience_erratic: float = param(
        4.0,
        gt=0,
        doc="s of descent after which touchdown_radius_erratic is enough over such a deck "
        "(touchdown_patience is the known deck's)",
    )
    touchdown_settle: float = param(0.5, gt=0, doc="s, LANDED without telemetry after this")
    deck_radius: float = param(0.30, gt=0, doc="m, stages this close are over the deck")
    abort_tolerance: float = param(0.15, gt=0, doc="m, go-around point reached: HOLD")
    pose_coast_age: float = param(0.15, gt=0, doc="s, t1: older own pose, coast on the plan")
    pose_abort_age: float = param(0.5, gt=0, doc="s, older own pose while landing: ABORT")
    pose_failsafe_age: float = param(1.5, gt=0, doc="s, t2: older own pose: FAILSAFE (LAND)")
    platform_lost_age: float = param(0.3, gt=0, doc="s, older platform pose: lost")
    reland_attempts: int = param(
        2, ge=0, doc="after a go-around for a lost platform, land again by itself this often"
    )
    reland_delay: float = param(1.0, ge=0, doc="s the platform must be back before re-landing")
    solver_failures_abort: int = param(3, ge=1, doc="k failures in a row: ABORT")
    shifted_plan_max_age: float = param(0.5, gt=0, doc="s, previous plan used up to this age")
    route_clearance: float = param(
        0.15,
        ge=0,
        doc="m, the carrot's route around a pole keeps this beyond the barrier's radius",
    )
    reference_lead: float = param(0.3, ge=0, doc="s, how far ahead a moving reference leads")
    reference_accel: float = param(
        3.0,
        ge=0,
        doc="m/s^2, outside TRACK and DESCEND the horizontal reference starts at the drone's own "
        "position and velocity and closes on the carrot no harder than this (0: the carrot). "
        "The carrot asked a drone at rest for the deck's speed and 1 m/s more at once; the plan "
        "answered with the thrust floor and full rates, dove and chased past poles at 4 m/s. "
        "tune_poles.yaml with slack_decay 0.5: 167/200 landed, 0 collisions (166, 2 without); "
        "tune2.yaml 283/300 (287), 0 collisions",
    )
    reference_bandwidth: float = param(
        3.0, gt=0, doc="rad/s, how fast that reference closes on the carrot (critically damped)"
    )
    feedforward_tilt_max: float = param(
        0.3, ge=0, lt=1.5, doc="rad, bound of the tilt reference that follows the deck's turns"
    )
    track_lambdas: tuple[float, ...] = param(
        (20.0, 20.0, 0.0), ge=0, length=3, doc="J_pos (why 20: landerd/mission/machine.py)"
    )
    descend_lambdas: tuple[float, ...] = param(
        (40.0, 40.0, 0.0),
        ge=0,
        length=3,
        doc="J_pos; z stays 0: a z pull toward the deck outruns the descent rate (1.0 m/s at 20)",
    )
    # the solver-free hover controller (landerd/controller/fallback.py)
    fallback_kp: float = param(2.0, gt=0, doc="1/s^2, position gain")
    fallback_kd: float = param(2.5, gt=0, doc="1/s, velocity gain")
    fallback_attitude_gain: float = param(6.0, gt=0, doc="1/s, attitude error to body rate")
    fallback_yaw_gain: float = param(
        2.0,
        gt=0,
        doc="1/s, yaw error to yaw rate: ArduCopter's yaw follows a rate command far slower "
        "than roll and pitch, and the attitude gain on yaw held a +-2 rad/s limit cycle",
    )
    fallback_tilt_max: float = param(0.35, gt=0, lt=1.5, doc="rad")
    fallback_speed_max: float = param(
        1.0,
        gt=0,
        doc="m/s, the fastest the hover law closes on its point: a far point (the hold point "
        "after an abort in a chase) asked for full tilt until it was reached",
    )
    # IDENTIFY (`landerd identify --fly`): rate and thrust doublets added to the hold setpoint
    identify_rate_step: float = param(
        0.4,
        gt=0,
        le=1.0,
        doc="rad/s, roll/pitch doublet amplitude (peak tilt ~ step x time: 0.2 rad). Long and "
        "small, not short and large: the stand-in's rate loop overshoots (its attitude-error "
        "term), and 1.2 rad/s x 0.2 s left tau undetermined (0.01-0.07 s)",
    )
    identify_yaw_step: float = param(
        0.6,
        gt=0,
        le=1.0,
        doc="rad/s, yaw doublet amplitude: the stand-in's yaw overshoots 40 %, and the measured "
        "rate must stay inside bounds.rate_max (1.5 made the OCP infeasible: solver failures, "
        "ABORT)",
    )
    identify_step_time: float = param(0.5, gt=0, le=1.0, doc="s, each half of a roll/pitch doublet")
    identify_thrust_step: float = param(
        0.15, gt=0, le=0.4, doc="thrust doublet amplitude, fraction of the hover thrust"
    )
    identify_max_offset: float = param(
        0.6, gt=0, doc="m from the hold point that stops the excitation (back to HOLD)"
    )
    identify_max_tilt: float = param(
        0.4, gt=0, lt=1.5, doc="rad of roll or pitch that stops the excitation (back to HOLD)"
    )

    def _check(self) -> Iterator[tuple[str, str]]:
        if not self.pose_coast_age < self.pose_abort_age < self.pose_failsafe_age:
            yield "pose_abort_age", "need pose_coast_age < pose_abort_age < pose_failsafe_age"
        if self.touchdown_radius > self.descent_abort_distance:
            yield "touchdown_radius", "must not exceed descent_abort_distance"
        if not self.touchdown_radius <= self.touchdown_radius_late <= self.descent_abort_distance:
            yield (
                "touchdown_radius_late",
                "must lie between touchdown_radius and descent_abort_distance",
            )
        erratic = self.touchdown_radius_erratic
        if not self.touchdown_radius_late <= erratic <= self.descent_abort_distance:
            yield (
                "touchdown_radius_erratic",
                "must lie between touchdown_radius_late and descent_abort_distance",
            )
        if self.commit_error >= self.descent_abort_distance:
            yield "commit_error", "must be below descent_abort_distance (it would abort at once)"


@dataclass(frozen=True)
class LinkConfig:
    """ArduPilot over MAVLink (landerd/io/mavlink); `landerd configure-autopilot` uses it too."""

    url: str = param(
        "udpin:127.0.0.1:14550",
        doc="udpin:HOST:PORT | udpout:HOST:PORT | tcp:HOST:PORT | serial:DEVICE:BAUD",
    )
    source_system: int = param(1, ge=1, le=255, doc="our sysid (a companion shares the vehicle's)")
    source_component: int = param(191, ge=1, le=255, doc="MAV_COMP_ID_ONBOARD_COMPUTER")
    target_system: int = param(1, ge=1, le=255, doc="the autopilot's sysid")
    target_component: int = param(1, ge=1, le=255, doc="the autopilot's compid")
    heartbeat_hz: float = param(1.0, gt=0, le=10, doc="Hz, companion HEARTBEAT while healthy")
    health_timeout: float = param(
        1.5, gt=0, doc="s, heartbeats stop when the daemon's last 'healthy' report is older"
    )
    link_timeout: float = param(
        3.0, gt=0, doc="s without an autopilot HEARTBEAT = link lost (state must be re-read)"
    )
    guid_timeout: float = param(
        0.5,
        gt=0,
        le=3,
        doc="s, GUID_TIMEOUT configure-autopilot writes; mirrored here: an older setpoint is not sent",
    )
    hold_mode: Literal["BRAKE", "LOITER"] = param(
        "BRAKE", doc="ArduPilot hold mode (LOITER follows the RC throttle stick)"
    )
    origin_lat: float = param(-35.363262, ge=-90, le=90, doc="deg, SET_GPS_GLOBAL_ORIGIN")
    origin_lon: float = param(149.165237, ge=-180, le=180, doc="deg")
    origin_alt: float = param(584.0, doc="m AMSL")
    send_origin: bool = param(True, doc="send the origin (re-sent every 2 s until acknowledged)")
    signing_key_file: str = param(
        "", doc="MAVLink 2 signing key: 32 raw bytes or 64 hex digits; empty = no signing"
    )
    signing_link_id: int = param(0, ge=0, le=255)
    attitude_hz: float = param(50.0, gt=0, le=400, doc="Hz, ATTITUDE stream request")
    imu_hz: float = param(50.0, gt=0, le=400, doc="Hz, HIGHRES_IMU (the accelerometer)")
    local_position_hz: float = param(20.0, gt=0, le=400, doc="Hz, LOCAL_POSITION_NED")
    extended_sys_state_hz: float = param(5.0, gt=0, le=50, doc="Hz, EXTENDED_SYS_STATE")
    sys_status_hz: float = param(2.0, gt=0, le=50, doc="Hz, SYS_STATUS")
    ekf_status_hz: float = param(2.0, gt=0, le=50, doc="Hz, EKF_STATUS_REPORT")
    command_timeout: float = param(1.0, gt=0, doc="s per COMMAND_LONG attempt")
    command_retries: int = param(3, ge=1, le=10, doc="attempts per command")
    param_timeout: float = param(1.0, gt=0, doc="s per PARAM_REQUEST_READ / PARAM_SET attempt")
    param_retries: int = param(3, ge=1, le=10, doc="attempts per parameter")

    def _check(self) -> Iterator[tuple[str, str]]:
        # Checked here so that a missing key file is a config error naming the key, not a
        # failure deep in the daemon's start; its format is checked where it is loaded.
        key = self.signing_key_file
        if key and not (Path(key).is_file() and os.access(key, os.R_OK)):
            yield "signing_key_file", f"cannot read {key!r} (no such file, or no permission)"
        elif key and (mode := Path(key).stat().st_mode & 0o777) & 0o077:
            # whoever can read the key can sign commands the autopilot will obey
            yield (
                "signing_key_file",
                (
                    f"{key!r} has mode {mode:04o}: group or others may read or write it; "
                    f"chmod 600 {key}"
                ),
            )


@dataclass(frozen=True)
class ViconConfig:
    """VICON UDP object stream (and JSON odometry datagrams) in (landerd/io/vicon)."""

    bind: str = param("0.0.0.0")
    port: int = param(51001, ge=0, lt=65536, doc="0: any free port (tests)")
    allowed_sources: tuple[str, ...] = param(
        (),
        doc="source IP addresses accepted; [any]: every host; empty: any host, which "
        "`landerd run` allows only on a loopback bind (the stream is not authenticated)",
    )
    drone_name: str = param("drone", doc="VICON object name of the drone")
    platform_name: str = param("platform", doc="VICON object name of the landing platform")
    obstacle_names: tuple[str, ...] = param((), doc="VICON object names of cylinder obstacles")
    obstacle_radii: tuple[float, ...] = param(
        (), gt=0, doc="m, radius of each obstacle in obstacle_names (VICON has no radius)"
    )
    latency: float = param(
        0.0, ge=0, le=1.0, doc="s, capture-to-arrival delay subtracted from arrival time"
    )
    rotation: Literal["xyz_static", "xyz_rotating"] = param(
        "xyz_static",
        doc="how the three Euler angles compose: static axes R = Rz Ry Rx (ours), "
        "or rotating axes R = Rx Ry Rz",
    )

    def _check(self) -> Iterator[tuple[str, str]]:
        if len(self.obstacle_radii) != len(self.obstacle_names):
            yield (
                "obstacle_radii",
                (
                    f"must have one radius per obstacle name ({len(self.obstacle_names)}), "
                    f"got {len(self.obstacle_radii)}"
                ),
            )
        names = [self.drone_name, self.platform_name, *self.obstacle_names]
        keys = ["drone_name", "platform_name"] + ["obstacle_names"] * len(self.obstacle_names)
        for key, name in zip(keys, names, strict=True):
            if not name or len(name.encode()) > 24:
                yield key, f"object name {name!r} must be 1..24 bytes (VICON's name field)"
        if len(set(names)) != len(names):
            yield "obstacle_names", "drone, platform and obstacle names must differ"
        if ANY_SOURCE in self.allowed_sources and len(self.allowed_sources) > 1:
            yield "allowed_sources", f"{ANY_SOURCE!r} accepts every host: list it alone"

    @property
    def any_source(self) -> bool:
        """Poses from every host are taken (nothing listed, or ``any`` said explicitly)."""
        return not self.allowed_sources or ANY_SOURCE in self.allowed_sources

    def unauthenticated(self) -> str | None:
        """Why ``landerd run`` must not start with this: an empty ``allowed_sources`` on a bind
        other hosts can reach lets anyone send the drone's pose (VICON's UDP stream has no
        authentication). None when the sources are listed, ``any`` is explicit, or only this
        host can send."""
        if self.allowed_sources or _loopback(self.bind):
            return None
        return (
            f"empty on the non-loopback bind {self.bind!r}: any host could send the drone's "
            f"pose; list the VICON host's address, or [{ANY_SOURCE}] to accept every host"
        )


ANY_SOURCE = "any"  # vicon.allowed_sources: [any] accepts every host, said explicitly


def _loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name: it may resolve to anything
        return False


@dataclass(frozen=True)
class RecorderConfig:
    """MCAP flight recorder (landerd/io/recorder)."""

    log_dir: str = param("/var/log/landerd", doc="one flight-*.mcap per flight in here")
    queue_size: int = param(4096, ge=16, doc="records waiting for the writer; more are dropped")
    flush_interval: float = param(
        0.5, gt=0, le=1.0, doc="s, a chunk is closed and written at least this often"
    )
    fsync: bool = param(True, doc="fsync after each flushed chunk (survives power loss)")
    compression: Literal["zstd", "lz4", "none"] = param("zstd")
    platform_size: tuple[float, ...] = param(
        (0.6, 0.6, 0.05), gt=0, length=3, doc="m, deck box drawn in the 3D scene"
    )
    obstacle_height: float = param(2.0, gt=0, doc="m, height of obstacle cylinders drawn")


def is_loopback(host: str) -> bool:
    """True if binding ``host`` reaches this machine only (a name other than localhost: no)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@dataclass(frozen=True)
class FoxgloveConfig:
    """Live view: Foxglove's WebSocket protocol, read-only (landerd/io/foxglove_live)."""

    enabled: bool = param(False, doc="serve the flight live (`landerd run --foxglove` sets it)")
    host: str = param(
        "127.0.0.1",
        doc="address to bind; the server has no authentication: beyond loopback anyone on the "
        "network sees the flight (check-config warns)",
    )
    port: int = param(8765, ge=0, lt=65536, doc="0: any free port (tests; see `landerd status`)")
    backlog: int = param(
        2000, ge=16, doc="messages waiting for one client; a client with more is dropped"
    )
    max_clients: int = param(4, ge=1, le=64, doc="connections beyond this are refused")

    def _check(self) -> Iterator[tuple[str, str]]:
        if not self.host:
            yield "host", "must name an address to bind (127.0.0.1: this machine only)"

    def _warn(self) -> Iterator[tuple[str, str]]:
        if not is_loopback(self.host):
            yield (
                "host",
                f"{self.host!r} is beyond loopback: the Foxglove server has no authentication, "
                "anyone who reaches it sees the flight (it cannot command the vehicle)",
            )


FOXGLOVE_ADDRESS = f"{FoxgloveConfig.host}:{FoxgloveConfig.port}"  # what a bare --foxglove serves


@dataclass(frozen=True)
class DaemonConfig:
    """The 10 Hz loop, the worker and the control socket (landerd/daemon)."""

    rate_hz: float = param(
        10.0,
        gt=0,
        le=100,
        doc="Hz, control loop rate; the horizon stays N x dt (1 s). 20 and 50 Hz landed the "
        "non-paper built-ins no better than 10 (40/40 each, mean FPE 1.15 / 1.23 / 1.30 cm, "
        "within run-to-run spread) at 2x / 5x the solves",
    )
    socket: str = param("/run/landerd/control.sock")
    solve_budget: float = param(
        0.6, gt=0, lt=1, doc="fraction of a tick the worker may take; a later answer is discarded"
    )
    worker_start_timeout: float = param(
        120.0, gt=0, doc="s, a (re)started solver process must be ready within this"
    )
    shutdown_mode: Literal["land", "hold"] = param(
        "land", doc="ArduPilot mode an airborne vehicle is left in on SIGTERM/SIGINT"
    )
    odometry_rate_hz: float = param(40.0, ge=30, le=50, doc="Hz, mocap pose sent as ODOMETRY")
    pose_timeout: float = param(
        0.3, gt=0, doc="s, a drone pose older than this is not forwarded and not 'receiving'"
    )
    max_tick_lag: float = param(
        2.0, gt=0, doc="ticks; a tick started later than this is unhealthy (no WATCHDOG=1)"
    )
    shutdown_odometry: float = param(
        6.0,
        ge=0,
        le=10,
        doc="s; after SIGTERM keep sending ODOMETRY while the vehicle is airborne, so that "
        "ArduPilot's LAND/hold keeps its position (the unit's TimeoutStopSec=15 allows it)",
    )


@dataclass(frozen=True)
class Config:
    vehicle: VehicleConfig = section(VehicleConfig)
    controller: ControllerConfig = section(ControllerConfig)
    estimator: EstimatorConfig = section(EstimatorConfig)
    mission: MissionConfig = section(MissionConfig)
    mavlink: LinkConfig = section(LinkConfig)
    vicon: ViconConfig = section(ViconConfig)
    recorder: RecorderConfig = section(RecorderConfig)
    daemon: DaemonConfig = section(DaemonConfig)
    foxglove: FoxgloveConfig = section(FoxgloveConfig)

    def _check(self) -> Iterator[tuple[str, str]]:
        v, b = self.vehicle, self.controller.bounds
        ceiling = b.thrust_ceiling * 4 * v.thrust_max
        if ceiling <= v.mass * GRAVITY:
            yield (
                "controller.bounds.thrust_ceiling",
                f"{b.thrust_ceiling:g} of four rotors at vehicle.thrust_max ({ceiling:.1f} N) "
                f"cannot hold the mass ({v.mass * GRAVITY:.1f} N)",
            )


def config_warnings(cfg: Any, prefix: str = "") -> list[tuple[str, str]]:
    """(dotted key, message) for each legal but risky value (sections' ``_warn`` methods)."""
    out: list[tuple[str, str]] = []
    warn = getattr(cfg, "_warn", None)
    if warn is not None:
        out += [(f"{prefix}{key}", message) for key, message in warn()]
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if dataclasses.is_dataclass(v):
            out += config_warnings(v, f"{prefix}{f.name}.")
    return out


# ------------------------------------------------------------------------------ loader


def load_config(path: str | Path | None = None) -> Config:
    """Load and validate a YAML file (``None``: the shipped default)."""
    path = Path(path) if path is not None else DEFAULT_CONFIG
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(path, "", f"cannot read: {exc.strerror or exc}") from None
    try:
        data = yaml.safe_load(text)
        duplicate = _duplicate_key(yaml.compose(text, Loader=yaml.SafeLoader))
    except yaml.YAMLError as exc:
        raise ConfigError(path, "", f"not valid YAML: {_yaml_problem(exc)}") from None
    if duplicate is not None:  # YAML keeps the last silently; a user meant one of them
        key, line = duplicate
        raise ConfigError(path, key, f"duplicate key (again on line {line})")
    return config_from_dict(data if data is not None else {}, file=path)


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """PyYAML's multi-line message as one line: what is wrong, and where."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or " ".join(str(exc).split())
    if mark is None:
        return problem
    return f"{problem} (line {mark.line + 1}, column {mark.column + 1})"


def _duplicate_key(node: Any, prefix: str = "") -> tuple[str, int] | None:
    """The first mapping key given twice, as (dotted key, 1-based line), or None."""
    if isinstance(node, yaml.MappingNode):
        seen: set[Any] = set()
        for key_node, value_node in node.value:
            key = f"{prefix}{key_node.value}"
            if key_node.value in seen:
                return key, key_node.start_mark.line + 1
            seen.add(key_node.value)
            found = _duplicate_key(value_node, key + ".")
            if found is not None:
                return found
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            found = _duplicate_key(item, f"{prefix.rstrip('.')}[{i}].")
            if found is not None:
                return found
    return None


_DEFAULT_HEADER = """\
# landerd default configuration. Every key is listed; a file may give any subset.
# Units SI, angles rad, times s. `landerd check-config FILE` validates a file.
# Regenerate after adding a field: python -m landerd.config --write-default
"""


def write_default_config(path: Path = DEFAULT_CONFIG) -> None:
    """Write every key with its default (the test suite checks the file stays in sync)."""
    body = yaml.safe_dump(to_dict(Config()), sort_keys=False, default_flow_style=None, width=100)
    path.write_text(_DEFAULT_HEADER + body)


def config_from_dict(data: Any, file: str | Path | None = None, cls: type = Config) -> Any:
    """Build a (section) config from a plain dict, validating as :func:`load_config` does."""
    return _build(cls, data, file, "")


def replace_in(cfg: Any, dotted: str, value: Any) -> Any:
    """A copy of ``cfg`` with the field at ``dotted`` (``"mavlink.url"``) replaced."""
    head, _, rest = dotted.partition(".")
    if rest:
        return dataclasses.replace(cfg, **{head: replace_in(getattr(cfg, head), rest, value)})
    return dataclasses.replace(cfg, **{head: value})


def to_dict(cfg: Any) -> dict[str, Any]:
    """Plain data (for logs and the recorder's metadata)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        out[f.name] = (
            to_dict(v) if dataclasses.is_dataclass(v) else (list(v) if isinstance(v, tuple) else v)
        )
    return out


# keys a file may still carry from an older landerd: an error that says why they went
REMOVED_KEYS = {
    "controller.inertia_scale": (
        "removed (issue 14): it slowed the paper model's rotation by a factor tuned on the "
        "reported scenarios, a stand-in for ArduPilot's rate loop. controller.model: loop (the "
        "default) models that loop (controller.loop, `landerd identify`); model: paper uses "
        "vehicle.inertia. Delete the key"
    ),
}


def _build(cls: type, data: Any, file: str | Path | None, prefix: str) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(file, prefix.rstrip("."), f"must be a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if f"{prefix}{key}" in REMOVED_KEYS:
            raise ConfigError(file, f"{prefix}{key}", REMOVED_KEYS[f"{prefix}{key}"])
        if key not in fields:
            known = ", ".join(sorted(fields))
            raise ConfigError(file, f"{prefix}{key}", f"unknown key (known: {known})")
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        kwargs[name] = _coerce(hints[name], value, fields[name].metadata, file, f"{prefix}{name}")
    obj = cls(**kwargs)
    check = getattr(obj, "_check", None)
    if check is not None:
        for key, message in check():
            raise ConfigError(file, f"{prefix}{key}", message)
    return obj


def _coerce(tp: Any, value: Any, meta: Any, file: str | Path | None, key: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, file, key + ".")
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _coerce(args[0], value, meta, file, key)
    if origin is Literal:
        choices = typing.get_args(tp)
        if value not in choices:
            raise ConfigError(
                file, key, f"must be one of {', '.join(map(str, choices))}, got {value!r}"
            )
        return value
    if origin is tuple:
        (elem, *_rest) = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(file, key, f"must be a list, got {type(value).__name__}")
        n = meta.get("length") if meta else None
        if n is not None and len(value) != n:
            raise ConfigError(file, key, f"must have {n} elements, got {len(value)}")
        return tuple(_coerce(elem, v, meta, file, f"{key}[{i}]") for i, v in enumerate(value))
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(file, key, f"must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(file, key, f"must be an integer, got {value!r}")
        _check_range(value, meta, file, key)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(file, key, f"must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(file, key, f"must be finite, got {value!r}")
        _check_range(value, meta, file, key)
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(file, key, f"must be a string, got {value!r}")
        return value
    raise ConfigError(file, key, f"unsupported type {tp!r}")  # a bug in a section, not the file


def _check_range(value: float, meta: Any, file: str | Path | None, key: str) -> None:
    if not meta:
        return
    if meta.get("gt") is not None and not value > meta["gt"]:
        raise ConfigError(file, key, f"must be > {meta['gt']}, got {value}")
    if meta.get("ge") is not None and not value >= meta["ge"]:
        raise ConfigError(file, key, f"must be >= {meta['ge']}, got {value}")
    if meta.get("lt") is not None and not value < meta["lt"]:
        raise ConfigError(file, key, f"must be < {meta['lt']}, got {value}")
    if meta.get("le") is not None and not value <= meta["le"]:
        raise ConfigError(file, key, f"must be <= {meta['le']}, got {value}")


if __name__ == "__main__":
    import sys

    if sys.argv[1:] == ["--write-default"]:
        write_default_config()
        print(f"wrote {DEFAULT_CONFIG}")
