"""What the flight recorder writes: topic names, JSON schemas and the encoders that fill them.

Foxglove's own schemas are used where one fits, so that a flight opens in Foxglove's 3D panel
(frame ``world``, z up) and its Plot panel without setup:

=========================  ========================  ===========================================
topic                      schema                    content
=========================  ========================  ===========================================
``/tf``                    foxglove.FrameTransform   world -> ``drone`` (the estimate)
``/horizon``               foxglove.PosesInFrame     NMPC predicted drone poses, one per stage
``/platform/prediction``   foxglove.PosesInFrame     predicted platform (deck top) per stage
``/scene``                 foxglove.SceneUpdate      platform deck box and obstacle cylinders
``/log``                   foxglove.Log              every Event (transitions, failures)
``/landerd/step``          landerd.StepResult        the whole control step (below)
``/vicon/<name>``          landerd.Pose              raw mocap poses as received
``/mavlink/<TYPE>``        landerd.MavlinkMessage    autopilot telemetry, fields as a dict
=========================  ========================  ===========================================

Vectors in ``landerd.*`` messages are JSON arrays in landerd's order (state
``[px, py, pz, vx, vy, vz, roll, pitch, yaw, wx, wy, wz]``, controls = four rotor thrusts N);
NaN and infinity are written as ``null``. ``t`` fields are landerd's monotonic seconds; MCAP
log times and Foxglove timestamps are ``t`` plus a per-file offset to the Unix epoch (kept in
the file's ``landerd`` metadata as ``clock_offset``).

The Foxglove schemas below carry the subset of Foxglove's fields that landerd fills, with
Foxglove's names and types (checked against foxglove/schemas ``schemas/jsonschema``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import numpy as np

from landerd.io.jsonable import to_jsonable
from landerd.types import (
    NX,
    Observations,
    Pose,
    StepResult,
    quaternion_from_matrix,
    rotation_matrix,
)

WORLD_FRAME = "world"
DRONE_FRAME = "drone"

TOPIC_TF = "/tf"
TOPIC_HORIZON = "/horizon"
TOPIC_PLATFORM_PREDICTION = "/platform/prediction"
TOPIC_SCENE = "/scene"
TOPIC_LOG = "/log"
TOPIC_STEP = "/landerd/step"

SCHEMA_GENERIC = "landerd.Record"


def vicon_topic(name: str) -> str:
    return f"/vicon/{name}"


def mavlink_topic(msg_type: str) -> str:
    return f"/mavlink/{msg_type}"


# ------------------------------------------------------------------------------ schemas


def _num(description: str = "") -> dict[str, Any]:
    return {"type": "number", "description": description} if description else {"type": "number"}


def _time() -> dict[str, Any]:
    return {
        "type": "object",
        "title": "time",
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
        },
    }


def _xyz(title: str = "foxglove.Vector3") -> dict[str, Any]:
    return {"title": title, "type": "object", "properties": {k: _num() for k in "xyz"}}


def _quaternion() -> dict[str, Any]:
    return {
        "title": "foxglove.Quaternion",
        "type": "object",
        "properties": {k: _num() for k in "xyzw"},
    }


def _pose() -> dict[str, Any]:
    return {
        "title": "foxglove.Pose",
        "type": "object",
        "properties": {"position": _xyz(), "orientation": _quaternion()},
    }


def _color() -> dict[str, Any]:
    return {"title": "foxglove.Color", "type": "object", "properties": {k: _num() for k in "rgba"}}


def _array(items: dict[str, Any], description: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {"type": "array", "items": items}
    if description:
        out["description"] = description
    return out


def _nullable(schema: dict[str, Any]) -> dict[str, Any]:
    return {"anyOf": [schema, {"type": "null"}]}


def _vec(n: int | None, description: str) -> dict[str, Any]:
    out = _array(_nullable({"type": "number"}), description)
    if n is not None:
        out["minItems"] = out["maxItems"] = n
    return out


FRAME_TRANSFORM_SCHEMA: dict[str, Any] = {
    "title": "foxglove.FrameTransform",
    "description": "A transform between two named coordinate frames in 3D space",
    "type": "object",
    "properties": {
        "timestamp": _time(),
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": _xyz(),
        "rotation": _quaternion(),
    },
}

POSES_IN_FRAME_SCHEMA: dict[str, Any] = {
    "title": "foxglove.PosesInFrame",
    "description": "An array of timestamped poses for an object or reference frame in 3D space",
    "type": "object",
    "properties": {"timestamp": _time(), "frame_id": {"type": "string"}, "poses": _array(_pose())},
}

_SCENE_ENTITY: dict[str, Any] = {
    "title": "foxglove.SceneEntity",
    "type": "object",
    "properties": {
        "timestamp": _time(),
        "frame_id": {"type": "string"},
        "id": {"type": "string"},
        "lifetime": {
            "type": "object",
            "title": "duration",
            "properties": {
                "sec": {"type": "integer"},
                "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
            },
        },
        "frame_locked": {"type": "boolean"},
        "cubes": _array(
            {
                "title": "foxglove.CubePrimitive",
                "type": "object",
                "properties": {"pose": _pose(), "size": _xyz(), "color": _color()},
            }
        ),
        "cylinders": _array(
            {
                "title": "foxglove.CylinderPrimitive",
                "type": "object",
                "properties": {
                    "pose": _pose(),
                    "size": _xyz(),
                    "bottom_scale": _num(),
                    "top_scale": _num(),
                    "color": _color(),
                },
            }
        ),
    },
}

SCENE_UPDATE_SCHEMA: dict[str, Any] = {
    "title": "foxglove.SceneUpdate",
    "description": "An update to the entities displayed in a 3D scene",
    "type": "object",
    "properties": {
        "deletions": _array(
            {
                "title": "foxglove.SceneEntityDeletion",
                "type": "object",
                "properties": {
                    "timestamp": _time(),
                    "type": {"type": "integer"},
                    "id": {"type": "string"},
                },
            }
        ),
        "entities": _array(_SCENE_ENTITY),
    },
}

LOG_SCHEMA: dict[str, Any] = {
    "title": "foxglove.Log",
    "description": "A log message",
    "type": "object",
    "properties": {
        "timestamp": _time(),
        "level": {
            "type": "integer",
            "description": "0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal",
        },
        "message": {"type": "string"},
        "name": {"type": "string", "description": "the Event kind"},
        "file": {"type": "string"},
        "line": {"type": "integer", "minimum": 0},
    },
}

_POSE_OBJ = {
    "type": "object",
    "properties": {
        "t": _num("s, monotonic"),
        "position": _vec(3, "m, world"),
        "euler": _vec(3, "rad, roll pitch yaw"),
    },
}

POSE_SCHEMA: dict[str, Any] = {
    "title": "landerd.Pose",
    "description": "A mocap pose as received (world frame, z up)",
    "type": "object",
    "properties": {"name": {"type": "string"}, **_POSE_OBJ["properties"]},
}

STEP_SCHEMA: dict[str, Any] = {
    "title": "landerd.StepResult",
    "description": "One control step: what was observed, estimated, predicted, solved and sent",
    "type": "object",
    "properties": {
        "t": _num("s, monotonic time of the step"),
        "phase": {"type": "string", "description": "mission phase after this step"},
        "fallback": {"type": "string", "description": "'' | shifted_plan | hover | idle"},
        "actions": _array({"type": "string"}),
        "events": _array(
            {
                "type": "object",
                "properties": {
                    "t": _num(),
                    "kind": {"type": "string"},
                    "message": {"type": "string"},
                    "data": {"type": "object"},
                },
            },
            "transitions (with their reasons) and failures of this step",
        ),
        "setpoint": _nullable(
            {
                "type": "object",
                "properties": {
                    "t": _num(),
                    "body_rates": _vec(3, "rad/s FLU"),
                    "thrust_n": _num("N collective"),
                    "thrust_norm": _num("0..1, ArduPilot thrust-as-thrust"),
                },
            }
        ),
        "estimate": _nullable(_vec(NX, "drone state estimate")),
        "platform_position": _nullable(_vec(3, "m, deck top centre now")),
        "platform_velocity": _nullable(_vec(3, "m/s")),
        "platform_prediction": _nullable(_array(_vec(3, ""), "m, per stage, as given to the NMPC")),
        "disturbance": _nullable(_vec(3, "m/s^2, estimated external acceleration")),
        "solution": _nullable(
            {
                "type": "object",
                "properties": {
                    "status": {"type": "string"},
                    "iterations": {"type": "integer"},
                    "solve_time": _num("s"),
                    "slack_max": _num(),
                    "solver": {"type": "string"},
                    "u0": _vec(
                        4,
                        "first control: model paper rotor thrusts N; loop [T N, rate cmd rad/s FLU]",
                    ),
                    "x_pred": _array(_vec(NX, ""), "predicted states, stage 0..N"),
                    "u_pred": _array(_vec(4, ""), "predicted controls, stage 0..N-1"),
                },
            }
        ),
        "observed": _nullable(
            {
                "type": "object",
                "properties": {
                    "drone": _nullable(_POSE_OBJ),
                    "platform": _nullable(_POSE_OBJ),
                    "obstacles": _array(
                        {
                            "type": "object",
                            "properties": {"position": _vec(2, "m"), "radius": _num("m")},
                        }
                    ),
                    "telemetry": _nullable({"type": "object"}),
                },
            }
        ),
    },
}

MAVLINK_SCHEMA: dict[str, Any] = {
    "title": "landerd.MavlinkMessage",
    "description": "A MAVLink message's fields as received (MAVLink's own frames and units)",
    "type": "object",
    "properties": {"t": _num("s, monotonic arrival"), "type": {"type": "string"}},
    "additionalProperties": True,
}

GENERIC_SCHEMA: dict[str, Any] = {
    "title": SCHEMA_GENERIC,
    "type": "object",
    "additionalProperties": True,
}

# schema name -> JSON schema
SCHEMAS: dict[str, dict[str, Any]] = {
    s["title"]: s
    for s in (
        FRAME_TRANSFORM_SCHEMA,
        POSES_IN_FRAME_SCHEMA,
        SCENE_UPDATE_SCHEMA,
        LOG_SCHEMA,
        POSE_SCHEMA,
        STEP_SCHEMA,
        MAVLINK_SCHEMA,
        GENERIC_SCHEMA,
    )
}

# fixed topics -> schema name
TOPICS: dict[str, str] = {
    TOPIC_TF: "foxglove.FrameTransform",
    TOPIC_HORIZON: "foxglove.PosesInFrame",
    TOPIC_PLATFORM_PREDICTION: "foxglove.PosesInFrame",
    TOPIC_SCENE: "foxglove.SceneUpdate",
    TOPIC_LOG: "foxglove.Log",
    TOPIC_STEP: "landerd.StepResult",
}


def schema_json(name: str) -> str:
    """A schema's text as the flight file and the live view carry it."""
    return json.dumps(SCHEMAS[name])


