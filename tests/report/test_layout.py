"""The shipped Foxglove layout against the topics and frames landerd publishes."""

from __future__ import annotations

import copy

from landerd.io import flight_topics as ft
from landerd.report.layout import (
    check_layout,
    load_layout,
    panel_frames,
    panel_topics,
    topic_of_path,
)

FRAMES = {ft.WORLD_FRAME, ft.DRONE_FRAME}


def test_message_paths_name_their_topic() -> None:
    assert topic_of_path("/landerd/step.estimate[0]") == "/landerd/step"
    assert topic_of_path("/landerd/step.setpoint.body_rates[2]") == "/landerd/step"
    assert topic_of_path("/log") == "/log"
    assert topic_of_path('"/a.b".x') == "/a.b"
    assert topic_of_path('/tf{child_frame_id=="drone"}') == "/tf"


def test_the_shipped_layout_reads_only_the_recorders_fixed_topics_and_frames() -> None:
    layout = load_layout()
    read = set().union(*panel_topics(layout).values())
    assert read == set(ft.TOPICS)  # every fixed topic is shown, nothing else is needed
    assert panel_frames(layout) == {"3D!landerd": FRAMES}
    assert check_layout(layout, set(ft.TOPICS), FRAMES) == []


def test_a_misnamed_topic_or_frame_is_named() -> None:
    layout = copy.deepcopy(load_layout())
    layout["configById"]["Plot!solver"]["paths"][0]["value"] = "/landerd/stepp.solution.solve_time"
    layout["configById"]["3D!landerd"]["followTf"] = "base_link"
    assert check_layout(layout, set(ft.TOPICS), FRAMES) == [
        "Plot!solver: topic /landerd/stepp is not published",
        "3D!landerd: frame 'base_link' is not published",
    ]
