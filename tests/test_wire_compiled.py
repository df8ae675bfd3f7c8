"""The radio decoder's compiled pass (``_wirec.radio_fields``, used by
``wire.decode``) against the Python path it stands in for: the same values,
bit for bit, on a swarm's real bundles; the same error, cause and detail,
on every mutation of them; and the kinds it leaves to Python left."""

from __future__ import annotations

import struct
from typing import Any

import msgpack
import numpy as np
import pytest

from swarm.config import loader as scn
from swarm.drivers.lockstep import run_inproc
from swarm.protocol import wire
from swarm.protocol.messages import Hello
from swarm.protocol.records import Digest, Gimbal, MapCells, ObsRecord, Pose, RadioBundle

pytestmark = pytest.mark.skipif(wire._wirec is None, reason="built without the C extension: nothing compiled to compare")


def python_decode(payload: bytes) -> Any:
    """``wire.decode("radio", ...)`` by the Python path alone."""
    m = wire.unpack(payload, wire.MAX_BYTES, wire.KINDS_ON_KEY["radio"])
    return wire.schema_checked(wire._dradio_or_hello, m)


def decode(payload: bytes) -> Any:
    """``wire.decode("radio", ...)``: the compiled pass first."""
    return wire.decode("radio", payload)


def _bits(*xs: float) -> bytes:
    return struct.pack(f"<{len(xs)}d", *xs)


def _record(r: ObsRecord) -> tuple[Any, ...]:
    p, g, d = r.pose, r.gimbal, r.detections
    return (r.origin, r.seq, r.step, _bits(p.x_m, p.y_m, p.h_m, p.heading_rad), _bits(g.pan_rad, g.tilt_rad),
            d.dtype.str, d.shape, d.tobytes())


def value(got: Any) -> tuple[Any, ...]:
    """What a decode gave, every float by its bits."""
    if isinstance(got, Hello):
        return ("hello", got.uav)
    b, sent_s = got
    assert isinstance(b, RadioBundle) and isinstance(b.digest, Digest)
    p = b.pose
    seqs = b.digest.seqs
    return (b.sender, b.step, _bits(p.x_m, p.y_m, p.h_m, p.heading_rad), b.mode, tuple(map(_record, b.records)),
            b.digest.origins, seqs.dtype.str, seqs.tobytes(), seqs.flags.writeable, b.cells is None, _bits(sent_s))


def outcome(decode: Any, payload: bytes) -> tuple[Any, ...]:
    try:
        return ("ok", value(decode(payload)))
    except wire.WireError as e:
        return ("error", e.cause, e.detail)


def _swarm_bundles() -> list[bytes]:
    """Every bundle an 8-UAV in-process mission puts, at a few steps, as realtime would stamp them too."""
    got: list[bytes] = []
    encode = wire.encode_radio

    def keep(b: RadioBundle, sent_wall_s: float = 0.0) -> bytes:
        payload = encode(b, sent_wall_s)
        if b.step % 25 == 7:
            got.extend([payload, encode(b, 1.798e9 + b.step * 0.3)])
        return payload

    sc = scn.load(None, ["fleet.count=8", 'fleet.layout="line"', "mission.duration_s=60", "network.loss=0.3"])
    wire.encode_radio = keep  # type: ignore[assignment]
    try:
        run_inproc(sc, timeline=False)
    finally:
        wire.encode_radio = encode  # type: ignore[assignment]
    return got


BUNDLES = _swarm_bundles()


def _crafted() -> list[bytes]:
    """What a swarm's bundles may not show: float64 numbers, a pose apart from
    the records, an empty digest, a digest from a restarted UAV (-1)."""
    odd = ObsRecord("uav-3", 5, 9, Pose(0.1 + 0.2, -0.0, 5e-324, 1 / 3), Gimbal(1e-300, -2.5), np.array([[0.1, 1 / 3]]))
    plain = ObsRecord("uav-2", 0, 0, Pose(1.0, 2.0, 150.0, 0.5), Gimbal(0.0, 0.25), np.zeros((0, 2)))
    return [
        wire.encode_radio(RadioBundle("uav-2", 9, Pose(3.0, 4.0, 150.0, 0.0), "global_search", (odd,))),
        wire.encode_radio(RadioBundle("uav-2", 0, plain.pose, "target_tracking", (plain,), Digest.of([]))),
        wire.encode_radio(RadioBundle("uav-2", 3, Pose(0.5, 0.25, 150.0, -0.0), "fly_to_search_area", (),
                                      Digest.of([("uav-1", -1), ("uav-2", 2), ("uav-ü", 0)])), 12.5),
    ]


