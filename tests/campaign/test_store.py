"""OUT/runs.jsonl: written at once, resumed, torn lines cut, another campaign refused."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from landerd.campaign.spec import campaign_from_dict
from landerd.campaign.store import RunStore, StoreError


def _campaign(seed: int = 1):
    return campaign_from_dict({"name": "t", "seed": seed, "scenarios": ["static"]})


def test_runs_are_on_disk_as_soon_as_appended_and_a_reopen_resumes(tmp_path: Path) -> None:
    store = RunStore(tmp_path, _campaign())
    store.append({"run": 0, "outcome": "landed"})
    store.append({"run": 2, "outcome": "missed"})
    lines = (tmp_path / "runs.jsonl").read_text().splitlines()  # before any close
    assert [json.loads(line)["run"] for line in lines] == [0, 2]
    again = RunStore(tmp_path, _campaign())
    assert again.done() == {0, 2}
    assert [r["run"] for r in again.first(2)] == [0]


def test_a_line_torn_by_a_kill_is_cut_off(tmp_path: Path) -> None:
    RunStore(tmp_path, _campaign()).append({"run": 0, "outcome": "landed"})
    with (tmp_path / "runs.jsonl").open("a") as f:
        f.write('{"run": 1, "outc')  # killed mid-write
    store = RunStore(tmp_path, _campaign())
    assert store.done() == {0}
    store.append({"run": 1, "outcome": "landed"})
    runs = [json.loads(line)["run"] for line in (tmp_path / "runs.jsonl").read_text().splitlines()]
    assert runs == [0, 1]


def test_another_campaign_in_the_same_out_is_refused(tmp_path: Path) -> None:
    RunStore(tmp_path, _campaign(seed=1)).append({"run": 0, "outcome": "landed"})
    with pytest.raises(StoreError, match="another campaign"):
        RunStore(tmp_path, _campaign(seed=2))
