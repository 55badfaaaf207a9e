"""Scenario files: the contract's field names load, bad values name file and key."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from landerd.config import ConfigError
from landerd.sim.scenario import PAPER, builtin_names, load_scenario, resolve_scenarios

CONTRACT = """
name: mine
seed: 7
time_limit: 40.0
drone: {start: [0.0, 0.0, 0.0], yaw: 0.1}
platform:
  deck: {size: [0.6, 0.5], height: 0.25}
  motion: {type: waypoints, start: [1, 1], velocity: [0, 0], center: [0, 0], radius: 1.0,
           speed: 0.5, points: [[0, 0], [2, 0], [2, 2]], turn_std: 0.2}
obstacles: [{position: [1.0, 0.5], radius: 0.2}]
wind: {mean: [0.5, 0.0, 0.0], gust_std: 0.3}
mocap: {rate: 100, latency: 0.01, position_std: 0.001, attitude_std: 0.005,
        dropouts: [{object: platform, start: 2.0, end: 3.0}]}
truth: {mass_scale: 1.03, thrust_scale: 0.97, inertia_scale: 1.0}
"""


def test_a_file_written_to_the_contract_loads(tmp_path: Path) -> None:
    path = tmp_path / "mine.yaml"
    path.write_text(CONTRACT)
    sc = load_scenario(path)
    assert sc.name == "mine" and sc.seed == 7 and sc.time_limit == 40.0
    assert sc.platform.deck.size == (0.6, 0.5)
    assert sc.platform.motion.points == ((0, 0), (2, 0), (2, 2))
    assert sc.obstacles[0].radius == 0.2
    assert sc.mocap.dropouts[0].object == "platform"
    assert sc.truth.thrust_scale == 0.97
    assert resolve_scenarios([str(path)])[0] == sc


@pytest.mark.parametrize(
    ("edit", "key", "fragment"),
    [
        (lambda d: d["platform"]["motion"].update(type="zigzag"), "platform.motion.type", "one of"),
        (lambda d: d["obstacles"][0].update(radius=-1), "obstacles[0].radius", "> 0"),
        (lambda d: d["mocap"]["dropouts"][0].update(end=1.0), "mocap.dropouts[0].end", ">= start"),
        (lambda d: d["drone"].update(start=[0, 0]), "drone.start", "3 elements"),
        (lambda d: d["wind"].update(gusts=1), "wind.gusts", "unknown key"),
        (lambda d: d["platform"]["motion"].update(points=[[0, 0]]), "platform.motion.points", "2"),
        (lambda d: d.update(seed="x"), "seed", "integer"),
    ],
)
def test_bad_values_name_the_file_and_key(tmp_path: Path, edit, key: str, fragment: str) -> None:
    data = yaml.safe_load(CONTRACT)
    edit(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert err.value.key == key
    assert str(path) in str(err.value) and fragment in str(err.value)


def test_builtins_paper_and_all() -> None:
    paper = resolve_scenarios(["paper"])
    assert [s.name for s in paper] == list(PAPER)
    assert [len(s.obstacles) > 0 for s in paper] == [False, True, False, True]
    assert [s.platform.motion.type for s in paper] == ["static", "static", "line", "line"]
    everything = resolve_scenarios(["all"])
    names = [s.name for s in everything]
    assert names == builtin_names() and names[:4] == list(PAPER)
    kinds = {s.platform.motion.type for s in everything}
    assert {"static", "line", "circle", "random"} <= kinds
    assert any(s.wind.gust_std > 0 for s in everything)
    assert any(len(s.obstacles) >= 3 for s in everything)
    assert resolve_scenarios(["paper", "static"]) == paper  # no repeats
    with pytest.raises(ConfigError):
        resolve_scenarios(["no_such_scenario"])
