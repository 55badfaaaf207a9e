"""The world and the stand-in compute today what they computed before the speed work.

The world is held to the last bit. The stand-in's attitude loop now multiplies its 3x3
rotations on Python floats where numpy's BLAS used fused multiply-adds, so its numbers may
differ in the last bits: every number of the flights is held to 1e-9 (absolute; m, m/s, rad),
and the platform paths, which only the world computes, exactly.
"""

from __future__ import annotations

import json
import math
from typing import Any

from tests.sim.pinned_flight import RECORDING, fly

TOLERANCE = 1e-9


def _deviation(got: Any, want: Any, where: str) -> float:
    """The largest |got - want| over every number; anything else must be equal."""
    if isinstance(want, float) and isinstance(got, float):
        assert math.isfinite(got), where
        return abs(got - want)
    if isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), where
        return max((_deviation(g, w, where) for g, w in zip(got, want, strict=True)), default=0.0)
    if isinstance(want, dict):
        assert isinstance(got, dict) and got.keys() == want.keys(), where
        return max((_deviation(got[k], want[k], f"{where}.{k}") for k in want), default=0.0)
    assert got == want, f"{where}: {got!r} != {want!r}"
    return 0.0


def test_the_scripted_flights_are_flown_again_to_1e9() -> None:
    recorded = json.loads(RECORDING.read_text())
    flown = fly()
    # the flights really flew: climbed, weaved near the pole, hovered over the passing deck
    weave, deck = recorded["rows"], recorded["deck"]
    assert max(r["truth"][2] for r in weave) > 1.0 and weave[-1]["mode"] == "LAND"
    assert min(r["min_clearance"] for r in weave) < 0.7
    over = [r for r in deck if abs(r["truth"][0] - r["platform"][0]) < 0.3 and r["truth"][2] > 0.5]
    assert len(over) >= 10
    for part in ("rows", "deck"):
        assert len(flown[part]) == len(recorded[part])
        for got, want in zip(flown[part], recorded[part], strict=True):
            assert _deviation(got, want, f"{part} t={want['t']}") <= TOLERANCE, (
                f"{part}, t = {want['t']}: the physics changed"
            )
    assert flown["paths"] == recorded["paths"]
