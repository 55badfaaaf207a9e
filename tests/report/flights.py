"""Short simulated flights written with the real Recorder (shared by the report tests)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from landerd.config import Config, to_dict
from landerd.io.recorder import Recorder
from landerd.sim.runner import RunResult, run_landing
from landerd.sim.scenario import builtin
from landerd.sim.world import World
from landerd.types import Observations, Pose, StepResult, Telemetry


def record_sim_flight(
    scenario: str, path: Path, time_limit: float | None = None, flush_interval: float = 0.5
) -> RunResult:
    """Fly a built-in scenario through the runner with a Recorder attached (simulated clock)."""
    config = Config()
    sc = builtin(scenario)
    if time_limit is not None:
        sc = dataclasses.replace(sc, time_limit=time_limit)
    rec_cfg = dataclasses.replace(
        config.recorder, log_dir=str(path.parent), fsync=False, flush_interval=flush_interval
    )
    recorder = Recorder(
        rec_cfg,
        metadata={"config": to_dict(config), "scenario": sc.name},
        path=path,
        clock_offset=0.0,
    )

    def on_step(world: World, step: StepResult) -> None:
        # what the runner observed this tick: the world's obstacles and telemetry, and the
        # truth poses as the mocap would see them (the runner keeps its own samples)
        x = world.truth
        drone = Pose(world.t, x[0:3].copy(), x[6:9].copy())
        recorder.record_pose("drone", drone)
        # telemetry from the truth, not world.telemetry(): that draws gyro noise from the
        # world's generator and would change the flight being recorded
        tel = Telemetry(world.t, armed=world.armed, euler=x[6:9].copy(), body_rates=x[9:12].copy())
        obs = Observations(drone=drone, obstacles=world.obstacles, telemetry=tel)
        recorder.record_step(step, obs)

    with recorder:
        result = run_landing(sc, config=config, on_step=on_step)
    return result
