"""The wire: msgpack, one schema per message kind, validated on decode.

Every message is a msgpack map with ``v`` (the schema version) and ``k``
(the kind). :func:`decode` turns bytes into the same frozen values the
in-process driver passes around, or raises :class:`WireError` with a
``cause`` (``oversize``, ``undecodable``, ``version``, ``schema``,
``nonfinite``): the peer sent garbage, and the caller counts and drops it
(like h11's ``RemoteProtocolError``, converted at this one boundary).
Floats travel as float64, so values survive the trip bit for bit; the
numbers of an observation record travel as one little-endian float32 block
when every one of them is exactly a float32 (the brain rounds its records so:
``agents.brain.own_record``), as float64 otherwise: lossless either way.
A radio bundle leaves out its pose when it carries its sender's own record of
its step at that pose, its mode travels as an index into ``MODES``, and its
wall-clock send time only when there is one (realtime mode).
"""

from __future__ import annotations

import math
import struct
import zlib
from typing import Any, Callable, Literal, TypeVar, cast, overload

import msgpack
import numpy as np

from swarm.config.vocab import MODES, UavMode
from swarm.protocol.messages import (
    AgentReport,
    CmdMessage,
    CtlMessage,
    FinalMessage,
    Hello,
    ObsMessage,
)
from swarm.protocol.records import (
    Command,
    Digest,
    Gimbal,
    MapCells,
    ObsRecord,
    Pose,
    RadioBundle,
    sender_record,
)

try:  # a radio bundle read in one compiled pass (optional, like swarm.core.kernels)
    from swarm.protocol import _wirec as _wirec
except ImportError:  # built without a C compiler: the Python checks alone, the same values
    _wirec = None  # type: ignore[assignment]

VERSION = 2
MAX_BYTES = 1 << 20  # 1 MiB; a final map message may be larger, see MAX_FINAL_BYTES
MAX_FINAL_BYTES = 64 << 20
MAX_ITEMS = 10_000
MAX_CELLS = 1 << 24  # 4096 x 4096


class WireError(ValueError):
    def __init__(self, cause: str, detail: str) -> None:
        self.cause, self.detail = cause, detail
        super().__init__(f"{cause}: {detail}")


# ------------------------------------------------------------------ encode
def _pose(p: Pose) -> list[float]:
    return [float(p.x_m), float(p.y_m), float(p.h_m), float(p.heading_rad)]


def _gimbal(g: Gimbal) -> list[float]:
    return [float(g.pan_rad), float(g.tilt_rad)]


def _points(a: np.ndarray) -> list[list[float]]:
    return [[float(x), float(y)] for x, y in np.asarray(a, dtype=float).reshape(-1, 2)]


def _float32_block(values: tuple[float, ...]) -> bytes | None:
    """The values as little-endian float32, if every one is exactly a float32."""
    fmt = f"<{len(values)}f"
    try:
        block = struct.pack(fmt, *values)
    except OverflowError:
        return None
    return block if struct.unpack(fmt, block) == values else None


def _record(r: ObsRecord) -> list[Any]:
    """[origin, seq, step, numbers] or, not float32-exact, [origin, seq, step, numbers, 8];
    numbers: x, y, h, heading, pan, tilt, then the detections' x, y."""
    p, g = r.pose, r.gimbal
    nums: tuple[float, ...] = (
        float(p.x_m), float(p.y_m), float(p.h_m), float(p.heading_rad), float(g.pan_rad), float(g.tilt_rad)
    )
    if len(r.detections):
        nums += tuple(np.asarray(r.detections, dtype=float).ravel().tolist())
    block = _float32_block(nums)
    if block is not None:
        return [r.origin, r.seq, r.step, block]
    return [r.origin, r.seq, r.step, struct.pack(f"<{len(nums)}d", *nums), 8]


def _pose32(p: Pose) -> list[float] | bytes:
    """A float32 block if every number is float32-exact, else float64 numbers."""
    block = _float32_block(tuple(_pose(p)))
    return block if block is not None else _pose(p)


