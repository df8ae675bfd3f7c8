"""Writes ``mission.mcap`` with the Foxglove SDK (``foxglove-sdk``).

The SDK's MCAP sink, in its own :class:`foxglove.Context` (so two recordings
in one process share nothing and number their channels alike), single-
threaded zstd (multi-threaded output may depend on the machine's cores) and
no wall-clock field: the file's bytes are a function of the frames. It is
written to a hidden temporary file in the run folder and renamed into place
by :meth:`McapWriter.close`, as every file of the run folder is.

Cost (the lockstep waits for it): the scene is built from reused objects
(:mod:`swarm.outputs.scene`), the maps are encoded on metric steps only,
into buffers kept from one to the next.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import orjson
from foxglove import Channel, Context, open_mcap
from foxglove.channels import GridChannel, LogChannel, SceneUpdateChannel
from foxglove.mcap import MCAPCompression, MCAPWriteOptions
from foxglove.messages import Grid, Log, LogLevel, PackedElementField, PackedElementFieldNumericType, Vector2

from swarm.config import loader as scn
from swarm.config.ids import natural_sorted
from swarm.config.types import Scenario
from swarm.outputs import recording as names
from swarm.outputs.recording import Frame, RecordLevel
from swarm.outputs.scene import SceneBuilder, areas_update, map_origin, pose_at, timestamp

OBJECT = {"type": "object"}
STATE_SCHEMA = {"type": "object", "title": "swarm state", "properties": {
    "step": {"type": "integer"}, "t_s": {"type": "number"},
    "targets": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
    "uavs": {"type": "array", "items": {"type": "object", "properties": {
        "id": {"type": "string"}, "x_m": {"type": "number"}, "y_m": {"type": "number"}, "heading_rad": {"type": "number"},
        "pan_rad": {"type": "number"}, "tilt_rad": {"type": "number"}, "mode": {"type": "string"},
        "tracks": {"type": "array"}, "detected": {"type": "array"},
        "radio_bytes": {"type": "integer"}, "radio_bytes_total": {"type": "integer"}}}}}}


def _options() -> MCAPWriteOptions:
    return MCAPWriteOptions(compression=MCAPCompression.Zstd, compression_threads=0, compression_level=1)


def _dumps(obj: Any) -> bytes:
    """Compact JSON (orjson: a tenth of the json module's time, on the lockstep's path)."""
    return orjson.dumps(obj, option=orjson.OPT_SERIALIZE_NUMPY)


class McapWriter:
    """A run's recording being written: :meth:`frame` each step, then :meth:`close`."""

    def __init__(self, path: Path, sc: Scenario, level: RecordLevel) -> None:
        self.path, self.level, self.sc = path, level, sc
        self.tmp = path.with_name(f".{path.name}.tmp")
        self.ctx = Context()
        self.writer = open_mcap(str(self.tmp), allow_overwrite=True, context=self.ctx, writer_options=_options())
        self.areas = SceneUpdateChannel(names.TOPIC_AREAS, context=self.ctx)
        self.scene = SceneUpdateChannel(names.TOPIC_SCENE, context=self.ctx)
        self.trails = SceneUpdateChannel(names.TOPIC_TRAILS, context=self.ctx)
        self.state = Channel(names.TOPIC_STATE, schema=STATE_SCHEMA, context=self.ctx)
        self.events = LogChannel(names.TOPIC_EVENTS, context=self.ctx)
        self.links = Channel(names.TOPIC_LINKS, schema=OBJECT, context=self.ctx)
        self.builder = SceneBuilder(sc)
        self.maps = MapEncoder(sc) if level == "full" else None
        self.totals: dict[str, int] = {}
        self.last_t_s = 0.0
        self.areas.log(areas_update(sc), log_time=0)
        self.writer.attach(log_time=0, create_time=0, name=names.SCENARIO_ATTACHMENT, media_type="application/toml",
                           data=scn.to_toml(sc).encode())

    def frame(self, f: Frame) -> None:
        t_ns = names.nanoseconds(f.t_s)
        self.last_t_s = f.t_s
        self.scene.log(self.builder.update(f), log_time=t_ns)
        trails = self.builder.trails_update(f)
        if trails is not None:
            self.trails.log(trails, log_time=t_ns)
        for uid, n in f.radio_bytes.items():
            self.totals[uid] = self.totals.get(uid, 0) + n
        self.state.base.log(_dumps(_state(f, self.totals)), t_ns)  # bytes: past the wrapper's type checks
        for text in f.events:
            self.events.log(Log(timestamp=timestamp(f.t_s), level=LogLevel.Info, message=text, name="swarm"),
                            log_time=t_ns)
        if self.maps is not None and f.maps:
            self.maps.log(f, self.ctx, t_ns)

    def close(self, links: Mapping[str, Any] | None = None) -> None:
        """Finish the file (``links``: the run's per-link counters, the summary's ``comm``) and move it into place."""
        if links is not None:
            self.links.log(_dumps(links), log_time=names.nanoseconds(self.last_t_s))
        self.writer.close()
        with open(self.tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(self.tmp, self.path)


class MapEncoder:
    """Each UAV's map as two Grids: one byte a cell (round(255 q)) and the exact float64."""

    def __init__(self, sc: Scenario) -> None:
        self.cell_m = float(sc.mission.cell_m)
        self.order = {u: i for i, u in enumerate(natural_sorted(u.id for u in sc.uavs))}
        self.channels: dict[str, tuple[GridChannel, GridChannel]] = {}
        self.scaled: np.ndarray | None = None
        self.byte: np.ndarray | None = None
        self.field_u8 = [PackedElementField(name="q255", offset=0, type=PackedElementFieldNumericType.Uint8)]
        self.field_f64 = [PackedElementField(name="q", offset=0, type=PackedElementFieldNumericType.Float64)]
        self.sc = sc

    def log(self, f: Frame, ctx: Context, t_ns: int) -> None:
        ts = timestamp(f.t_s)
        cell = Vector2(x=self.cell_m, y=self.cell_m)
        for uid, q in f.maps.items():
            shown, exact = self._channels(uid, ctx)
            nx = q.shape[1]
            pose = pose_at(*map_origin(self.sc, self.order.get(uid, len(self.order))))
            shown.log(Grid(timestamp=ts, frame_id=names.FRAME_ID, pose=pose, column_count=nx, cell_size=cell,
                           row_stride=nx, cell_stride=1, fields=self.field_u8, data=self._bytes(q)), log_time=t_ns)
            data = np.ascontiguousarray(q, dtype="<f8").tobytes()
            exact.log(Grid(timestamp=ts, frame_id=names.FRAME_ID, pose=pose, column_count=nx, cell_size=cell,
                           row_stride=8 * nx, cell_stride=8, fields=self.field_f64, data=data), log_time=t_ns)

    def _channels(self, uid: str, ctx: Context) -> tuple[GridChannel, GridChannel]:
        if uid not in self.channels:
            self.channels[uid] = (GridChannel(names.map_topic(uid), context=ctx),
                                  GridChannel(names.exact_topic(uid), context=ctx))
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


def _state(f: Frame, radio_totals: Mapping[str, int]) -> dict[str, Any]:
    uavs = []
    for uid, (x_m, y_m, heading_rad) in f.uavs.items():
        pan_rad, tilt_rad = f.gimbals.get(uid, (0.0, 0.0))
        uavs.append({
            "id": uid, "x_m": x_m, "y_m": y_m, "heading_rad": heading_rad, "pan_rad": pan_rad, "tilt_rad": tilt_rad,
            "mode": f.modes.get(uid), "tracks": f.tracks.get(uid, ()),
            "detected": f.detected.get(uid, ()), "radio_bytes": f.radio_bytes.get(uid, 0),
            "radio_bytes_total": radio_totals.get(uid, 0),
        })
    return {"step": f.step, "t_s": round(f.t_s, 9), "targets": np.ascontiguousarray(f.target_xy, dtype=np.float64), "uavs": uavs}
