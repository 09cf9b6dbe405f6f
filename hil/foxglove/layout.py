"""The Foxglove layout of a dive: the 3D scene, the Map, the Log panel and the plots.

One layout serves live and review (the topics are the same) and every task kind: the depth target,
the course reference and the margins are kind-free topics (``/course/reference``,
``/envelope/margins``). The layout shipped in ``hil/data/layouts/dive.json`` is
:func:`dive_layout` with every panel; ``hil review --foxglove-layout`` drops the panels a log has no
data for. Built with the SDK's layout types (``foxglove.layouts``), imported only when used.
"""

from __future__ import annotations

import json
import struct
from importlib import resources
from pathlib import Path
from typing import Any

from hil.logs.scene_schemas import (
    COURSE_REFERENCE,
    ENVELOPE_MARGINS,
    LOCATION,
    ROOT_FRAME_ID,
    SCENE,
    VEHICLE_FRAME_ID,
)
from hil.logs.schemas import COMMAND_APPLIED, COMMAND_REQUESTED, EVENTS, POSE, TELEMETRY_FILTERED, TELEMETRY_RAW

SHIPPED_LAYOUT = "layouts/dive.json"
"""The shipped layout, under the ``hil/data`` package."""

PLOTS: tuple[tuple[str, tuple[tuple[str, str], ...]], ...] = (
    ("Depth vs target (m, down)", ((f"{TELEMETRY_FILTERED.name}.z", "depth (filter)"),
                                   (f"{TELEMETRY_RAW.name}.depth_m", "depth (sensor)"),
                                   (f"{COURSE_REFERENCE.name}.z", "target depth"))),
    ("Attitude (rad)", ((f"{TELEMETRY_FILTERED.name}.phi", "roll"), (f"{TELEMETRY_FILTERED.name}.theta", "pitch"),
                        (f"{TELEMETRY_FILTERED.name}.psi", "yaw"))),
    ("Propeller (rpm): requested vs applied", ((f"{COMMAND_REQUESTED.name}.propeller_rpm", "requested"),
                                               (f"{COMMAND_APPLIED.name}.propeller_rpm", "applied"))),
    ("Fins (rad): requested vs applied", ((f"{COMMAND_REQUESTED.name}.rudder_rad", "rudder requested"),
                                          (f"{COMMAND_APPLIED.name}.rudder_rad", "rudder applied"),
                                          (f"{COMMAND_REQUESTED.name}.elevator_rad", "elevator requested"),
                                          (f"{COMMAND_APPLIED.name}.elevator_rad", "elevator applied"))),
    ("Envelope margins (m)", ((f"{ENVELOPE_MARGINS.name}.soft_depth_m", "soft depth"),
                              (f"{ENVELOPE_MARGINS.name}.hard_depth_m", "hard depth"),
                              (f"{ENVELOPE_MARGINS.name}.geofence_m", "geofence"))),
    ("Envelope margins (rad)", ((f"{ENVELOPE_MARGINS.name}.pitch_rad", "pitch"),
                                (f"{ENVELOPE_MARGINS.name}.roll_rad", "roll"),
                                (f"{ENVELOPE_MARGINS.name}.heading_rad", "heading change"))),
)
"""Each plot: its title and its series (message path, label)."""


def dive_layout(topics: set[str] | None = None) -> dict[str, Any]:
    """The layout as a JSON-able dict; ``topics``: only the panels and series of these topics
    (None: all)."""
    import foxglove.layouts as fl

    def has(name: str) -> bool:
        return topics is None or name in topics

    three_d = fl.ThreeDeePanel(title="Dive", config=fl.ThreeDeeConfig(
        follow_tf=VEHICLE_FRAME_ID, fixed_frame=ROOT_FRAME_ID, follow_mode="follow-position",
        camera_state=fl.ThreeDeeCameraState(distance=40.0, perspective=True, phi=60.0, theta_offset=45.0),
        topics={SCENE.name: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                POSE.name: fl.BaseRendererPoseTopicSettings(visible=True, type="arrow")},
        layers={"grid": fl.BaseRendererGridLayerSettings(frame_id=ROOT_FRAME_ID, size=200.0, divisions=20.0)},
    ))  # fmt: skip
    plots = []
    for title, series in PLOTS:
        kept = [fl.PlotSeries(value=path, label=label) for path, label in series if has(path.split(".")[0])]
        if kept:
            plots.append(fl.SplitItem(content=fl.PlotPanel(title=title, config=fl.PlotConfig(
                paths=kept, show_legend=True, is_synced=True))))  # fmt: skip
    left = [fl.SplitItem(proportion=3, content=three_d)]
    if has(LOCATION.name):
        left.append(fl.SplitItem(proportion=2, content=fl.MapPanel(title="Where", config=fl.MapConfig(
            follow_topic=LOCATION.name, zoom_level=18.0))))  # fmt: skip
    left.append(fl.SplitItem(proportion=2, content=fl.LogPanel(title="Events", config=fl.LogConfig(
        topic_to_render=EVENTS.name, show_name=True, show_level=True))))  # fmt: skip
    layout = fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=fl.SplitContainer(direction="column", items=left)),
        fl.SplitItem(proportion=2, content=fl.SplitContainer(direction="column", items=plots)),
    ]))  # fmt: skip
    return json.loads(layout.to_json())


def shipped_layout() -> dict[str, Any]:
    """The layout file shipped with the package."""
    return json.loads((resources.files("hil") / "data" / SHIPPED_LAYOUT).read_text(encoding="utf-8"))


def layout_topics(layout: Any) -> set[str]:
    """Every topic a layout refers to (message paths, followed topics)."""
    found: set[str] = set()

    def walk(node: Any) -> None:
        if isinstance(node, dict):
            for key, value in node.items():
                if key in ("value", "followTopic", "topicToRender") and isinstance(value, str):
                    found.add(value.split(".")[0])
                if key == "topics" and isinstance(value, dict):
                    found.update(value)
                walk(value)
        elif isinstance(node, list):
            for item in node:
                walk(item)

    walk(layout)
    return found


def topics_with_messages(log_path: Path) -> set[str] | None:
    """The topics of an MCAP log that hold at least one message (None: the log has no summary,
    e.g. its writer was killed, so all panels are kept)."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    try:
        with log_path.open("rb") as f:
            summary = make_reader(f).get_summary()
    except (McapError, EOFError, ValueError, struct.error):
        return None  # a cut log has no footer to find the summary from
    if summary is None or summary.statistics is None:
        return None
    counts = summary.statistics.channel_message_counts
    return {ch.topic for cid, ch in summary.channels.items() if counts.get(cid, 0) > 0}


def write_layout(path: Path, topics: set[str] | None = None) -> Path:
    """Write :func:`dive_layout` for ``topics`` to ``path`` (folders made); returns the path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(dive_layout(topics), indent=2) + "\n", encoding="utf-8")
    return path


__all__ = ["PLOTS", "dive_layout", "layout_topics", "shipped_layout", "topics_with_messages", "write_layout"]