def _mode(mode: UavMode) -> int:
    return MODES.index(mode)


def _map(q: np.ndarray) -> dict[str, Any]:
    """A map as bytes: zlib-compressed little-endian float64 (mostly 0.5: compresses well)."""
    a = np.ascontiguousarray(q, dtype="<f8")
    return {"sh": list(a.shape), "z": zlib.compress(a.tobytes(), 1)}


def _cells(c: MapCells) -> dict[str, Any]:
    idx = np.ascontiguousarray(c.index, dtype="<i8").tobytes()
    val = np.ascontiguousarray(c.log_odds, dtype="<f8").tobytes()
    return {"sh": list(c.shape), "i": zlib.compress(idx, 1), "v": zlib.compress(val, 1), "d": int(c.degree)}


def _pack(kind: str, body: dict[str, Any]) -> bytes:
    return cast(bytes, msgpack.packb({"v": VERSION, "k": kind, **body}, use_bin_type=True))


def encode_obs(m: ObsMessage) -> bytes:
    body = {"u": m.uav, "s": m.step, "p": _pose(m.pose), "g": _gimbal(m.gimbal), "d": _points(m.detections)}
    extra = {"q": m.seq} if m.seq is not None and m.seq != m.step else {}  # a record number apart from the step
    return _pack("obs", {**body, "l": list(m.live), **extra})


def encode_cmd(m: CmdMessage) -> bytes:
    c, r = m.command, m.report
    report: dict[str, Any] = {"m": r.mode, "t": [list(t) for t in r.tracks], "h": r.map_crc32}
    if r.map_entropy_bits is not None:
        report["e"] = r.map_entropy_bits
    report["b"] = r.radio_bytes
    if r.radio_kinds is not None:
        report["bk"] = list(r.radio_kinds)
    if r.q is not None:
        report["q"] = _map(r.q)
    if r.seq is not None:
        report["sq"] = r.seq
    return _pack("cmd", {"u": c.uav, "s": c.step, "c": [c.heading_rad, c.pan_rad, c.tilt_rad], "r": report})


def encode_radio(b: RadioBundle, sent_wall_s: float = 0.0) -> bytes:
    body: dict[str, Any] = {"u": b.sender, "s": b.step, "m": _mode(b.mode), "r": [_record(r) for r in b.records]}
    if not b.carries_pose:
        body["p"] = _pose32(b.pose)
    if b.digest:
        body["dg"] = [[o, int(n)] for o, n in b.digest]
    if b.cells is not None:
        body["mc"] = _cells(b.cells)
    if sent_wall_s:
        body["w"] = float(sent_wall_s)
    return _pack("radio", body)


WALL_STAMP_BYTES = len(msgpack.packb({"w": 1.0})) - len(msgpack.packb({}))  # the "w" entry: key and float64


def radio_size(payload_bytes: int, sent_wall_s: float) -> int:
    """:func:`encode_radio`'s size without the send time (the size netem
    charges, ``drivers.radio.bundle_size_bytes``), from the length of a
    payload this encoder wrote with ``sent_wall_s``: what a receiver knows
    without encoding the bundle again."""
    return payload_bytes - (WALL_STAMP_BYTES if sent_wall_s else 0)


def radio_parts(b: RadioBundle) -> tuple[int, int, int, int]:
    """Bytes of a bundle's parts as :func:`encode_radio` writes them (keys
    included): its own records, relayed records, digest and map cells (the
    header is the rest: ids, step, mode, pose, framing)."""
    own_record, own, relayed = b.own, 0, 0
    for r in b.records:
        n = len(msgpack.packb(_record(r), use_bin_type=True))
        if r is own_record:
            own += n
        else:
            relayed += n
    digest = 3 + len(msgpack.packb([[o, int(n)] for o, n in b.digest])) if b.digest else 0
    cells = 3 + len(msgpack.packb(_cells(b.cells), use_bin_type=True)) if b.cells is not None else 0
    return own, relayed, digest, cells


