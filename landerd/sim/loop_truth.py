"""The stand-in's own body-rate response, as the loop model's constants: what identify must find.

The stand-in has no tau: its rate response is a chain (landerd/sim/autopilot_control.py then
landerd/sim/world.py): the rate input is acceleration-limited by ATC_ACCEL_R/P/Y_MAX into a
rate target, integrated into an attitude target whose error comes back through ATC_ANG_*_P, and
the world's rate PI (``truth.rate_gains``, I = P x ``rate_integral``) drives the rotors through
their lag (``truth.motor_tau``) and the gyro filter (``truth.gyro_filter_hz``). For roll with the
defaults: P = 18/s on a 0.03 s motor lag is a second-order loop with w_n = sqrt(18 / 0.03) =
24.5 rad/s and damping 1 / (2 sqrt(18 x 0.03)) = 0.68; the attitude-error term ATC_ANG_RLL_P 4.5
later makes up the angle the lag lost. The first-order constants of that chain are those that
reproduce it best: here the chain is flown directly, on the stand-in and its world in this
process (no sockets, no daemon, no transport delay), the IDENTIFY doublets sent at the
autopilot's 400 Hz loop, the *true* body rates recorded at every loop step without noise, and
the loop model fitted to them with the same output-error fit identify uses. The acceleration
limit it gives is the chain's (ATC_ACCEL_*_MAX caps the rate target; the attitude-error term
adds a little on top).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from landerd.config import Config
from landerd.identify.fit import AxisFit, fit_rate_axis
from landerd.identify.series import FlightSeries
from landerd.mission.excitation import excitation, schedule
from landerd.sim.scenario import Mocap, Scenario, Wind
from landerd.types import Pose, Setpoint

_HOLD_Z = 1.5  # m, centre height of the airborne start
_HOLD_GAIN = 1.0  # 1/s, attitude error to rate command (what keeps the vehicle level)
_Z_GAIN, _VZ_GAIN = 2.0, 2.0  # 1/s^2, 1/s: height hold on the thrust


def standin_truth(scenario: Scenario, config: Config | None = None) -> list[AxisFit]:
    """The loop model's constants per axis (roll, pitch, yaw) of the stand-in on ``scenario``'s
    truth (its rate loop, motor lag, gyro filter, inertia), noise and wind removed."""
    from landerd.sim.inprocess import InProcessAutopilot
    from landerd.sim.world import World

    config = config if config is not None else Config()
    sc = _quiet(scenario)
    world = World(sc, seed=sc.seed, vehicle=config.vehicle)
    ap = InProcessAutopilot(world, params={"MOT_THST_HOVER": world.hover_throttle})
    ap.vehicle.start_in_flight()
    mission = config.mission
    h = ap.vehicle.dt
    duration = schedule(mission)[1]
    hover_norm = float(ap.hover_throttle)
    hover_n = config.vehicle.mass * 9.80665
    cmd_t, cmds, meas = [], [], []
    t0 = float(world.t)
    n = round(duration / h)
    per_tick = max(1, round(1.0 / (config.daemon.rate_hz * h)))
    hold = np.zeros(3)
    thrust_norm = hover_norm
    for k in range(n):
        since = k * h
        x = world.truth
        if k % per_tick == 0:
            # a tick's hold (the NMPC's part in flight): level, yaw and height back, on truth
            hold = -_HOLD_GAIN * np.array([x[6], x[7], x[8]])
            climb = _Z_GAIN * (_HOLD_Z - x[2]) - _VZ_GAIN * x[5]
            thrust_norm = (
                hover_norm * (1.0 + climb / 9.80665) / max(np.cos(x[6]) * np.cos(x[7]), 0.7)
            )
        # the pose the daemon forwards (ArduPilot's EKF runs on it: without it, LAND)
        ap.forward_pose(Pose(float(world.t), x[0:3].copy(), x[6:9].copy()), x[3:6].copy())
        rates = excitation(mission, since)[0] + hold
        t = t0 + since
        ap.send_setpoint(Setpoint(t=t, body_rates=rates, thrust_n=hover_n, thrust_norm=thrust_norm))
        cmd_t.append(t)
        cmds.append(rates)
        meas.append((float(world.t), *x[9:12]))
        ap.advance(h)
    m = np.array(meas)
    series = FlightSeries(
        source=f"stand-in truth {sc.name}",
        cmd_t=np.array(cmd_t),
        cmd_rates=np.array(cmds),
        meas_t=m[:, 0],
        meas_rates=m[:, 1:4],
        thr_t=np.zeros(0),
        throttle=np.zeros(0),
        vz_t=np.zeros(0),
        vz_up=np.zeros(0),
        tilt_cos=np.zeros(0),
        active=[(t0, t0 + duration)],
        airborne=[(t0, t0 + duration)],
    )
    accel = config.controller.loop.rate_accel_max
    fits = [fit_rate_axis(series, i, accel[i]) for i in range(3)]
    return [f for f in fits if f is not None]


def standin_replay_truth(
    scenario: Scenario, series: FlightSeries, config: Config | None = None
) -> list[AxisFit]:
    """The loop model's constants of the stand-in for the inputs a flight actually gave: the
    flight's rate and thrust commands (``series``, its active intervals) replayed on the
    stand-in and its noise-free world in this process, the true rates fitted.

    The stand-in's chain is not first order, so its best first-order constants depend on the
    input (the NMPC's chatter on top of the doublets weighs the fast part more than a gentle
    hold does): this is the truth a fit of that flight must find. Open loop: the commands were
    the closed loop's, on the same airframe, and each interval starts from hover."""
    from landerd.sim.inprocess import InProcessAutopilot
    from landerd.sim.world import World

    config = config if config is not None else Config()
    sc = _quiet(scenario)
    accel = config.controller.loop.rate_accel_max
    cmd_all, meas_all, cmd_t_all, active = [], [], [], []
    offset = 0.0
    for lo, hi in series.active:
        world = World(sc, seed=sc.seed, vehicle=config.vehicle)
        ap = InProcessAutopilot(world, params={"MOT_THST_HOVER": world.hover_throttle})
        ap.vehicle.start_in_flight()
        h = ap.vehicle.dt
        t0 = float(world.t)
        for k in range(round((hi - lo) / h)):
            t = lo + k * h
            j = max(int(np.searchsorted(series.cmd_t, t, side="right")) - 1, 0)
            i = max(int(np.searchsorted(series.thr_t, t, side="right")) - 1, 0)
            rates = series.cmd_rates[j]
            thrust = float(series.throttle[i]) if series.throttle.size else ap.hover_throttle
            x = world.truth
            ap.forward_pose(Pose(float(world.t), x[0:3].copy(), x[6:9].copy()), x[3:6].copy())
            ap.send_setpoint(Setpoint(t=t, body_rates=rates, thrust_n=0.0, thrust_norm=thrust))
            tt = offset + float(world.t) - t0
            cmd_t_all.append(tt)
            cmd_all.append(rates)
            meas_all.append((tt, *x[9:12]))
            ap.advance(h)
        active.append((offset, offset + hi - lo))
        offset += hi - lo + 10.0
    m = np.array(meas_all)
    replay = dataclasses.replace(
        series,
        source=f"stand-in replay {sc.name}",
        cmd_t=np.array(cmd_t_all),
        cmd_rates=np.array(cmd_all),
        meas_t=m[:, 0],
        meas_rates=m[:, 1:4],
        active=active,
    )
    fits = [fit_rate_axis(replay, i, accel[i]) for i in range(3)]
    return [f for f in fits if f is not None]


def _quiet(scenario: Scenario) -> Scenario:
    """The scenario hovering at the hold height in still air, its sensors without noise."""
    return dataclasses.replace(
        scenario,
        drone=dataclasses.replace(scenario.drone, start=(0.0, 0.0, _HOLD_Z)),
        obstacles=(),
        wind=Wind(),
        mocap=Mocap(position_std=0.0, attitude_std=0.0, latency=0.0, rate=scenario.mocap.rate),
        truth=dataclasses.replace(scenario.truth, gyro_std=0.0),
    )
