"""A run's recording, ``mission.mcap``: what it holds and what it is called.

One place for the recording's names, shared by the writer
(:mod:`swarm.outputs.mcap_writer`) and the reader (:mod:`swarm.outputs.replay`).
The drivers hand the writer one :class:`~swarm.protocol.frame.Frame` per
step, built from the world's truth and the agents' reports
(``swarm.drivers.recording``). Every
message is stamped with mission time (step * dt_s, in nanoseconds), and the
file has no wall-clock field, so a scenario gives the same bytes in either
runner in lockstep.

Topics (Foxglove schemas, protobuf, unless said JSON):

- ``/scene/areas`` (SceneUpdate, once at t = 0): the map's edge, the flying
  zone, the search areas, an outline where each UAV's map lies;
- ``/scene`` (SceneUpdate, every step): each UAV's pose (an arrow at its
  altitude), label (id and mode) and camera footprint, the true targets,
  each UAV's confirmed tracks with their 3-sigma discs (the tracks carry
  one sigma_m: the ellipse is a circle);
- ``/scene/trails`` (SceneUpdate, every 5th step): each UAV's trail, a
  point every 5 steps over the last 600;
- ``/state`` (JSON, every step): the same facts as numbers, for the Plot,
  State Transitions and Raw Messages panels, and for ``swarm replay``, with
  the radio bytes each UAV sent at the step (``radio_bytes``) and in all so
  far (``radio_bytes_total``); the UAVs are a list of objects with an
  ``id``, so that a panel's message path picks one, as
  ``/state.uavs[:]{id=="uav-1"}.mode``;
- ``/events`` (Log, when something happens): mode changes, the first
  detection of each target, a UAV starting to see a target;
- ``/radio/links`` (JSON, once at the end): netem's counters per directed
  link, as in the summary's ``comm`` (the agents over Zenoh hold their
  links' counters until the end, so per link there is no per-step figure
  that both runners share);
- ``/maps/<uav>`` (Grid, one byte a cell, round(255 q), ``full`` only): each
  UAV's probability map on metric steps (``metrics.every_steps``), for the
  3D panel;
- ``/maps/<uav>/exact`` (Grid, one float64 a cell, ``full`` only): the same
  maps losslessly. One byte a cell cannot give back the timeline's CRC of
  the float map, and the quantised map's digest would check the byte
  grid only; the float grid is what makes the recording a faithful record
  of the maps (``swarm replay`` reads it, the test checks every CRC).
  Most cells are exactly 0.5, and zstd packs both grids of the default
  mission into a quarter of a megabyte.

The resolved scenario is attached (``scenario.toml``), so a recording is
read back without its run folder.

Levels (``--record``): ``none``, no file; ``light``, all but the maps;
``full``, with them (the default: see :data:`DEFAULT_RECORD`).
"""

from __future__ import annotations

from typing import Literal, get_args

RecordLevel = Literal["none", "light", "full"]
RECORD_LEVELS: tuple[RecordLevel, ...] = get_args(RecordLevel)
# full: the maps are what the run is about, and they add little: 0.26 MB to
# the default mission's 0.73 MB, 1-2 % of the lockstep's wall time
# (README, Recordings); sweeps write none.
DEFAULT_RECORD: RecordLevel = "full"
RECORDING = "mission.mcap"
SCENARIO_ATTACHMENT = "scenario.toml"  # the resolved scenario, attached: a recording reads back alone
FRAME_ID = "map"  # the mission area's frame: x east, y north, z up, metres, origin at its lower-left corner

TOPIC_AREAS = "/scene/areas"
TOPIC_SCENE = "/scene"
TOPIC_TRAILS = "/scene/trails"
TOPIC_STATE = "/state"
TOPIC_EVENTS = "/events"
TOPIC_LINKS = "/radio/links"
MAP_PREFIX = "/maps/"
EXACT_SUFFIX = "/exact"


def map_topic(uav: str) -> str:
    return f"{MAP_PREFIX}{uav}"


def exact_topic(uav: str) -> str:
    return f"{MAP_PREFIX}{uav}{EXACT_SUFFIX}"


def nanoseconds(t_s: float) -> int:
    """Mission time in integer nanoseconds (a message's log time)."""
    return int(round(t_s * 1e9))