def encode_hello(m: Hello) -> bytes:
    return _pack("hello", {"u": m.uav})


def encode_ctl(m: CtlMessage) -> bytes:
    return _pack("ctl", {"o": m.op, "s": m.step, "why": m.reason})


def encode_final(m: FinalMessage) -> bytes:
    body = {"u": m.uav, "s": m.step, "q": _map(m.q), "bad": m.bad_input}
    extra = {"hd": {o: [list(r) for r in runs] for o, runs in m.held.items()}} if m.held is not None else {}
    return _pack("final", {**body, "st": {k: float(v) for k, v in m.stats.items()}, "c": m.comm, **extra})


def encode_progress(body: dict[str, Any]) -> bytes:
    return _pack("progress", body)


# ------------------------------------------------------------------ decode
def _num(x: Any, what: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise WireError("schema", f"{what}: expected a number, got {type(x).__name__}")
    if not math.isfinite(x):
        raise WireError("nonfinite", f"{what}: {x}")
    return float(x)


def _int(x: Any, what: str, lo: int = 0) -> int:
    if isinstance(x, bool) or not isinstance(x, int) or x < lo:
        raise WireError("schema", f"{what}: expected an integer >= {lo}, got {x!r}")
    return x


def _str(x: Any, what: str) -> str:
    if not isinstance(x, str) or not 0 < len(x) <= 128:
        raise WireError("schema", f"{what}: expected a short string, got {type(x).__name__}")
    return x


def _list(x: Any, what: str, n: int | None = None) -> list[Any]:
    if not isinstance(x, list) or len(x) > MAX_ITEMS or (n is not None and len(x) != n):
        raise WireError("schema", f"{what}: expected a list{f' of {n}' if n else ''}")
    return x


def _vec(x: Any, what: str, n: int) -> list[float]:
    return [_num(v, what) for v in _list(x, what, n)]


def _dpose(x: Any) -> Pose:
    return Pose(*_vec(x, "pose", 4))


def _dgimbal(x: Any) -> Gimbal:
    return Gimbal(*_vec(x, "gimbal", 2))


def _dpoints(x: Any) -> np.ndarray:
    pts = [_vec(p, "detection", 2) for p in _list(x, "detections")]
    return np.array(pts, dtype=float).reshape(-1, 2)


_RECORD_HEADS = {4: struct.Struct("<6f"), 8: struct.Struct("<6d")}  # a record's pose and gimbal, by width


def _drecord(x: Any) -> ObsRecord:
    items = _list(x, "record")
    if len(items) not in (4, 5) or (len(items) == 5 and items[4] != 8):
        raise WireError("schema", "record: expected [origin, seq, step, numbers(, 8)]")
    raw, width = items[3], 4 if len(items) == 4 else 8
    if not isinstance(raw, bytes) or len(raw) % (2 * width) or not 6 * width <= len(raw) <= 8 * MAX_ITEMS:
        raise WireError("schema", "record numbers: expected 6 + 2 n numbers")
    numbers = _record_numbers(raw, width)
    return ObsRecord(_str(items[0], "origin"), _int(items[1], "seq"), _int(items[2], "step"), *numbers)


def _record_numbers(raw: bytes, width: int) -> tuple[Pose, Gimbal, np.ndarray]:
    """A record's numbers block (its size checked): its pose, gimbal and detections, all finite."""
    head = _RECORD_HEADS[width].unpack_from(raw)  # floats, as numpy's cast gives them
    if not all(map(math.isfinite, head)):
        raise WireError("nonfinite", "record")
    detections = np.empty((0, 2))
    if len(raw) > 6 * width:
        detections = np.frombuffer(raw, dtype="<f4" if width == 4 else "<f8", offset=6 * width).astype(float)
        if not np.all(np.isfinite(detections)):
            raise WireError("nonfinite", "record")
        detections = detections.reshape(-1, 2)
    return Pose(*head[:4]), Gimbal(*head[4:]), detections


def _dmode(x: Any) -> UavMode:
    """A mode: its number in MODES, or its name."""
    if isinstance(x, int) and not isinstance(x, bool):
        if not 0 <= x < len(MODES):
            raise WireError("schema", f"mode: no mode number {x}")
        return MODES[x]
    name = _str(x, "mode")
    for mode in MODES:
        if mode == name:
            return mode
    raise WireError("schema", f"mode: no mode {name!r}")


def _bundle_pose(m: dict[str, Any], sender: str, step: int, records: tuple[ObsRecord, ...]) -> Pose:
    if isinstance(m.get("p"), bytes):
        if len(m["p"]) != 16:
            raise WireError("schema", "pose: expected 4 float32")
        nums = np.frombuffer(m["p"], dtype="<f4").astype(float)
        return Pose(*(_num(float(v), "pose") for v in nums))
    if "p" in m:
        return _dpose(m["p"])
    own = sender_record(sender, step, records)
    if own is None:
        raise WireError("schema", "missing field 'p' (and no own record of the step)")
    return own.pose


def _dobs(m: dict[str, Any]) -> ObsMessage:
    live = tuple(_str(x, "live") for x in _list(m["l"], "live"))
    seq = _int(m["q"], "seq") if "q" in m else None
    return ObsMessage(
        _str(m["u"], "uav"), _int(m["s"], "step"), _dpose(m["p"]), _dgimbal(m["g"]), _dpoints(m["d"]), live, seq
    )


def _track(x: Any) -> tuple[str, float, float, float]:
    t = _list(x, "track", 4)
    x_m, y_m, sigma_m = _vec(t[1:], "track", 3)
    return _str(t[0], "track id"), x_m, y_m, sigma_m


def _dcmd(m: dict[str, Any]) -> CmdMessage:
    uav, step = _str(m["u"], "uav"), _int(m["s"], "step")
    heading, pan, tilt = _vec(m["c"], "command", 3)
    r = m["r"]
    if not isinstance(r, dict):
        raise WireError("schema", "report: expected a map")
    tracks = tuple(_track(x) for x in _list(r["t"], "tracks"))
    q = _dmap(r["q"]) if "q" in r else None
    kinds = None
    if "bk" in r:
        own, relayed, digest, cells = (_int(x, "bytes by kind") for x in _list(r["bk"], "bytes by kind", 4))
        kinds = (own, relayed, digest, cells)
    report = AgentReport(
        uav, step, _dmode(r["m"]), tracks, _str(r["h"], "digest"),
        _num(r["e"], "entropy") if "e" in r else None, _int(r["b"], "bytes"), kinds, q,
        _int(r["sq"], "seq") if "sq" in r else None,
    )
    return CmdMessage(Command(uav, step, heading, pan, tilt), report)


def _unzip(raw: Any, n_bytes: int, what: str) -> bytes:
    if not isinstance(raw, bytes):
        raise WireError("schema", f"{what}: expected bytes")
    try:
        out = zlib.decompressobj().decompress(raw, n_bytes + 1)
    except zlib.error:
        raise WireError("undecodable", f"{what}: not zlib") from None
    if len(out) != n_bytes:
        raise WireError("schema", f"{what}: wrong byte count")
    return out


def _shape(x: Any) -> tuple[int, int]:
    ny, nx = (_int(n, "shape", 1) for n in _list(x, "shape", 2))
    if ny * nx > MAX_CELLS:
        raise WireError("oversize", f"map of {ny} x {nx} cells")
    return ny, nx


def _dmap(x: Any) -> np.ndarray:
    if not isinstance(x, dict):
        raise WireError("schema", "map: expected a map")
    shape = _shape(x["sh"])
    q = np.frombuffer(_unzip(x["z"], 8 * shape[0] * shape[1], "map"), dtype="<f8").reshape(shape).astype(np.float64)
    if not np.all(np.isfinite(q)):
        raise WireError("nonfinite", "map")
    return q


def _dcells(x: Any) -> MapCells:
    if not isinstance(x, dict):
        raise WireError("schema", "cells: expected a map")
    shape = _shape(x["sh"])
    if not isinstance(x["i"], bytes):
        raise WireError("schema", "cell index: expected bytes")
    try:  # at most one index per cell: a bound on what decompression may produce
        raw = zlib.decompressobj().decompress(x["i"], 8 * shape[0] * shape[1] + 1)
    except zlib.error:
        raise WireError("undecodable", "cell index: not zlib") from None
    if len(raw) % 8 or len(raw) > 8 * shape[0] * shape[1]:
        raise WireError("schema", "cell index: wrong byte count")
    index = np.frombuffer(raw, dtype="<i8").astype(np.int64)
    n = len(index)
    values = np.frombuffer(_unzip(x["v"], 8 * n, "cell values"), dtype="<f8").astype(np.float64)
    if np.any((index < 0) | (index >= shape[0] * shape[1])):
        raise WireError("schema", "cells: index out of the map")
    if not np.all(np.isfinite(values)):
        raise WireError("nonfinite", "cells")
    return MapCells(shape, index, values, _int(x.get("d", -1), "cells degree", -1))


_last_origins: list[tuple[str, ...]] = [()]  # the origins of the digest decoded last (see _ddigest)


def _ddigest(x: Any) -> Digest:
    """[[origin, seq], ...], origins strictly increasing. A swarm's digest has
    an entry per UAV and every agent decodes every peer's, so the compiled
    pass (``_wirec.digest_columns``) checks the entries first; it only
    accepts, and whatever it does not accept goes through the Python checks
    below, which raise the precise error. Its origins reuse the strings of
    the last digest's where they are equal (the same values; identical
    strings compare and hash at once downstream)."""
    pairs = _list(x, "digest")
    if not pairs:
        return Digest()
    if _wirec is not None:
        got = _wirec.digest_columns(pairs, _last_origins[0])
        if got is not None:
            _last_origins[0] = got[0]
            return Digest.checked(got[0], np.frombuffer(got[1], dtype=np.int64), got[2])
    return _ddigest_checked(pairs)


def _ddigest_checked(pairs: list[Any]) -> Digest:
    """:func:`_ddigest`'s checks in Python, a column at a time."""
    if set(map(type, pairs)) != {list} or set(map(len, pairs)) != {2}:
        raise WireError("schema", "digest: expected a list of 2")
    origins, seqs = zip(*pairs)
    if set(map(type, origins)) != {str} or not 0 < min(map(len, origins)) <= max(map(len, origins)) <= 128:
        raise WireError("schema", "origin: expected a short string")
    if set(map(type, seqs)) != {int} or min(seqs) < -1 or max(seqs) >= 1 << 63:
        raise WireError("schema", "seq: expected an integer >= -1")
    try:
        return Digest(origins, np.array(seqs, dtype=np.int64))
    except ValueError as e:  # origins out of order or repeated
        raise WireError("schema", str(e)) from None


def _dradio(m: dict[str, Any]) -> tuple[RadioBundle, float]:
    records = tuple(_drecord(r) for r in _list(m["r"], "records"))
    digest = _ddigest(m.get("dg", []))
    cells = _dcells(m["mc"]) if "mc" in m else None
    sender, step, mode = _str(m["u"], "sender"), _int(m["s"], "step"), _dmode(m["m"])
    pose = _bundle_pose(m, sender, step, records)
    bundle = RadioBundle(sender, step, pose, mode, records, digest, cells)
    return bundle, _num(m.get("w", 0.0), "sent time")


def _dradio_compiled(payload: bytes) -> tuple[RadioBundle, float] | None:
    """:func:`decode` of a radio bundle of the usual kind, its map read in
    one compiled pass (``_wirec.radio_fields``, which checks what
    :func:`_dradio`'s schema asks of it, the finiteness of its numbers
    aside, and refuses anything else: None, and the Python path decodes
    it). The values and errors are :func:`_dradio`'s, checked in its order
    (the records, then the pose, then the send time): at 64 UAVs every
    agent decodes 63 bundles a step."""
    got = _wirec.radio_fields(payload, _last_origins[0], len(MODES), VERSION, MAX_ITEMS)
    if got is None:
        return None
    sender, step, mode, raws, columns, pose_block, sent_s = got
    records = tuple(ObsRecord(origin, seq, k, *_record_numbers(raw, width)) for origin, seq, k, raw, width in raws)
    digest = Digest()
    if columns is not None:
        _last_origins[0] = columns[0]
        digest = Digest.checked(columns[0], np.frombuffer(columns[1], dtype=np.int64), columns[2])
    pose = _bundle_pose({} if pose_block is None else {"p": pose_block}, sender, step, records)
    return RadioBundle(sender, step, pose, MODES[mode], records, digest), _num(sent_s, "sent time")


def _dradio_or_hello(m: dict[str, Any]) -> tuple[RadioBundle, float] | Hello:
    return Hello(_str(m["u"], "uav")) if m["k"] == "hello" else _dradio(m)


def _dctl(m: dict[str, Any]) -> CtlMessage:
    return CtlMessage(_str(m["o"], "op"), _int(m["s"], "step"), str(m.get("why", "")))


def _dfinal(m: dict[str, Any]) -> FinalMessage:
    q = _dmap(m["q"])
    bad = m.get("bad", {})
    if not isinstance(bad, dict):
        raise WireError("schema", "bad-input counts: expected a map")
    stats = m.get("st", {})
    if not isinstance(stats, dict):
        raise WireError("schema", "stats: expected a map")
    counts = {_str(k, "bad-input kind"): _int(v, "bad-input count") for k, v in bad.items()}
    stat = {str(k): _num(v, "stat") for k, v in stats.items()}
    held = _dheld(m["hd"]) if "hd" in m else None
    return FinalMessage(_str(m["u"], "uav"), _int(m["s"], "step"), q, counts, stat, _dcomm(m.get("c", {})), held)


def _dheld(raw: Any) -> dict[str, list[tuple[int, int]]]:
    if not isinstance(raw, dict):
        raise WireError("schema", "held records: expected a map")
    out = {}
    for origin, runs in raw.items():
        pairs = [_list(r, "a seq range", 2) for r in _list(runs, "seq ranges")]
        out[_str(origin, "origin")] = [(_int(a, "seq"), _int(b, "seq")) for a, b in pairs]
    return out


def _dcomm(c: Any) -> dict[str, Any]:
    """Per-link counters: {"a->b": {sent, delivered, duplicated, bytes_sent: int,
    dropped: {cause: int}, lat: [[bucket, count]]}} (netem.latency's buckets)."""
    if not isinstance(c, dict):
        raise WireError("schema", "comm: expected a map")
    out: dict[str, Any] = {}
    for name, t in c.items():
        if not isinstance(t, dict) or not isinstance(t.get("dropped"), dict):
            raise WireError("schema", f"comm {name!r}: expected a map with 'dropped'")
        counts = {k: _int(t[k], k) for k in ("sent", "delivered", "duplicated", "bytes_sent")}
        dropped = {_str(k, "cause"): _int(v, "dropped") for k, v in t["dropped"].items()}
        lat = [[_int(b, "latency bucket", -1), _int(n, "latency count", 1)] for b, n in
               (_list(x, "latency", 2) for x in _list(t["lat"], "latencies"))]
        out[_str(name, "link")] = {**counts, "dropped": dropped, "lat": lat}
    return out


def _dprogress(m: dict[str, Any]) -> dict[str, Any]:
    modes = m["modes"]
    if not isinstance(modes, dict):
        raise WireError("schema", "modes: expected a map")
    for flag in ("all_found", "search_done"):
        if not isinstance(m[flag], bool):
            raise WireError("schema", f"{flag}: expected a bool")
    return {
        "step": _int(m["step"], "step"),
        "t_s": _num(m["t_s"], "t_s"),
        "found": [_str(x, "found") for x in _list(m["found"], "found")],
        "targets": _int(m["targets"], "targets"),
        "alive": [_str(x, "alive") for x in _list(m["alive"], "alive")],
        "modes": {_str(k, "uav"): _str(v, "mode") for k, v in modes.items()},
        "all_found": m["all_found"],
        "search_done": m["search_done"],
    }


Message = ObsMessage | CmdMessage | tuple[RadioBundle, float] | Hello | CtlMessage | FinalMessage | dict[str, Any]
DECODERS: dict[str, Callable[[dict[str, Any]], Message]] = {
    "obs": _dobs,
    "cmd": _dcmd,
    "radio": _dradio_or_hello,
    "ctl": _dctl,
    "final": _dfinal,
    "progress": _dprogress,
}


Kind = Literal["obs", "cmd", "radio", "ctl", "final", "progress"]
KINDS_ON_KEY = {"radio": ("radio", "hello")}  # a radio key carries bundles and, at start-up, greetings


@overload
def decode(kind: Literal["obs"], payload: bytes) -> ObsMessage: ...
@overload
def decode(kind: Literal["cmd"], payload: bytes) -> CmdMessage: ...
@overload
def decode(kind: Literal["radio"], payload: bytes) -> tuple[RadioBundle, float] | Hello: ...
@overload
def decode(kind: Literal["ctl"], payload: bytes) -> CtlMessage: ...
@overload
def decode(kind: Literal["final"], payload: bytes) -> FinalMessage: ...
@overload
def decode(kind: Literal["progress"], payload: bytes) -> dict[str, Any]: ...
@overload
def decode(kind: Kind, payload: bytes) -> Message: ...
def decode(kind: Kind, payload: bytes) -> Message:
    """Decode one message of ``kind``; raise WireError for anything else.
    A radio message decodes to its bundle and its wall-clock send time (0.0
    in lockstep)."""
    if kind == "radio" and _wirec is not None and len(payload) <= MAX_BYTES:
        fast = _dradio_compiled(payload)
        if fast is not None:
            return fast
    m = unpack(payload, MAX_FINAL_BYTES if kind == "final" else MAX_BYTES, KINDS_ON_KEY.get(kind, (kind,)))
    return schema_checked(DECODERS[kind], m)


T = TypeVar("T")


def unpack(payload: bytes, limit: int, kinds: tuple[str, ...]) -> dict[str, Any]:
    """The msgpack map of a message of one of ``kinds`` and of this version, at most ``limit`` bytes; WireError else."""
    if len(payload) > limit:
        raise WireError("oversize", f"{len(payload)} bytes > {limit}")
    try:
        m = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as e:  # msgpack raises several types for bad bytes
        raise WireError("undecodable", type(e).__name__) from None
    if not isinstance(m, dict):
        raise WireError("undecodable", "not a map")
    if type(m.get("v")) is not int or m["v"] != VERSION:
        raise WireError("version", f"version {m.get('v')!r}, expected {VERSION}")
    if m.get("k") not in kinds:
        raise WireError("schema", f"kind {m.get('k')!r}, expected {kinds[0]!r}")
    return m


def schema_checked(decoder: Callable[[dict[str, Any]], T], m: dict[str, Any]) -> T:
    """``decoder(m)``, whatever it raises on a malformed message turned into WireError("schema")."""
    try:
        return decoder(m)
    except (KeyError, TypeError, IndexError, ValueError, OverflowError) as e:
        if isinstance(e, WireError):
            raise
        raise WireError("schema", f"{type(e).__name__}: {e}") from None
