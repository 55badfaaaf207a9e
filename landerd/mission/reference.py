"""What each phase asks of the NMPC: per-stage reference, J_pos weights, surface below.

References are "carrots": the offset between the drone and the phase's target (a hold point,
a point above the *predicted* platform) shrinks at a bounded speed over the horizon, so a far
target never becomes a step the NMPC would answer with a full tilt, and the velocity
reference is the target's own velocity plus that bounded closing speed.

Ground effect. Penalising the deviation from the out-of-ground-effect hover thrust made the
prototype hover ~9 cm above the deck: near the deck less thrust holds the drone, so reaching
the deck costs input deviation the position error no longer pays for. The descent therefore
aims ``descent_undershoot`` below the resting height (centre = deck top + gear height), i.e.
below the deck top itself, and J_pos pulls toward the deck top with the raised descent
lambdas; the touchdown decision (feet within ``touchdown_height``) cuts the motors before the
drone could settle above it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from landerd.config import ControllerConfig, MissionConfig, VehicleConfig
from landerd.mission.machine import Mission, Phase
from landerd.mission.route import keep_out, path_length, point_along, route
from landerd.types import GRAVITY, NX, PITCH, ROLL, VEL, YAW, wrap_angle

FLOOR_SLACK = 0.05  # m below where the plan means to end: the floor is a guard, not a target


@dataclass(frozen=True)
class PhaseReference:
    x_ref: np.ndarray  # (N+1, 12)
    platform: np.ndarray  # (N+1, 3) J_pos target per stage
    lambdas: np.ndarray  # (3,)
    surface_z: np.ndarray  # (N+1,)
    floor_z: np.ndarray  # (N+1,) the lowest the plan may go (ControlProblem.floor_z)


def carrot(
    p: np.ndarray,
    targets: np.ndarray,
    target_velocity: np.ndarray,
    taus: np.ndarray,
    speed_xy: float,
    speed_z: float,
    lead: float,
    discs: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, 3) and velocities (n, 3) closing on moving targets at bounded speeds.

    Horizontally the closing runs along the route around ``discs`` (rows x, y, radius; see
    :mod:`landerd.mission.route`), the straight line when nothing is in the way.
    """
    offset = targets[0] - p  # what is still to close, relative to the target's motion
    pos = np.array(targets, dtype=float)
    vel = np.array(np.broadcast_to(target_velocity, (len(taus), 3)), dtype=float)
    path = route(p[0:2], targets[0, 0:2], discs) if discs is not None else None
    if path is not None and len(path) > 2:
        # the point the straight carrot would take, but along the route: arc length covered
        # at the bounded speed, plus the target's own motion since now
        s = speed_xy * (taus + lead)
        points, tangents = point_along(path, s)
        pos[:, 0:2] = points + (targets[:, 0:2] - targets[0, 0:2])
        moving = s < path_length(path)
        vel[:, 0:2] += np.where(moving, speed_xy, 0.0)[:, None] * tangents
        axes_speeds: tuple[tuple[slice, float], ...] = ((slice(2, 3), speed_z),)
    else:
        axes_speeds = ((slice(0, 2), speed_xy), (slice(2, 3), speed_z))
    for axes, speed in axes_speeds:
        dist = float(np.linalg.norm(offset[axes]))
        if dist < 1e-9:
            continue
        direction = offset[axes] / dist
        remaining = np.maximum(0.0, dist - speed * (taus + lead))
        pos[:, axes] -= remaining[:, None] * direction
        vel[:, axes] += np.where(remaining > 0, speed, 0.0)[:, None] * direction
    return pos, vel


