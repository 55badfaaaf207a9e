"""Where the runs fly: Dask, on a LocalCluster of this machine's cores or an existing cluster.

``local``: a :class:`distributed.LocalCluster` of ``workers`` processes (default: every core),
one thread each (a landing is pure Python and NumPy: threads would share one GIL), bound to
127.0.0.1 (its HTTP server too). ``dask``: a :class:`distributed.Client` to the scheduler at
``ADDRESS``; its workers need landerd importable. The campaign is scattered to every worker
once; each run is one task, its record handed to ``on_record`` as it finishes (in completion
order, which does not change any run's result: :mod:`.draw`).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterable
from contextlib import ExitStack
from dataclasses import dataclass
from typing import Any

from landerd.campaign.fly import fly_run
from landerd.campaign.spec import Campaign


@dataclass(frozen=True)
class EngineInfo:
    engine: str  # "local" | "dask"
    workers: int  # worker threads the runs were spread over


def run_campaign(
    campaign: Campaign,
    indices: Iterable[int],
    on_record: Callable[[dict[str, Any]], None],
    engine: str = "local",
    scheduler: str | None = None,
    workers: int | None = None,
    on_start: Callable[[EngineInfo], None] | None = None,
) -> EngineInfo:
    """Fly ``indices``; returns how they were flown. Ctrl-C cancels what has not finished."""
    from distributed import Client, LocalCluster, as_completed

    todo = list(indices)
    with ExitStack() as stack:
        if engine == "local":
            n = workers or os.cpu_count() or 1
            cluster = stack.enter_context(
                LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address="127.0.0.1:0",  # its HTTP server: loopback only
                    silence_logs=logging.ERROR,
                )
            )
            client = stack.enter_context(Client(cluster))
        elif engine == "dask":
            if not scheduler:
                raise ValueError("--engine dask needs --scheduler ADDRESS")
            client = stack.enter_context(Client(scheduler, timeout="30s"))
            client.wait_for_workers(1, timeout=60)
        else:
            raise ValueError(f"unknown engine {engine!r} (local, dask)")
        threads = sum(client.nthreads().values())
        info = EngineInfo(engine, threads)
        if on_start is not None:
            on_start(info)
        if not todo:
            return info
        shared = client.scatter(campaign, broadcast=True)
        futures = [
            client.submit(fly_run, shared, i, key=f"run-{campaign.fingerprint()}-{i}", pure=False)
            for i in todo
        ]
        try:
            for future in as_completed(futures):
                on_record(future.result())
                future.release()
        except BaseException:
            client.cancel(futures)
            raise
    return info
