"""The live view's message: a recording frame from the world to a viewer.

Over Zenoh the world publishes each step's
:class:`~swarm.protocol.frame.Frame` on ``swarm/<run>/view`` while a
viewer is alive (``swarm view``, :mod:`swarm.drivers.runtime.viewer_proc`),
which shows it on Foxglove's WebSocket protocol: the viewer needs nothing
from the agents. The maps travel as one byte a cell (round(255 q), zlib),
what the live view shows; a frame with 64 maps of the default grid is about
100 kB. :func:`decode_frame` checks the message against the run (UAVs of
the scenario, maps of its shape, finite numbers inside the map) and raises
:class:`~swarm.protocol.wire.WireError` otherwise, like every decoder of
the wire.
"""

from __future__ import annotations

import zlib
from typing import Any, cast

import msgpack
import numpy as np

from swarm.config.vocab import MODES
from swarm.protocol.checks import RunFacts, check_points
from swarm.protocol.frame import Frame
from swarm.protocol.wire import (
    MAX_FINAL_BYTES,
    VERSION,
    WireError,
    _int,
    _list,
    _num,
    _shape,
    _str,
    _unzip,
    _vec,
    schema_checked,
    unpack,
)

KIND = "view"
MAX_EVENT_CHARS = 256


def encode_frame(f: Frame) -> bytes:
    """The frame as a view message (its maps as one byte a cell)."""
    body = {
        "v": VERSION, "k": KIND, "s": f.step, "t": f.t_s,
        "u": {u: list(p) for u, p in f.uavs.items()},
        "fp": {u: [list(xy) for xy in pts] for u, pts in f.footprints.items()},
        "g": {u: list(g) for u, g in f.gimbals.items()},
        "tg": np.ascontiguousarray(f.target_xy, dtype=np.float64).reshape(-1, 2).tolist(),
        "tr": {u: [list(t) for t in ts] for u, ts in f.tracks.items()},
        "m": {u: MODES.index(m) for u, m in f.modes.items()},
        "d": {u: list(ts) for u, ts in f.detected.items()},
        "rb": dict(f.radio_bytes),
        "rt": dict(f.radio_bytes_total),
        "ev": list(f.events),
        "q": {u: {"sh": list(q.shape), "z": zlib.compress(_bytes(q), 1)} for u, q in f.maps.items()},
    }
    return cast(bytes, msgpack.packb(body, use_bin_type=True))


def _bytes(q: np.ndarray) -> bytes:
    return np.rint(np.asarray(q, dtype=np.float64) * 255.0).astype(np.uint8).tobytes()


def decode_frame(payload: bytes, facts: RunFacts) -> Frame:
    """The frame of a view message, checked against the run; WireError if it is bad."""
    m = unpack(payload, MAX_FINAL_BYTES, (KIND,))
    return schema_checked(lambda x: _frame(x, facts), m)


def _frame(m: dict[str, Any], facts: RunFacts) -> Frame:
    step = _int(m["s"], "step")
    if step >= facts.steps:
        raise WireError("ahead", f"view step {step}: the mission has {facts.steps} steps")
    uavs = {u: _xyh(p) for u, p in _per_uav(m["u"], facts).items()}
    check_points(facts, np.array([p[:2] for p in uavs.values()]).reshape(-1, 2), "a UAV of the view")
    targets = np.array([_vec(p, "target", 2) for p in _list(m["tg"], "targets")], dtype=np.float64).reshape(-1, 2)
    modes = {u: _mode(x) for u, x in _per_uav(m["m"], facts).items()}
    return Frame(
        step=step, t_s=_num(m["t"], "t_s"), uavs=uavs,
        footprints={u: [_pair(p, "footprint") for p in _list(pts, "footprint")]
                    for u, pts in _per_uav(m["fp"], facts).items()},
        gimbals={u: _pair(g, "gimbal") for u, g in _per_uav(m["g"], facts).items()},
        target_xy=targets,
        tracks={u: tuple(_track(t) for t in _list(ts, "tracks")) for u, ts in _per_uav(m["tr"], facts).items()},
        modes=modes,
        detected={u: tuple(_str(t, "target") for t in _list(ts, "detected")) for u, ts in _per_uav(m["d"], facts).items()},
        radio_bytes={u: _int(n, "radio bytes") for u, n in _per_uav(m["rb"], facts).items()},
        radio_bytes_total={u: _int(n, "radio bytes") for u, n in _per_uav(m["rt"], facts).items()},
        events=tuple(_event(e) for e in _list(m["ev"], "events")),
        maps={u: _map(x, facts) for u, x in _per_uav(m["q"], facts).items()},
    )


def _xyh(x: Any) -> tuple[float, float, float]:
    x_m, y_m, heading_rad = _vec(x, "pose", 3)
    return x_m, y_m, heading_rad


def _pair(x: Any, what: str) -> tuple[float, float]:
    a, b = _vec(x, what, 2)
    return a, b


def _per_uav(x: Any, facts: RunFacts) -> dict[str, Any]:
    """A map keyed by UAV ids of the run."""
    if not isinstance(x, dict):
        raise WireError("schema", "expected a map of UAV ids")
    for u in x:
        if u not in facts.uavs:
            raise WireError("stranger", f"{u!r} is not a UAV of the run")
    return x


def _mode(x: Any) -> str:
    i = _int(x, "mode")
    if i >= len(MODES):
        raise WireError("schema", f"mode index {i}")
    return MODES[i]


def _track(x: Any) -> tuple[str, float, float, float]:
    tid, x_m, y_m, sigma_m = _list(x, "track", 4)
    return _str(tid, "track id"), _num(x_m, "track x_m"), _num(y_m, "track y_m"), _num(sigma_m, "track sigma_m")


def _event(x: Any) -> str:
    if not isinstance(x, str) or len(x) > MAX_EVENT_CHARS:
        raise WireError("schema", "event: expected a short string")
    return x


def _map(x: Any, facts: RunFacts) -> np.ndarray:
    if not isinstance(x, dict):
        raise WireError("schema", "map: expected a map")
    shape = _shape(x["sh"])
    if shape != facts.shape:
        raise WireError("shape", f"a map of shape {shape}; the run's maps are {facts.shape}")
    raw = _unzip(x["z"], shape[0] * shape[1], "map")
    return np.frombuffer(raw, dtype=np.uint8).reshape(shape) / 255.0
