"""The world and the stand-in compute today exactly what they computed before the speed work."""

from __future__ import annotations

import json

from tests.sim.pinned_flight import RECORDING, fly


def test_the_scripted_flights_are_flown_again_to_the_last_bit() -> None:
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
            assert got == want, f"{part}, t = {want['t']}: the physics changed"
    assert flown["paths"] == recorded["paths"]