def reachable(
    p: np.ndarray,
    v: np.ndarray,
    pos: np.ndarray,
    vel: np.ndarray,
    taus: np.ndarray,
    accel_max: float,
    bandwidth: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The carrot (``pos``, ``vel``, (n, d)) as the drone at ``p`` moving at ``v`` can follow
    it: a critically damped second-order pull toward it, its acceleration capped at
    ``accel_max``, from the drone's own state at ``taus[0]``."""
    r, rv = np.array(p, dtype=float), np.array(v, dtype=float)
    out_p, out_v = np.empty_like(pos), np.empty_like(vel)
    out_p[0], out_v[0] = r, rv
    w2, w = bandwidth * bandwidth, 2.0 * bandwidth
    for k in range(1, len(taus)):
        h = float(taus[k] - taus[k - 1])
        a = w2 * (pos[k - 1] - r) + w * (vel[k - 1] - rv)
        norm = float(np.linalg.norm(a))
        if norm > accel_max:
            a *= accel_max / norm
        r = r + h * rv + 0.5 * h * h * a
        rv = rv + h * a
        out_p[k], out_v[k] = r, rv
    return out_p, out_v


def route_discs(
    obstacles: np.ndarray | None, controller: ControllerConfig, mission: MissionConfig
) -> np.ndarray | None:
    """The discs the route keeps clear of: each pole beyond the barrier's own radius by
    ``route_clearance`` (a carrot on the barrier's edge would have the plan ride it)."""
    if obstacles is None:
        return None
    discs = np.array(obstacles, dtype=float).reshape(-1, 3)
    used = discs[:, 2] > 0
    discs[used, 2] += controller.safety_margin + controller.cbf_buffer + mission.route_clearance
    return discs


def phase_reference(
    mission: Mission,
    x: np.ndarray,
    times: np.ndarray,
    platform_pred: np.ndarray | None,
    platform_velocity: np.ndarray | None,
    controller: ControllerConfig,
    obstacles: np.ndarray | None = None,
    disturbance: np.ndarray | None = None,
) -> PhaseReference:
    """The reference for the mission's current phase from state x at times[0].

    ``obstacles``: rows (x, y, radius), radius <= 0 unused (the OCP's convention); the carrot
    of every phase but the descent routes around them. ``disturbance``: the estimator's
    external acceleration, which the reference tilt over the deck holds against.
    """
    c: MissionConfig = mission.config
    veh: VehicleConfig = mission.vehicle
    n = len(times)
    taus = times - times[0]
    p = x[0:3]
    phase = mission.phase
    lambdas = np.asarray(controller.lambdas, dtype=float)
    discs = route_discs(obstacles, controller, c)
    # the deck's velocity and acceleration along the predicted path, per stage (its vertical
    # motion is noise: not chased)
    if platform_pred is not None and n > 2:
        vp = np.gradient(platform_pred, times, axis=0, edge_order=2)
        vp[:, 2] = 0.0
        ap = np.gradient(vp, times, axis=0, edge_order=2)
    else:
        v0 = np.zeros(3) if platform_velocity is None else np.asarray(platform_velocity, float)
        vp = np.tile([v0[0], v0[1], 0.0], (n, 1))
        ap = np.zeros((n, 3))

    if phase in (Phase.APPROACH, Phase.TRACK) and platform_pred is not None:
        targets = platform_pred + np.array([0.0, 0.0, c.approach_height])
        speed_z = c.takeoff_climb_rate if targets[0, 2] > p[2] else c.descent_rate
        pos, vel = carrot(p, targets, vp, taus, c.approach_speed, speed_z, c.reference_lead, discs)
        if phase is Phase.TRACK:
            lambdas = np.asarray(c.track_lambdas, dtype=float)
    elif phase is Phase.DESCEND and platform_pred is not None:
        targets = platform_pred.copy()
        pos, vel = carrot(p, targets, vp, taus, c.approach_speed, c.descent_rate, c.reference_lead)
        # height: a ramp anchored where the descent began (a carrot relative to the drone alone
        # is chased ever faster), kept between "descending at the rate from here" and the lead
        # below that, ending below the resting height (ground effect, see above)
        final = platform_pred[:, 2] + veh.gear_height - c.descent_undershoot
        t0, z0 = mission.descent_start
        ramp = np.clip(
            z0 - c.descent_rate * (times - t0),
            p[2] - c.descent_rate * (taus + c.reference_lead),
            p[2] - c.descent_rate * taus,
        )
        # off centre near the deck: wait above it until centred (never touch down off the deck)
        if np.linalg.norm(p[0:2] - platform_pred[0, 0:2]) > mission.touchdown_radius(times[0]):
            gate = platform_pred[:, 2] + veh.gear_height + c.descent_gate_height
            final = np.maximum(final, gate)  # below it: back up (holding the height ratchets down)
        pos[:, 2] = np.maximum(final, ramp)
        vel[:, 2] = np.where(pos[:, 2] > final + 1e-9, -c.descent_rate, 0.0)
        lambdas = np.asarray(c.descend_lambdas, dtype=float)
    else:  # TAKEOFF, HOLD, ABORT (and a landing phase in the instant the platform is gone)
        targets = np.tile(mission.hold_point, (n, 1))
        speed_z = c.takeoff_climb_rate if targets[0, 2] > p[2] else c.descent_rate
        pos, vel = carrot(
            p, targets, np.zeros(3), taus, c.approach_speed, speed_z, c.reference_lead, discs
        )

    if c.reference_accel > 0 and phase not in (Phase.TRACK, Phase.DESCEND):
        pos[:, 0:2], vel[:, 0:2] = reachable(
            p[0:2],
            x[3:5],
            pos[:, 0:2],
            vel[:, 0:2],
            taus,
            c.reference_accel,
            c.reference_bandwidth,
        )
    target = None if platform_pred is None else np.array(platform_pred, dtype=float)
    if discs is not None:
        # a deck the plan follows past a pole must not pull it into the barrier: fought by the
        # cost, the soft barrier left the RTI bang-bang thrust, and the drone dove and hit the
        # pole (envelope run 55, a cart pushed 22 cm past one). In every phase: the carrot along
        # a route is shifted by the deck's motion, and that shift put stages inside a pole the
        # route went round (envelope runs 102 and 735 hit a pole in APPROACH)
        keep_out(pos[:, 0:2], vel[:, 0:2], discs)
        if target is not None:
            keep_out(target[:, 0:2], np.zeros((n, 2)), discs)
    x_ref = np.zeros((n, NX))
    x_ref[:, 0:3] = pos
    x_ref[:, VEL] = vel
    x_ref[:, YAW] = x[YAW] + float(wrap_angle(mission.yaw_ref - x[YAW]))  # never the long way
    if platform_pred is not None and phase in (Phase.APPROACH, Phase.TRACK, Phase.DESCEND):
        # the tilt that keeps up with the deck: its acceleration (a curve needs one), the drag
        # at its speed and the estimated push of the air. Without it the tilt cost held the
        # drone behind the deck on a circle (10 cm at 1 m/s on 3 m), and, once the model has
        # drag, behind any deck that moves (the tilt that holds a speed is a cost otherwise)
        need = ap + np.asarray(veh.drag, dtype=float) * vp
        if disturbance is not None:
            need[:, 0:2] -= np.asarray(disturbance, dtype=float)[0:2]
        cy, sy = np.cos(x_ref[:, YAW]), np.sin(x_ref[:, YAW])
        a_fwd = cy * need[:, 0] + sy * need[:, 1]
        a_left = -sy * need[:, 0] + cy * need[:, 1]
        lim = c.feedforward_tilt_max
        x_ref[:, PITCH] = np.clip(np.arctan2(a_fwd, GRAVITY), -lim, lim)
        x_ref[:, ROLL] = np.clip(np.arctan2(-a_left, GRAVITY), -lim, lim)

    surface = np.full(n, c.ground_z)
    if platform_pred is None:
        platform = pos.copy()
        lambdas = np.zeros(3)
    else:
        assert target is not None
        platform = target
        deck = np.asarray(platform_pred, dtype=float)
        over_deck = np.linalg.norm(pos[:, 0:2] - deck[:, 0:2], axis=1) < c.deck_radius
        surface = np.where(over_deck, deck[:, 2], surface)
        if phase not in (Phase.TRACK, Phase.DESCEND):
            lambdas = np.asarray(controller.lambdas, dtype=float)
    floor = plan_floor(mission, phase, p[2], taus, surface)
    return PhaseReference(
        x_ref=x_ref, platform=platform, lambdas=lambdas, surface_z=surface, floor_z=floor
    )


def plan_floor(
    mission: Mission, phase: Phase, z: float, taus: np.ndarray, surface: np.ndarray
) -> np.ndarray:
    """The lowest z the plan may take per stage.

    Only the descent and the take-off plan near the surface; every other phase keeps
    ``plan_floor_height`` above it, or rises toward that at the climb rate from a vehicle
    already lower (an abort near the deck climbs out, it is not yanked up). Without it a plan
    whose first stages are pinned by a barrier row found collective thrust its one lever: it
    cut the thrust, dove (plans 0.5-1.2 m down, to below the ground) and the vehicle followed
    (tune.yaml run 114: 0.17 m above the ground between two poles).
    """
    c = mission.config
    resting = surface + mission.vehicle.gear_height
    if phase is Phase.DESCEND:
        return resting - c.descent_undershoot - FLOOR_SLACK
    if phase is Phase.TAKEOFF:
        return resting - FLOOR_SLACK
    return np.minimum(surface + c.plan_floor_height, z + c.takeoff_climb_rate * taus)
