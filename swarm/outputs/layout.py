"""The Foxglove layout for a run's recording (``deploy/foxglove-layout.json``).

Built with the SDK's layout types (``foxglove.layouts``), for a scenario's
UAVs: the 3D panel with the scene (``/scene``, ``/scene/trails``,
``/scene/areas``) and each UAV's map grid (``/maps/<uav>``, a black-to-white
gradient over its byte field, 0..255: the mission figure's gray; the exact
float grids hidden); beside it, Plot of the radio bytes each UAV sent per
step, State Transitions of the UAVs' modes, and Log of the events. The file
shipped is the default scenario's (``tests/test_recording.py`` checks it
is what this module makes); ``python -m swarm.outputs.layout [SCENARIO]``
prints another's.
"""

from __future__ import annotations

import json
import sys

import foxglove.layouts as fl

from swarm.config import loader as scn
from swarm.config.ids import natural_sorted
from swarm.outputs import recording as names


def _by_id(topic_field: str, uid: str, leaf: str) -> str:
    return f'{topic_field}[:]{{id=="{uid}"}}.{leaf}'


def _three_d(ids: list[str]) -> fl.ThreeDeePanel:
    topics: dict[str, fl.BaseRendererTopicSettings] = {
        names.TOPIC_AREAS: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
        names.TOPIC_SCENE: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
        names.TOPIC_TRAILS: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
    }
    for uid in ids:
        topics[names.map_topic(uid)] = fl.BaseRendererGridTopicSettings(
            visible=True, color_mode="gradient", color_field="q255", gradient=("#000000ff", "#ffffffff"),
            min_value=0.0, max_value=255.0, draw_behind=True)
        topics[names.exact_topic(uid)] = fl.BaseRendererGridTopicSettings(visible=False)
    config = fl.ThreeDeeConfig(follow_tf=names.FRAME_ID, topics=topics)
    return fl.ThreeDeePanel(title="scene and maps", config=config)


def layout(uav_ids: list[str]) -> fl.Layout:
    ids = natural_sorted(uav_ids)
    plot = fl.PlotPanel(title="radio bytes sent per step", config=fl.PlotConfig(paths=[
        fl.PlotSeries(value=_by_id(f"{names.TOPIC_STATE}.uavs", u, "radio_bytes"), label=u) for u in ids]))
    modes = fl.StateTransitionsPanel(title="modes", config=fl.StateTransitionsConfig(paths=[
        fl.StateTransitionsSeries(value=_by_id(f"{names.TOPIC_STATE}.uavs", u, "mode"), label=u) for u in ids]))
    events = fl.LogPanel(title="events", config=fl.LogConfig(topic_to_render=names.TOPIC_EVENTS))
    side = fl.SplitContainer(direction="column", items=[fl.SplitItem(content=p) for p in (plot, modes, events)])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=2, content=_three_d(ids)), fl.SplitItem(proportion=1, content=side)]))


def layout_text(uav_ids: list[str]) -> str:
    """The layout as the shipped file has it: indented JSON, a newline at the end."""
    return json.dumps(json.loads(layout(uav_ids).to_json()), indent=2) + "\n"


if __name__ == "__main__":
    sc = scn.load(sys.argv[1] if len(sys.argv) > 1 else None)
    sys.stdout.write(layout_text([u.id for u in sc.uavs]))
