"""The vocabulary every package shares: poses, telemetry, the controller's problem and answer.

Conventions (DESIGN.md): SI units, radians, seconds (monotonic float). World frame z up
(ENU-like), body frame FLU, Euler angles (roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll)
body to world. State order ``[px, py, pz, vx, vy, vz, roll, pitch, yaw, wx, wy, wz]``;
controls are the four rotor thrusts in newtons.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

NX = 12
NU = 4

# State indices, so that no module writes a bare magic number.
PX, PY, PZ, VX, VY, VZ, ROLL, PITCH, YAW, WX, WY, WZ = range(NX)
POS = slice(0, 3)
VEL = slice(3, 6)
ATT = slice(6, 9)
RATE = slice(9, 12)

GRAVITY = 9.80665


def rotation_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Body (FLU) to world (z up) rotation, R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def euler_from_matrix(r: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rotation_matrix` (roll, pitch, yaw), pitch in [-pi/2, pi/2]."""
    pitch = float(np.arcsin(np.clip(-r[2, 0], -1.0, 1.0)))
    roll = float(np.arctan2(r[2, 1], r[2, 2]))
    yaw = float(np.arctan2(r[1, 0], r[0, 0]))
    return np.array([roll, pitch, yaw])


def quaternion_from_matrix(r: np.ndarray) -> np.ndarray:
    """Unit quaternion [w, x, y, z] (w >= 0) of a rotation matrix."""
    tr = np.trace(r)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def matrix_from_quaternion(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion [w, x, y, z] (normalised first)."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Wrap to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True, slots=True)
class Pose:
    """A timestamped rigid-body pose in the world frame (what mocap delivers)."""

    t: float
    position: np.ndarray  # (3,) m
    euler: np.ndarray  # (3,) roll, pitch, yaw, rad


@dataclass(frozen=True, slots=True)
class ObstacleObs:
    """A vertical cylinder obstacle, as seen now."""

    position: np.ndarray  # (2,) x, y in m
    radius: float  # m


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE values, used as is."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


@dataclass(frozen=True, slots=True)
class Telemetry:
    """What the autopilot says of itself, already in world/FLU (io/mavlink_codec converts)."""

    t: float
    armed: bool = False
    mode: str = "UNKNOWN"  # ArduCopter mode name, e.g. "GUIDED", "LAND"
    landed: LandedState = LandedState.UNDEFINED
    euler: np.ndarray | None = None  # (3,) rad, world/FLU convention
    body_rates: np.ndarray | None = None  # (3,) rad/s, FLU
    attitude_t: float | None = None  # time of the attitude sample
    # the accelerometer (HIGHRES_IMU): specific force, body FLU, m/s^2 (at rest [0, 0, +g])
    specific_force: np.ndarray | None = None
    imu_t: float | None = None  # time of the accelerometer sample
    # SYS_STATUS's MAV_SYS_STATUS_PREARM_CHECK health: None while the autopilot has not said
    prearm_ok: bool | None = None
    prearm_reason: str = ""  # the autopilot's newest "PreArm: ..." / "Arm: ..." text


# STATUSTEXTs that carry an arming check's reason (ArduPilot: pre-arm at 1 Hz / on request,
# and the checks of an ARM it refuses)
ARMING_TEXT_PREFIXES = ("PreArm: ", "Arm: ")


class Command(enum.Enum):
    """Operator commands (control socket / CLI / bench)."""

    ARM = "arm"
    LAND = "land"
    ABORT = "abort"
    IDENTIFY = "identify"  # HOLD -> IDENTIFY: the rate and thrust doublets of `identify --fly`


@dataclass(frozen=True, slots=True)
class Observations:
    """Everything the control step may use at one tick; fields are the newest available."""

    drone: Pose | None = None
    platform: Pose | None = None
    obstacles: tuple[ObstacleObs, ...] = ()
    telemetry: Telemetry | None = None


@dataclass(frozen=True, slots=True)
class StageWeights:
    """Diagonal weights of one phase's cost (the NMPC receives them as parameters)."""

    q: np.ndarray  # (12,) stage state weights
    r: np.ndarray  # (4,) stage input weights (deviation from hover thrust)
    q_terminal: np.ndarray  # (12,)
    lambdas: np.ndarray  # (3,) J_pos weights toward the predicted platform


@dataclass(frozen=True, slots=True)
class ControlProblem:
    """One NMPC problem: everything that changes between ticks. The solver is built once."""

    t: float  # time the initial state refers to
    x0: np.ndarray  # (12,)
    x_ref: np.ndarray  # (N+1, 12) reference per stage
    platform: np.ndarray  # (N+1, 3) predicted platform (deck-top target) position per stage
    obstacles: np.ndarray  # (M_max, 3) x, y, r_obs; unused rows have r_obs <= 0
    weights: StageWeights
    surface_z: np.ndarray  # (N+1,) height of the surface below each stage (ground effect)
    disturbance: np.ndarray  # (3,) estimated external acceleration, world frame, m/s^2
    thrust_scale: float = 1.0  # estimated thrust-scale error (1 = model is right)
    # (N+1,) the lowest z the plan may take per stage (from stage 2, where z is a decision;
    # None or -inf: only bounds.z_min)
    floor_z: np.ndarray | None = None


class SolveStatus(enum.Enum):
    OK = "ok"
    MAX_ITER = "max_iter"  # usable but not converged
    INFEASIBLE = "infeasible"
    FAILED = "failed"
    TIMEOUT = "timeout"  # the worker's answer came too late


@dataclass(frozen=True, slots=True)
class Solution:
    """The NMPC's answer."""

    u0: np.ndarray  # (4,) first control: rotor thrusts N (paper) or [T N, rate cmds] (loop)
    x_pred: np.ndarray  # (N+1, 12) predicted states, x_pred[0] = x0
    u_pred: np.ndarray  # (N, 4) predicted controls
    status: SolveStatus
    iterations: int
    solve_time: float  # s, wall time inside the solver call
    slack_max: float = 0.0  # largest CBF/tilt slack used (0 = hard constraints held)
    solver: str = ""
    box_slack: float = 0.0  # how far the plan is past a state box (speed, tilt, rate, z)

    @property
    def usable(self) -> bool:
        return self.status in (SolveStatus.OK, SolveStatus.MAX_ITER)


@dataclass(frozen=True, slots=True)
class Setpoint:
    """What goes to the autopilot: body rates (FLU) and collective thrust."""

    t: float
    body_rates: np.ndarray  # (3,) rad/s, FLU
    thrust_n: float  # collective thrust in newtons
    thrust_norm: float  # T * hover_throttle / (m g), ArduPilot's thrust-as-thrust scale, [0, 1]


class Action(enum.Enum):
    """Requests the control step makes of whoever carries them out (daemon or bench)."""

    ARM = "arm"
    DISARM = "disarm"  # normal disarm (on the ground)
    FORCE_DISARM = "force_disarm"  # motors off now (touchdown), MAV_CMD_COMPONENT_ARM_DISARM 21196
    SET_MODE_GUIDED = "set_mode_guided"
    SET_MODE_LAND = "set_mode_land"  # hand the vehicle to ArduPilot (failsafe)
    SET_MODE_HOLD = "set_mode_hold"  # ArduPilot's own position hold (loiter/brake)


@dataclass(frozen=True, slots=True)
class Event:
    """A logged, counted happening: a phase transition, a rejected packet, a failed solve."""

    t: float
    kind: str  # e.g. "transition", "solver_failure", "outlier"
    message: str
    data: dict = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class StepResult:
    """What one control step produced: sent to the autopilot, logged, counted."""

    t: float
    phase: str  # mission phase name after this step
    setpoint: Setpoint | None  # None: send nothing this tick (idle, landed, handed to ArduPilot)
    actions: tuple[Action, ...] = ()
    events: tuple[Event, ...] = ()
    estimate: np.ndarray | None = None  # (12,) drone state estimate at t
    platform_position: np.ndarray | None = None  # (3,) platform (deck top centre) now
    platform_velocity: np.ndarray | None = None  # (3,)
    platform_prediction: np.ndarray | None = None  # (N+1, 3) what the NMPC was given
    disturbance: np.ndarray | None = None  # (3,) estimated external acceleration
    solution: Solution | None = None  # the NMPC answer used (None: fallback or no solve)
    fallback: str = ""  # "" | "shifted_plan" | "hover" | "idle"
