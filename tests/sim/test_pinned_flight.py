"""The world and the stand-in compute today exactly what they computed before the speed work."""

from __future__ import annotations

import json

from tests.sim.pinned_flight import RECORDING, fly


def test_the_scripted_flight_is_flown_again_to_the_last_bit() -> None:
    recorded = json.loads(RECORDING.read_text())["rows"]
    flown = fly()["rows"]
    assert len(flown) == len(recorded)
    # the flight really flew: climbed, weaved, came near the pole and landed in LAND
    assert max(r["truth"][2] for r in recorded) > 1.0
    assert recorded[-1]["mode"] == "LAND"
    for got, want in zip(flown, recorded, strict=True):
        assert got == want, f"t = {want['t']}: the physics changed"
