"""Re-fly one run of a campaign exactly and write its flight file (``landerd report`` reads it).

The run is drawn again from ``OUT/campaign.json`` (the campaign as it was flown: scenarios and
configuration included, so an edited campaign file or scenario does not change the replay) and
flown by the same code as on a worker. Each control step goes to the recorder with what the
daemon would have observed then (the newest delivered mocap poses, the obstacles), and the
truth of the world on ``/sim/truth``; the file's metadata carries the configuration and the
run's record.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from landerd.campaign.draw import draw_run
from landerd.campaign.fly import fixed_timing, fly_drawn, run_record
from landerd.campaign.spec import campaign_from_record
from landerd.campaign.store import CAMPAIGN_FILE, read_campaign_file
from landerd.config import replace_in, to_dict
from landerd.io.recorder import Recorder
from landerd.types import Observations, StepResult

TOPIC_TRUTH = "/sim/truth"


def replay(
    out: str | Path, index: int, mcap: str | Path | None = None
) -> tuple[Path, dict[str, Any]]:
    """(the flight file, the run's record as replayed)."""
    out = Path(out)
    campaign = campaign_from_record(read_campaign_file(out), file=out / CAMPAIGN_FILE)
    run = draw_run(campaign, index)
    path = Path(mcap) if mcap is not None else out / f"run-{index:05d}.mcap"
    config = fixed_timing(run.config)
    rec_cfg = replace_in(config.recorder, "queue_size", 1 << 20)  # simulated time outruns a disk
    rec_cfg = replace_in(rec_cfg, "fsync", False)
    recorder = Recorder(
        rec_cfg,
        metadata={"config": to_dict(config), "campaign_run": run.drawn | {"run": index}},
        path=path,
        clock_offset=0.0,
    )

    def on_step(world: Any, step: StepResult) -> None:
        drone, platform = world.latest_mocap("drone"), world.latest_mocap("platform")
        obs = Observations(
            drone=None if drone is None else drone.pose,
            platform=None if platform is None else platform.pose,
            obstacles=world.obstacles,
            telemetry=None,
        )
        recorder.record_step(step, obs)
        x = world.truth
        recorder.record(
            TOPIC_TRUTH,
            world.t,
            {"t": world.t, "x": x.tolist(), "deck": world.platform.position.tolist()},
        )

    try:
        result = fly_drawn(run, on_step=on_step)
    finally:
        recorder.close(timeout=60.0)
    return path, run_record(run, result, result.outcome)
