"""Reads ``mission.mcap`` back (the ``mcap`` package, Foxglove's protobuf
schemas decoded from the file itself by ``mcap-protobuf-support``).

:func:`read_recording` gives a :class:`Replay`: the attached scenario, each
step's state (the ``/state`` JSON: poses, gimbals, modes, tracks,
detections, targets, radio bytes; its list of UAVs made a dict by id), the
events, the per-link counters and, from a ``full`` recording, each UAV's map on every metric step: the
exact float64 grid (``/maps/<uav>/exact``), or the byte grid / 255 where
only that is there. :func:`step_text` prints a step; :func:`timeline_rows`
gives the rows the mission figure draws (``swarm.outputs.figures``).
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from swarm.config import loader as scn
from swarm.config.ids import natural_sorted
from swarm.config.types import Scenario
from swarm.core.camera import CameraPose, footprint_polygon
from swarm.outputs import recording as names


class RecordingError(ValueError):
    """The recording is missing or cannot be read."""


@dataclass
class Replay:
    scenario: Scenario
    states: list[dict[str, Any]]  # the /state messages, in step order
    events: list[tuple[int, str]]  # (step, text)
    links: dict[str, Any] | None
    maps: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)  # step -> uav -> q
    exact: bool = False  # the maps are the exact float64 ones

    @property
    def steps(self) -> list[int]:
        return [s["step"] for s in self.states]

    def state(self, step: int) -> dict[str, Any]:
        """The state of ``step`` (negative: from the end, -1 the last)."""
        if step < 0:
            step = self.states[step]["step"] if -step <= len(self.states) else -1
        for s in self.states:
            if s["step"] == step:
                return s
        raise RecordingError(f"no step {step} in the recording (steps {self.steps[0]}..{self.steps[-1]})")

    def maps_at(self, step: int) -> tuple[int | None, dict[str, np.ndarray]]:
        """The latest maps recorded at or before ``step``, and their step."""
        done = [k for k in self.maps if k <= step]
        return (max(done), self.maps[max(done)]) if done else (None, {})


def recording_path(where: Path) -> Path:
    """A run folder's recording, or the file itself."""
    return where / names.RECORDING if where.is_dir() else where


def read_recording(where: Path, with_maps: bool = True) -> Replay:
    path = recording_path(where)
    if not path.is_file():
        raise RecordingError(f"no recording at {path} (was the run made with --record none?)")
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        sc = _scenario(reader)
        out = Replay(sc, [], [], None)
        step_of: dict[int, int] = {}
        for _schema, channel, message in reader.iter_messages(topics=[names.TOPIC_STATE, names.TOPIC_LINKS]):
            body = json.loads(message.data)
            if "uavs" in body and isinstance(body["uavs"], list):  # by id, as Foxglove's paths filter them
                body["uavs"] = {u.pop("id"): u for u in body["uavs"]}
            if channel.topic == names.TOPIC_STATE:
                out.states.append(body)
                step_of[message.log_time] = body["step"]
            else:
                out.links = body
        for _s, _c, message, log in reader.iter_decoded_messages(topics=[names.TOPIC_EVENTS]):
            out.events.append((step_of.get(message.log_time, -1), log.message))
        if with_maps:
            _read_maps(reader, out, step_of)
    if not out.states:
        raise RecordingError(f"{path}: no steps recorded")
    return out


def _scenario(reader: Any) -> Scenario:
    for att in reader.iter_attachments():
        if att.name == names.SCENARIO_ATTACHMENT:
            return scn.from_dict(tomllib.loads(att.data.decode()))
    raise RecordingError("the recording has no scenario attached")


def _read_maps(reader: Any, out: Replay, step_of: dict[int, int]) -> None:
    summary = reader.get_summary()
    topics = [c.topic for c in summary.channels.values() if c.topic.startswith(names.MAP_PREFIX)] if summary else []
    exact = [t for t in topics if t.endswith(names.EXACT_SUFFIX)]
    out.exact = bool(exact)
    for _s, channel, message, grid in reader.iter_decoded_messages(topics=exact or topics):
        uid = channel.topic[len(names.MAP_PREFIX):].removesuffix(names.EXACT_SUFFIX)
        out.maps.setdefault(step_of.get(message.log_time, -1), {})[uid] = grid_array(grid)


def grid_array(grid: Any) -> np.ndarray:
    """A decoded foxglove.Grid of one field (float64 q, or uint8 round(255 q)) as q, shape (rows, columns)."""
    if grid.cell_stride == 8:
        return np.frombuffer(grid.data, dtype="<f8").reshape(-1, grid.column_count).copy()
    return np.frombuffer(grid.data, dtype=np.uint8).reshape(-1, grid.column_count) / 255.0


def step_text(rep: Replay, step: int) -> str:
    """A step in words: the time, each UAV's pose, mode and tracks, the targets, the step's events."""
    st = rep.state(step)
    k = st["step"]
    lines = [f"{rep.scenario.name}: step {k}, t = {st['t_s']:.1f} s"]
    for uid in natural_sorted(st["uavs"]):
        u = st["uavs"][uid]
        tracks = ", ".join(f"{t[0]} at ({t[1]:.0f}, {t[2]:.0f}) sigma {t[3]:.1f} m" for t in u["tracks"]) or "none"
        lines.append(f"  {uid}: ({u['x_m']:.1f}, {u['y_m']:.1f}) m heading {math.degrees(u['heading_rad']):.0f} deg, "
                     f"{u['mode']}; tracks: {tracks}")
    targets = ", ".join(f"({x:.0f}, {y:.0f})" for x, y in st["targets"]) or "none"
    lines.append(f"  targets: {targets}")
    lines += [f"  event: {text}" for s, text in rep.events if s == k]
    return "\n".join(lines)


def timeline_rows(rep: Replay, up_to_step: int) -> list[dict[str, Any]]:
    """The timeline rows (as ``timeline.jsonl`` has them) of the recorded steps up to ``up_to_step``."""
    rows = []
    for st in rep.states:
        if st["step"] > up_to_step:
            break
        rows.append({
            "step": st["step"], "t_s": st["t_s"], "targets": st["targets"],
            "uavs": {u: [v["x_m"], v["y_m"], v["heading_rad"]] for u, v in st["uavs"].items()},
            "agents": {u: {"mode": v["mode"], "tracks": v["tracks"]} for u, v in st["uavs"].items()},
        })
    return rows


def footprints(sc: Scenario, st: dict[str, Any]) -> dict[str, np.ndarray]:
    """Each UAV's camera footprint at a recorded step (from its pose and gimbal)."""
    specs = {u.id: u for u in sc.uavs}
    out = {}
    for uid, u in st["uavs"].items():
        if uid in specs:
            spec = specs[uid]
            pose = CameraPose(u["x_m"], u["y_m"], spec.altitude_m, u["heading_rad"], u["pan_rad"], u["tilt_rad"])
            out[uid] = footprint_polygon(pose, math.radians(spec.camera.fov_deg), spec.camera.range_m)
    return out
