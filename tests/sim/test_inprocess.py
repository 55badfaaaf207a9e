"""The bench's in-process autopilot: the stand-in driven with the daemon's frames, no sockets."""

from __future__ import annotations

import dataclasses

import numpy as np

from landerd.config import Config
from landerd.controller.nmpc import make_nmpc
from landerd.pilot import Pilot
from landerd.sim.autopilot_arming import BootTimes
from landerd.sim.inprocess import InProcessAutopilot
from landerd.sim.scenario import builtin
from landerd.sim.world import World
from landerd.types import GRAVITY, Action, Command, Observations, Setpoint

SAFETY_MARGIN = 0.30  # m, the paper's: centre to obstacle surface


def test_frames_reach_the_stand_in_and_telemetry_comes_back() -> None:
    world = World(builtin("static"), seed=1)
    ap = InProcessAutopilot(world)
    pose = None
    early = None
    while ap.telemetry().prearm_ok is not True:  # external navigation until ready to arm
        for sample in world.mocap():
            if sample.object == "drone" and sample.pose is not None:
                pose = sample.pose
        if pose is not None:
            ap.forward_pose(pose, np.zeros(3))
        ap.advance(0.02)
        if early is None and world.t > 10.0:
            assert ap.carry_out(Action.SET_MODE_GUIDED).ok
            early = ap.carry_out(Action.ARM)  # ArduPilot's refusal, with its reason
            assert ap.telemetry().prearm_ok is False
        assert world.t < 30.0, "never ready to arm"
    assert early is not None and not early.ok and early.result == 4
    assert early.texts == ("Arm: Accels inconsistent",) and ap.transient(early)
    assert ap.telemetry().prearm_reason == "Arm: Accels inconsistent"
    assert 22.5 < world.t < 24.0  # recordings C / D: ready ~23 s after power-on
    # HIGHRES_IMU, asked for as the daemon's link does: the accelerometer at rest reads +g up
    # (FRD on the wire, FLU here), with the truth's bias and within its noise
    resting = ap.telemetry()
    assert resting.imu_t is not None and world.t - resting.imu_t <= 0.02 + 1e-9
    tr = world.scenario.truth
    expected = np.array(tr.accel_bias) + np.array([0.0, 0.0, GRAVITY])
    assert np.all(np.abs(resting.specific_force - expected) < 5 * tr.accel_std + 1e-3)
    ap.carry_out(Action.SET_MODE_GUIDED)
    assert ap.carry_out(Action.ARM).ok
    ap.advance(1.2)
    tel = ap.telemetry()
    assert tel.mode == "GUIDED" and tel.armed
    assert tel.euler is not None and abs(tel.euler[0]) < 0.05
    # thrust-as-thrust above hover lifts off once the arming delay is over
    for _ in range(40):
        ap.send_setpoint(Setpoint(world.t, np.zeros(3), 0.0, 0.7))
        ap.advance(0.05)
    assert world.truth[2] > 0.3
    ap.carry_out(Action.FORCE_DISARM)
    ap.advance(1.0)
    assert not ap.telemetry().armed


def test_a_landing_through_the_stand_in() -> None:
    world = World(builtin("moving_obstacle"), seed=2)
    ap = InProcessAutopilot(world, boot=BootTimes.long_ago())  # powered on long before
    config = Config()
    pilot = Pilot(config, hover_throttle=ap.hover_throttle)
    nmpc = make_nmpc(config.vehicle, config.controller)
    latest: dict = {}
    armed = landing = False
    phases = []
    while world.t < 40.0 and not (world.landed and pilot.phase == "LANDED"):
        now = world.t
        for sample in world.mocap():
            latest[sample.object] = sample.pose
        if latest.get("drone") is not None:
            ap.forward_pose(latest["drone"], None)
        if not armed and now > 0.5:
            armed = pilot.command(now, Command.ARM)[0]
        if armed and not landing and now > 8.0:
            landing = pilot.command(now, Command.LAND)[0]
        obs = Observations(
            latest.get("drone"), latest.get("platform"), world.obstacles, ap.telemetry()
        )
        problem = pilot.prepare(now, obs)
        solution = nmpc.solve(problem) if problem is not None else None
        step = pilot.finish(now, solution if solution is not None and solution.usable else None)
        if not phases or phases[-1] != step.phase:
            phases.append(step.phase)
        ap.advance(0.02)
        for action in step.actions:
            ap.carry_out(action)
        if step.setpoint is not None:
            ap.send_setpoint(step.setpoint)
        ap.advance(0.08)
    assert world.landed, (world.outcome, phases)
    assert phases[-3:] == ["DESCEND", "TOUCHDOWN", "LANDED"]
    assert world.fpe is not None and world.fpe < 0.02
    # truth: the drone's centre kept the 0.30 m safety margin from the obstacle's surface
    assert not world.collided and world.min_clearance is not None
    assert world.min_clearance >= SAFETY_MARGIN, world.min_clearance


def test_a_command_delay_holds_each_setpoint_back_by_that_long() -> None:
    sc = builtin("static")
    sc = dataclasses.replace(sc, truth=dataclasses.replace(sc.truth, command_delay=0.035))
    world = World(sc, seed=1)
    ap = InProcessAutopilot(world)
    ap.advance(0.5)
    seen = ap.vehicle.counters  # not GUIDED: the stand-in counts each setpoint it ignores
    for k in range(3):  # in order, each 35 ms after it was sent
        ap.send_setpoint(Setpoint(world.t, np.zeros(3), 0.0, 0.6))
        ap.advance(0.030)
        assert seen.get("attitude_target_ignored_mode", 0) == k
        ap.advance(0.010)
        assert seen.get("attitude_target_ignored_mode", 0) == k + 1
    undelayed = InProcessAutopilot(World(builtin("static"), seed=1))
    undelayed.send_setpoint(Setpoint(0.0, np.zeros(3), 0.0, 0.6))
    assert undelayed.vehicle.counters.get("attitude_target_ignored_mode", 0) == 1
