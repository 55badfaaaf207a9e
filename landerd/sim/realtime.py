"""The simulated world on the wall clock: world + ArduCopter stand-in + VICON emitter in a thread.

``landerd sim`` (:mod:`landerd.sim.flight`) and the fault bench (:mod:`landerd.faults.harness`)
fly the real daemon process against it over loopback sockets.
"""

from __future__ import annotations

import dataclasses
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np


def sigterm_flag() -> Callable[[], bool]:
    """From now on a SIGTERM ends a serving loop: poll the returned function for whether one came."""
    came = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_a: came.set())
    return came.is_set


class SimWorld:
    """World + ArduCopter stand-in + VICON emitter on the wall clock, in a thread."""

    def __init__(
        self,
        scenario: dict[str, Any],
        signing_key: bytes | None = None,
    ) -> None:
        from landerd.sim.autopilot import ArduCopterStandIn
        from landerd.sim.autopilot_params import SITL_PARAMS, load_parm_file
        from landerd.sim.mavlink_server import VehicleServer
        from landerd.sim.scenario import scenario_from_dict
        from landerd.sim.world import World

        self.world = World(scenario_from_dict(scenario))
        self.vehicle = ArduCopterStandIn(self.world, load_parm_file(SITL_PARAMS))
        # link 1: the companion (via the relay); link 2: another telemetry port (a GCS, or a
        # third party) that the signing row sends to
        self.server = VehicleServer(
            self.vehicle, ["udpin:127.0.0.1:0", "udpin:127.0.0.1:0"], signing_key=signing_key
        )
        self.companion_port, self.other_port = self.server.udp_ports
        self.emitter: Any = None
        self._todo: list[Callable[[], None]] = []
        self._lock = threading.Lock()
        self.samples: list[
            tuple[float, float, np.ndarray, str, bool]
        ] = []  # wall, t, x, mode, armed
        self._stop = False
        self.server.on_step.append(self._on_step)
        self._thread = threading.Thread(target=self._run, name="sim-world", daemon=True)
        self.error: BaseException | None = None
        self.error_text = ""

    def start(self) -> SimWorld:
        self._thread.start()
        return self

    def _run(self) -> None:
        try:
            self.server.run_realtime(stop=lambda: self._stop)
        except BaseException as exc:  # surfaced by the rows through .error
            import traceback

            self.error = exc
            self.error_text = "".join(traceback.format_exception(exc))

    def close(self) -> None:
        self._stop = True
        self._thread.join(5)
        self.server.close()
        if self.emitter is not None:
            self.emitter.close()

    def emit_vicon_to(self, port: int) -> None:
        from landerd.sim.vicon_emitter import ViconEmitter

        self.emitter = ViconEmitter(self.world, ("127.0.0.1", port))
        self.server.on_step.append(self.emitter.poll)

    def call(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` in the world's thread between two steps (exact world time)."""
        with self._lock:
            self._todo.append(fn)

    def _on_step(self) -> None:
        with self._lock:
            todo, self._todo = self._todo, []
        for fn in todo:
            fn()
        v = self.vehicle
        if not self.samples or time.monotonic() - self.samples[-1][0] >= 0.02:
            self.samples.append((time.monotonic(), self.world.t, self.world.truth, v.mode, v.armed))

    def dropout(self, obj: str, duration: float) -> None:
        """The world's mocap loses ``obj`` from now for ``duration`` s (inf: for good)."""
        from landerd.sim.scenario import Dropout

        def add() -> None:
            sc = self.world.scenario
            t = self.world.t
            drop = Dropout(object=obj, start=t, end=t + duration)
            mocap = dataclasses.replace(sc.mocap, dropouts=(*sc.mocap.dropouts, drop))
            self.world.scenario = dataclasses.replace(sc, mocap=mocap)

        self.call(add)

    def since(self, wall: float) -> list[tuple[float, float, np.ndarray, str, bool]]:
        return [s for s in list(self.samples) if s[0] >= wall]

    @property
    def z(self) -> float:
        return float(self.world.truth[2])
