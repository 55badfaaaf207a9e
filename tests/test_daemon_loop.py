"""The daemon's control loop yields to the event loop every tick, however late it runs."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

from landerd.config import Config, replace_in
from landerd.daemon import Daemon


def _daemon(tmp_path: Path, rate_hz: float) -> Daemon:
    cfg = replace_in(Config(), "daemon.socket", str(tmp_path / "control.sock"))
    return Daemon(replace_in(cfg, "daemon.rate_hz", rate_hz))


def test_ticks_that_overrun_their_period_still_let_a_stop_through(tmp_path: Path) -> None:
    """A tick that takes longer than its period (a loaded machine, a bug that makes every
    tick slower) must not starve the signal handlers: SIGTERM's ``request_stop`` is a
    callback of the event loop, and a loop that never awaited ignored it (an orphaned
    daemon spun for 53 min)."""
    daemon = _daemon(tmp_path, 20.0)
    ticks = [0]

    async def slow_tick(now: float, deadline: float) -> bool:
        ticks[0] += 1
        time.sleep(1.5 * daemon.period)  # blocking: nothing else runs during it
        if ticks[0] >= 40:  # starved: end the test instead of hanging
            daemon._stop.set()
        return True

    daemon._tick = slow_tick  # type: ignore[method-assign]

    async def main() -> None:
        loop = asyncio.get_running_loop()
        loop.call_later(0.2, daemon.request_stop, "SIGTERM")
        await daemon._control_loop()

    asyncio.run(main())
    assert daemon._stop_reason == "SIGTERM"
    assert ticks[0] < 10
    assert daemon.stats.skipped_slots > 0  # it ran late, and dropped the slots it missed


def test_a_tick_that_raises_is_counted_and_the_loop_ticks_on(tmp_path: Path) -> None:
    """A bug in one tick's wiring (any exception) is a counted ``tick_failed`` event and an
    unhealthy tick; the loop goes on to the next one."""
    daemon = _daemon(tmp_path, 50.0)
    ticks = [0]
    health: list[bool] = []

    async def broken_then_fine(now: float, deadline: float) -> bool:
        ticks[0] += 1
        if ticks[0] >= 12:
            daemon._stop.set()
        if ticks[0] <= 5:
            raise KeyError(f"wiring {ticks[0]}")
        return True

    daemon._tick = broken_then_fine  # type: ignore[method-assign]
    report = daemon.link.report_health

    def seen(healthy: bool, now: float) -> None:
        health.append(healthy)
        report(healthy, now)

    daemon.link.report_health = seen  # type: ignore[method-assign]
    asyncio.run(daemon._control_loop())
    assert ticks[0] == 12
    assert daemon.stats.step_errors == 5 and daemon.counters["tick_failed"] == 5
    assert daemon.stats.ticks == 12
    assert health[:5] == [False] * 5 and any(health[5:])  # unhealthy while it failed
