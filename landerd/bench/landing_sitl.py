"""One bench landing through a real ArduCopter SITL, on the wall clock.

``landerd bench landing --autopilot ardupilot`` flies each (scenario, seed) as ``landerd sim
--autopilot ardupilot`` does: the world as SITL's JSON physics (lockstep), the daemon as its own
process on SITL's MAVLink port, the simulated operator waiting for ready to arm. Runs go one
after another (SITL's ports are fixed) and the result is the bench's :class:`RunResult`, so the
table is the same as the stand-in's. Solve times come from the flight file's steps.
"""

from __future__ import annotations

import dataclasses
import shutil
import tempfile
from pathlib import Path

from landerd.sim.runner import RunResult
from landerd.sim.scenario import Scenario


def run_sitl_landing(
    scenario: Scenario, seed: int, config_file: str | None, keep_dir: Path | None = None
) -> RunResult:
    """Fly one landing through real SITL (call inside a loopback-only network namespace)."""
    from landerd.sim.flight import Flight, FlightOptions

    workdir = Path(tempfile.mkdtemp(prefix="landerd-bench-sitl-"))
    options = FlightOptions(
        autopilot="ardupilot", log_dir=str(workdir / "logs"), config=config_file or None
    )
    flight = Flight(options, dataclasses.replace(scenario, seed=seed), workdir)
    try:
        res = flight.run()
        world = flight.sim.world
        result = RunResult(
            scenario=scenario.name,
            seed=seed,
            outcome=res.outcome,
            fpe=res.fpe_m,
            min_clearance=res.min_clearance_m,
            collided=bool(res.collisions),
            touchdown_speed=world.touchdown_speed if res.outcome == "landed" else None,
            solve_times=_solve_times(res.mcap),
            solver_failures=int(res.summary.get("solver", {}).get("solver_failures") or 0),
            land_retries=getattr(flight, "land_retries", 0),
            end_t=res.world_t,
            phases=[(t, name) for name, t in res.phases],
        )
    finally:
        flight.close()
    if keep_dir is not None:
        keep_dir.mkdir(parents=True, exist_ok=True)
        for mcap in (workdir / "logs").glob("*.mcap"):
            shutil.copy2(mcap, keep_dir / f"{scenario.name}-{seed}-{mcap.name}")
    shutil.rmtree(workdir, ignore_errors=True)
    return result


def _solve_times(mcap: str) -> list[float]:
    """Every used NMPC answer's solve time (s), from the flight file."""
    import math

    from landerd.report.load import FlightReadError, load_flight

    if not mcap:
        return []
    try:
        flight = load_flight(mcap)
    except FlightReadError:
        return []
    return [float(t) for t in flight.solve_time if math.isfinite(t)]
