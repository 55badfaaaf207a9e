"""What a Foxglove layout reads: each panel's topics and the frames its 3D panels need, and a
check of both against what a flight file or the live view carries."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

LAYOUT = Path(__file__).with_name("foxglove_layout.json")


def load_layout(path: str | Path = LAYOUT) -> dict[str, Any]:
    return json.loads(Path(path).read_text())


def topic_of_path(path: str) -> str:
    """The topic of a Foxglove message path: ``/landerd/step.estimate[0]`` -> ``/landerd/step``
    (a topic with a dot in it is quoted: ``"/a.b".x`` -> ``/a.b``)."""
    if path.startswith('"'):
        return path[1:].split('"', 1)[0]
    end = len(path)
    for mark in ".[{":
        i = path.find(mark, 1)
        if i != -1:
            end = min(end, i)
    return path[:end]


def panel_topics(layout: dict[str, Any]) -> dict[str, set[str]]:
    """Panel id -> the topics it reads (3D topic settings, plot and state paths, log and raw
    message topics)."""
    out: dict[str, set[str]] = {}
    for panel, cfg in layout.get("configById", {}).items():
        topics: set[str] = set(cfg.get("topics", {}))
        topics |= {topic_of_path(p["value"]) for p in cfg.get("paths", []) if p.get("value")}
        for key in ("topicToRender", "topicPath"):
            if cfg.get(key):
                topics.add(topic_of_path(cfg[key]))
        if topics:
            out[panel] = topics
    return out


def panel_frames(layout: dict[str, Any]) -> dict[str, set[str]]:
    """3D panel id -> the coordinate frames it refers to (followed, listed, layers')."""
    out: dict[str, set[str]] = {}
    for panel, cfg in layout.get("configById", {}).items():
        if not panel.startswith("3D!"):
            continue
        frames = {k.removeprefix("frame:") for k in cfg.get("transforms", {})}
        if cfg.get("followTf"):
            frames.add(cfg["followTf"])
        frames |= {
            layer["frameId"] for layer in cfg.get("layers", {}).values() if "frameId" in layer
        }
        out[panel] = frames
    return out


def check_layout(layout: dict[str, Any], topics: set[str], frames: set[str]) -> list[str]:
    """Problems (empty: none) of a layout against the topics and frames that are published."""
    problems = [
        f"{panel}: topic {topic} is not published"
        for panel, wanted in sorted(panel_topics(layout).items())
        for topic in sorted(wanted - topics)
    ]
    problems += [
        f"{panel}: frame {frame!r} is not published"
        for panel, wanted in sorted(panel_frames(layout).items())
        for frame in sorted(wanted - frames)
    ]
    return problems
