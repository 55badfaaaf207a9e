"""The packaged Foxglove layout names only panels it configures and fields the recorder writes."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from landerd.io import flight_topics as ft
from landerd.io.mcap_files import iter_topic
from landerd.report.layout import LAYOUT as FOXGLOVE_LAYOUT
from tests.report.test_summary import _record

RECORDED_TOPICS = {
    ft.TOPIC_TF,
    ft.TOPIC_HORIZON,
    ft.TOPIC_PLATFORM_PREDICTION,
    ft.TOPIC_SCENE,
    ft.TOPIC_LOG,
    ft.TOPIC_STEP,
}


def _panels(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _panels(node["first"]) + _panels(node["second"])


def _resolve(record: Any, path: str) -> Any:
    """Follow a Foxglove message path tail such as ``.solution.x_pred[3]`` into a dict."""
    for name, index in re.findall(r"\.(\w+)|\[(\d+)\]", path):
        record = record[name] if name else record[int(index)]
    return record


def test_layout_panels_and_paths(tmp_path: Path):
    layout = json.loads(FOXGLOVE_LAYOUT.read_text())
    config = layout["configById"]
    used = _panels(layout["layout"])
    for tab in config["Tab!plots"]["tabs"]:
        used += _panels(tab["layout"])
    assert set(used) | {"Tab!plots"} == set(config)  # every panel placed, every placed configured
    three_d = config["3D!landerd"]
    assert set(three_d["topics"]) <= RECORDED_TOPICS
    assert {"/horizon", "/scene", "/tf"} <= set(three_d["topics"])
    assert config["RosOut!log"]["topicToRender"] == ft.TOPIC_LOG

    path = tmp_path / "made.mcap"
    _record(path)
    step = next(s for s in iter_topic(path, ft.TOPIC_STEP) if s["solution"] is not None)
    paths = [p["value"] for c in config.values() for p in c.get("paths", [])]
    assert len(paths) > 10
    for value in paths:
        topic, _, tail = value.partition(".")
        assert topic == ft.TOPIC_STEP, value
        assert isinstance(_resolve(step, "." + tail), (int, float, str)), value
