"""The recording's channels in one :class:`foxglove.Context`, fed a frame at a time.

One place for what a run shows: the recording (:mod:`swarm.outputs.mcap_writer`,
an MCAP sink on the context) and the live view (:mod:`swarm.outputs.live`, a
WebSocket server on it) log the same :class:`~swarm.protocol.frame.Frame`
on the same topics with the same schemas. The channels are made in a fixed
order (the maps' on first use), so a recording's bytes are a function of its
frames. ``maps`` says which map grids are logged: ``none``, ``shown`` (one
byte a cell: the live view's) or ``both`` (with the exact float64 grid: the
recording's).

Cost (the lockstep waits for it): the scene is built from reused objects
(:mod:`swarm.outputs.scene`), the maps are encoded on metric steps only,
into buffers kept from one to the next.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal

import numpy as np
import orjson
from foxglove import Channel, Context
from foxglove.channels import GridChannel, LogChannel, SceneUpdateChannel
from foxglove.messages import Grid, Log, LogLevel, PackedElementField, PackedElementFieldNumericType, Vector2

from swarm.config.ids import natural_sorted
from swarm.config.types import Scenario
from swarm.outputs import recording as names
from swarm.outputs.scene import SceneBuilder, areas_update, map_origin, pose_at, timestamp
from swarm.protocol.frame import Frame

MapGrids = Literal["none", "shown", "both"]
OBJECT = {"type": "object"}
STATE_SCHEMA = {"type": "object", "title": "swarm state", "properties": {
    "step": {"type": "integer"}, "t_s": {"type": "number"},
    "targets": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
    "uavs": {"type": "array", "items": {"type": "object", "properties": {
        "id": {"type": "string"}, "x_m": {"type": "number"}, "y_m": {"type": "number"}, "heading_rad": {"type": "number"},
        "pan_rad": {"type": "number"}, "tilt_rad": {"type": "number"}, "mode": {"type": "string"},
        "tracks": {"type": "array"}, "detected": {"type": "array"},
        "radio_bytes": {"type": "integer"}, "radio_bytes_total": {"type": "integer"}}}}}}


def dumps(obj: Any) -> bytes:
    """Compact JSON (orjson: a tenth of the json module's time, on the lockstep's path)."""
    return orjson.dumps(obj, option=orjson.OPT_SERIALIZE_NUMPY)


class FrameChannels:
    """The topics of :mod:`swarm.outputs.recording` on ``ctx``: :meth:`frame` logs a step."""

    def __init__(self, ctx: Context, sc: Scenario, maps: MapGrids) -> None:
        self.sc = sc
        self.areas = SceneUpdateChannel(names.TOPIC_AREAS, context=ctx)
        self.scene = SceneUpdateChannel(names.TOPIC_SCENE, context=ctx)
        self.trails = SceneUpdateChannel(names.TOPIC_TRAILS, context=ctx)
        self.state = Channel(names.TOPIC_STATE, schema=STATE_SCHEMA, context=ctx)
        self.events = LogChannel(names.TOPIC_EVENTS, context=ctx)
        self.links = Channel(names.TOPIC_LINKS, schema=OBJECT, context=ctx)
        self.builder = SceneBuilder(sc)
        self.maps = MapEncoder(sc, ctx, exact=maps == "both") if maps != "none" else None
        self.last_t_s = 0.0

    def log_areas(self, t_ns: int = 0) -> None:
        """The static scene (the map's edge, the zones, where each map lies)."""
        self.areas.log(areas_update(self.sc), log_time=t_ns)

    def frame(self, f: Frame) -> None:
        t_ns = names.nanoseconds(f.t_s)
        self.last_t_s = f.t_s
        self.scene.log(self.builder.update(f), log_time=t_ns)
        trails = self.builder.trails_update(f)
        if trails is not None:
            self.trails.log(trails, log_time=t_ns)
        self.state.base.log(dumps(_state(f)), t_ns)  # bytes: past the wrapper's type checks
        for text in f.events:
            self.events.log(Log(timestamp=timestamp(f.t_s), level=LogLevel.Info, message=text, name="swarm"),
                            log_time=t_ns)
        if self.maps is not None and f.maps:
            self.maps.log(f, t_ns)

    def log_links(self, links: Mapping[str, Any]) -> None:
        """The run's per-link counters (the summary's ``comm``), at the last frame's time."""
        self.links.log(dumps(links), log_time=names.nanoseconds(self.last_t_s))


class MapEncoder:
    """Each UAV's map as a Grid of one byte a cell (round(255 q)) and, if ``exact``, one of float64."""

    def __init__(self, sc: Scenario, ctx: Context, exact: bool) -> None:
        self.cell_m = float(sc.mission.cell_m)
        self.order = {u: i for i, u in enumerate(natural_sorted(u.id for u in sc.uavs))}
        self.ctx, self.exact = ctx, exact
        self.channels: dict[str, tuple[GridChannel, GridChannel | None]] = {}
        self.scaled: np.ndarray | None = None
        self.byte: np.ndarray | None = None
        self.field_u8 = [PackedElementField(name="q255", offset=0, type=PackedElementFieldNumericType.Uint8)]
        self.field_f64 = [PackedElementField(name="q", offset=0, type=PackedElementFieldNumericType.Float64)]
        self.sc = sc

    def log(self, f: Frame, t_ns: int) -> None:
        ts = timestamp(f.t_s)
        cell = Vector2(x=self.cell_m, y=self.cell_m)
        for uid, q in f.maps.items():
            shown, exact = self._channels(uid)
            nx = q.shape[1]
            pose = pose_at(*map_origin(self.sc, self.order.get(uid, len(self.order))))
            shown.log(Grid(timestamp=ts, frame_id=names.FRAME_ID, pose=pose, column_count=nx, cell_size=cell,
                           row_stride=nx, cell_stride=1, fields=self.field_u8, data=self._bytes(q)), log_time=t_ns)
            if exact is not None:
                data = np.ascontiguousarray(q, dtype="<f8").tobytes()
                exact.log(Grid(timestamp=ts, frame_id=names.FRAME_ID, pose=pose, column_count=nx, cell_size=cell,
                               row_stride=8 * nx, cell_stride=8, fields=self.field_f64, data=data), log_time=t_ns)

    def _channels(self, uid: str) -> tuple[GridChannel, GridChannel | None]:
        if uid not in self.channels:
            shown = GridChannel(names.map_topic(uid), context=self.ctx)
            self.channels[uid] = (shown, GridChannel(names.exact_topic(uid), context=self.ctx) if self.exact else None)
        return self.channels[uid]

    def _bytes(self, q: np.ndarray) -> bytes:
        """round(255 q) as bytes, through buffers kept from one map to the next."""
        if self.scaled is None or self.scaled.shape != q.shape or self.byte is None:
            self.scaled = np.empty(q.shape, dtype=np.float64)
            self.byte = np.empty(q.shape, dtype=np.uint8)
        np.multiply(q, 255.0, out=self.scaled)
        np.rint(self.scaled, out=self.scaled)
        np.copyto(self.byte, self.scaled, casting="unsafe")
        return self.byte.tobytes()


def _state(f: Frame) -> dict[str, Any]:
    uavs = []
    for uid, (x_m, y_m, heading_rad) in f.uavs.items():
        pan_rad, tilt_rad = f.gimbals.get(uid, (0.0, 0.0))
        uavs.append({
            "id": uid, "x_m": x_m, "y_m": y_m, "heading_rad": heading_rad, "pan_rad": pan_rad, "tilt_rad": tilt_rad,
            "mode": f.modes.get(uid), "tracks": f.tracks.get(uid, ()),
            "detected": f.detected.get(uid, ()), "radio_bytes": f.radio_bytes.get(uid, 0),
            "radio_bytes_total": f.radio_bytes_total.get(uid, 0),
        })
    return {"step": f.step, "t_s": round(f.t_s, 9), "targets": np.ascontiguousarray(f.target_xy, dtype=np.float64), "uavs": uavs}