def schema_for(topic: str) -> str:
    """The schema name a topic is written with."""
    if topic in TOPICS:
        return TOPICS[topic]
    if topic.startswith("/vicon/"):
        return "landerd.Pose"
    if topic.startswith("/mavlink/"):
        return "landerd.MavlinkMessage"
    return SCHEMA_GENERIC


# ----------------------------------------------------------------------------- encoders


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> dict[str, float]:
    """Foxglove quaternion {x, y, z, w} of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    w, x, y, z = quaternion_from_matrix(rotation_matrix(roll, pitch, yaw))
    return {"x": float(x), "y": float(y), "z": float(z), "w": float(w)}


def foxglove_time(stamp_ns: int) -> dict[str, int]:
    """{sec, nsec} of a Unix-epoch time in nanoseconds (clamped at 0)."""
    ns = max(0, int(stamp_ns))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _vector3(v: Sequence[float]) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _pose_msg(position: Sequence[float], euler: Sequence[float]) -> dict[str, Any]:
    return {
        "position": _vector3(position),
        "orientation": quaternion_from_euler(*map(float, euler)),
    }


def frame_transform(
    stamp: int, position: Sequence[float], euler: Sequence[float]
) -> dict[str, Any]:
    return {
        "timestamp": foxglove_time(stamp),
        "parent_frame_id": WORLD_FRAME,
        "child_frame_id": DRONE_FRAME,
        "translation": _vector3(position),
        "rotation": quaternion_from_euler(*map(float, euler)),
    }


def poses_in_frame(
    stamp: int, positions: np.ndarray, eulers: np.ndarray | None = None
) -> dict[str, Any]:
    """PosesInFrame of (K, 3) positions, with (K, 3) Euler angles or identity orientations."""
    eulers = np.zeros_like(positions) if eulers is None else eulers
    return {
        "timestamp": foxglove_time(stamp),
        "frame_id": WORLD_FRAME,
        "poses": [_pose_msg(p, e) for p, e in zip(positions, eulers, strict=True)],
    }


_PLATFORM_COLOR = {"r": 0.2, "g": 0.6, "b": 1.0, "a": 0.8}
_OBSTACLE_COLOR = {"r": 1.0, "g": 0.3, "b": 0.2, "a": 0.6}


def scene_update(
    stamp: int,
    platform_position: np.ndarray | None,
    platform_yaw: float,
    obstacles: Sequence[Any],
    platform_size: Sequence[float],
    obstacle_height: float,
) -> dict[str, Any]:
    """SceneUpdate with the deck (a box whose top is at the platform position) and cylinders."""
    entities = []
    if platform_position is not None and np.all(np.isfinite(platform_position)):
        sx, sy, sz = (float(v) for v in platform_size)
        centre = np.asarray(platform_position, dtype=float) - np.array([0.0, 0.0, sz / 2])
        entities.append(
            _entity(
                stamp,
                "platform",
                cubes=[
                    {
                        "pose": _pose_msg(centre, (0.0, 0.0, platform_yaw)),
                        "size": {"x": sx, "y": sy, "z": sz},
                        "color": _PLATFORM_COLOR,
                    }
                ],
            )
        )
    for i, obs in enumerate(obstacles):
        x, y = (float(v) for v in obs.position[:2])
        d = 2.0 * float(obs.radius)
        entities.append(
            _entity(
                stamp,
                f"obstacle/{i}",
                cylinders=[
                    {
                        "pose": _pose_msg((x, y, obstacle_height / 2), (0.0, 0.0, 0.0)),
                        "size": {"x": d, "y": d, "z": float(obstacle_height)},
                        "bottom_scale": 1.0,
                        "top_scale": 1.0,
                        "color": _OBSTACLE_COLOR,
                    }
                ],
            )
        )
    return {"deletions": [], "entities": entities}


def _entity(stamp: int, entity_id: str, **primitives: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "timestamp": foxglove_time(stamp),
        "frame_id": WORLD_FRAME,
        "id": entity_id,
        "lifetime": {"sec": 1, "nsec": 0},  # gone if no longer sent (1 s at any tick rate >= 1 Hz)
        "frame_locked": False,
        "cubes": primitives.get("cubes", []),
        "cylinders": primitives.get("cylinders", []),
    }


_LOG_LEVEL = {"transition": 2}  # Event kinds at info level; everything else is a warning


def log_message(stamp: int, kind: str, message: str) -> dict[str, Any]:
    return {
        "timestamp": foxglove_time(stamp),
        "level": _LOG_LEVEL.get(kind, 3),
        "message": message,
        "name": kind,
        "file": "",
        "line": 0,
    }


def pose_record(name: str, pose: Pose) -> dict[str, Any]:
    return {
        "name": name,
        "t": pose.t,
        "position": to_jsonable(pose.position),
        "euler": to_jsonable(pose.euler),
    }


def step_record(result: StepResult, observations: Observations | None) -> dict[str, Any]:
    """The landerd.StepResult message (plain JSON data)."""
    sol = result.solution
    record = to_jsonable(
        {
            "t": result.t,
            "phase": result.phase,
            "fallback": result.fallback,
            "actions": [a.value for a in result.actions],
            "events": result.events,
            "setpoint": result.setpoint,
            "estimate": result.estimate,
            "platform_position": result.platform_position,
            "platform_velocity": result.platform_velocity,
            "platform_prediction": result.platform_prediction,
            "disturbance": result.disturbance,
            "solution": None
            if sol is None
            else {
                "status": sol.status.value,
                "iterations": sol.iterations,
                "solve_time": sol.solve_time,
                "slack_max": sol.slack_max,
                "solver": sol.solver,
                "u0": sol.u0,
                "x_pred": sol.x_pred,
                "u_pred": sol.u_pred,
            },
            "observed": None if observations is None else observations,
        }
    )
    return record


def step_messages(
    result: StepResult,
    observations: Observations | None,
    stamp: int,
    platform_size: Sequence[float],
    obstacle_height: float,
) -> list[tuple[str, dict[str, Any]]]:
    """Every (topic, message) one control step is recorded as; ``stamp`` is Unix-epoch ns."""
    out: list[tuple[str, dict[str, Any]]] = [(TOPIC_STEP, step_record(result, observations))]
    drone = result.estimate
    if drone is not None and np.all(np.isfinite(drone[:9])):
        out.append((TOPIC_TF, frame_transform(stamp, drone[0:3], drone[6:9])))
    elif observations is not None and observations.drone is not None:
        out.append(
            (
                TOPIC_TF,
                frame_transform(stamp, observations.drone.position, observations.drone.euler),
            )
        )
    if result.solution is not None and result.solution.x_pred is not None:
        x = np.asarray(result.solution.x_pred, dtype=float)
        if x.ndim == 2 and x.shape[1] >= 9 and np.all(np.isfinite(x[:, :9])):
            out.append((TOPIC_HORIZON, poses_in_frame(stamp, x[:, 0:3], x[:, 6:9])))
    if result.platform_prediction is not None:
        p = np.asarray(result.platform_prediction, dtype=float)
        if p.ndim == 2 and p.shape[1] == 3 and np.all(np.isfinite(p)):
            out.append((TOPIC_PLATFORM_PREDICTION, poses_in_frame(stamp, p)))
    platform_yaw = 0.0
    if observations is not None and observations.platform is not None:
        platform_yaw = float(observations.platform.euler[2])
    obstacles = observations.obstacles if observations is not None else ()
    if result.platform_position is not None or obstacles:
        out.append(
            (
                TOPIC_SCENE,
                scene_update(
                    stamp,
                    result.platform_position,
                    platform_yaw,
                    obstacles,
                    platform_size,
                    obstacle_height,
                ),
            )
        )
    for event in result.events:
        out.append((TOPIC_LOG, log_message(stamp, event.kind, event.message)))
    return out