CRAFTED = _crafted()


def test_the_compiled_pass_reads_a_swarms_bundles_as_python_does(monkeypatch: pytest.MonkeyPatch) -> None:
    assert len(BUNDLES) >= 100
    for payload in BUNDLES + CRAFTED:
        fast = wire._dradio_compiled(payload)
        assert fast is not None, msgpack.unpackb(payload)  # the usual bundle: never left to Python
        assert value(fast) == value(python_decode(payload))
        assert outcome(decode, payload) == ("ok", value(fast))
    compiled = wire._dradio_compiled
    calls: list[bytes] = []
    monkeypatch.setattr(wire, "_dradio_compiled", lambda p: calls.append(p) or compiled(p))
    decode(BUNDLES[0])
    assert calls == [BUNDLES[0]]  # wire.decode takes the compiled pass first


def test_every_mutation_of_a_bundle_gives_the_python_paths_value_or_error() -> None:
    """Flipped, dropped and inserted bytes, 4000 of them (seeded): whatever
    the compiled pass accepts decodes as in Python, and what it refuses
    Python decodes or refuses with its own cause and detail."""
    rng = np.random.default_rng(7)
    seen = refused = 0
    for i in range(4000):
        b = bytearray((BUNDLES + CRAFTED)[i % (len(BUNDLES) + len(CRAFTED))])
        at = int(rng.integers(len(b)))
        how = i % 3
        if how == 0:
            b[at] = int(rng.integers(256))
        elif how == 1:
            del b[at:]
        else:
            b.insert(at, int(rng.integers(256)))
        payload = bytes(b)
        expected = outcome(python_decode, payload)
        assert outcome(decode, payload) == expected, (i, payload)
        seen += 1
        try:
            refused += wire._dradio_compiled(payload) is None
        except wire.WireError:  # accepted by the compiled pass, refused on its numbers
            pass
    assert seen - refused > 200 and refused > 2000, (seen, refused)  # (both sides of the pass were met)


def _pack(m: dict[str, Any]) -> bytes:
    return bytes(msgpack.packb(m, use_bin_type=True))


def test_what_it_leaves_to_python_python_decodes() -> None:
    m = msgpack.unpackb(CRAFTED[2], raw=False)
    named_mode = {**m, "m": "global_search"}
    listed_pose = {**m, "p": [0.5, 0.25, 150.0, 0.0]}
    int_time = {**m, "w": 12}
    cells = msgpack.unpackb(wire.encode_radio(RadioBundle(
        "uav-2", 3, Pose(0.1, 0.2, 0.3, 0.4), "global_search", (),
        cells=MapCells((2, 2), np.array([1]), np.array([0.5])))), raw=False)
    hello = wire.encode_hello(Hello("uav-2"))
    for payload in (_pack(named_mode), _pack(listed_pose), _pack(int_time), _pack(cells), hello):
        assert wire._dradio_compiled(payload) is None
        assert outcome(decode, payload) == outcome(python_decode, payload)
        assert outcome(decode, payload)[0] == "ok"
    head = 0x80 + len(m) + 1  # a key twice, by hand: msgpack's packer never repeats one
    body = b"".join(msgpack.packb(k) + msgpack.packb(v, use_bin_type=True) for k, v in m.items())
    twice = bytes([head]) + body + msgpack.packb("s") + msgpack.packb(4)
    assert wire._dradio_compiled(twice) is None  # (Python's map keeps the last)
    assert outcome(decode, twice) == outcome(python_decode, twice)


def test_the_benchs_bundle_is_one_the_compiled_pass_reads() -> None:
    """``swarm bench``'s ``radio_decode_us`` times the pass it names, on a 64-UAV digest."""
    from swarm.bench.decode import UAVS, _bundle

    payload = _bundle(UAVS)
    fast = wire._dradio_compiled(payload)
    assert fast is not None and len(fast[0].digest) == UAVS
    assert value(fast) == value(python_decode(payload))
