"""The wire codec: every kind survives the trip bit for bit, and every kind of
garbage is refused with the right :class:`~swarm.protocol.wire.WireError` cause."""

from __future__ import annotations

import math
import struct
import time
import zlib
from typing import Any, Callable

import msgpack
import numpy as np
import pytest

from swarm.config.vocab import MODES
from swarm.protocol import wire
from swarm.protocol.messages import AgentReport, CmdMessage, CtlMessage, FinalMessage, ObsMessage
from swarm.protocol.records import (
    Command,
    Gimbal,
    MapCells,
    ObsRecord,
    Pose,
    RadioBundle,
)

RNG = np.random.default_rng(20240613)
AWKWARD = [0.1 + 0.2, 1e-300, -0.0, 5e-324, -1.7976931348623157e308, 1 / 3, *RNG.normal(0, 1e3, 8).tolist()]
NAN, INF = float("nan"), float("inf")


def bits(x: float) -> bytes:
    """A float's float64 bytes: -0.0 and 0.0 differ here, unlike under ==."""
    return struct.pack("<d", x)


def same_floats(a: Any, b: Any) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def awkward(i: int) -> float:
    return AWKWARD[i % len(AWKWARD)]


def pose(i: int = 0) -> Pose:
    return Pose(awkward(i), awkward(i + 1), awkward(i + 2), awkward(i + 3))


def gimbal(i: int = 0) -> Gimbal:
    return Gimbal(awkward(i + 4), awkward(i + 5))


def detections(n: int) -> np.ndarray:
    if n == 0:
        return np.zeros((0, 2))
    return np.array([[0.1 + 0.2, -0.0], [1e-300, RNG.normal()], [RNG.uniform(-1e6, 1e6), 5e-324]][:n])


def obs_msg(n_det: int = 3) -> ObsMessage:
    return ObsMessage("uav-1", 7, pose(0), gimbal(0), detections(n_det), ("uav-1", "uav-2"))


def cmd_msg() -> CmdMessage:
    tracks = (("t1", 0.1 + 0.2, -0.0, 1e-300), ("t9", awkward(7), awkward(8), awkward(9)))
    report = AgentReport("uav-2", 11, "target_tracking", tracks, "ab" * 4, 0.1 + 0.2)
    return CmdMessage(Command("uav-2", 11, 0.1 + 0.2, -0.0, 1e-300), report)


def record(origin: str, seq: int, n_det: int) -> ObsRecord:
    return ObsRecord(origin, seq, seq + 3, pose(seq), gimbal(seq), detections(n_det))


def radio_bundle() -> RadioBundle:
    return RadioBundle("uav-1", 12, pose(3), "global_search", (record("uav-1", 0, 0), record("uav-2", 1, 3)))


def final_msg() -> FinalMessage:
    q = RNG.uniform(0, 1, (7, 5))
    q[0, 0], q[0, 1], q[0, 2] = 0.1 + 0.2, 1e-300, -0.0
    return FinalMessage("uav-2", 80, q, {"radio/undecodable": 3, "obs/stale": 1}, {"radio_latency_n": 79.0, "p": 0.1 + 0.2})


# ------------------------------------------------------------ round trips
def assert_pose(a: Pose, b: Pose) -> None:
    assert type(a) is Pose
    assert [bits(v) for v in (a.x_m, a.y_m, a.h_m, a.heading_rad)] == [bits(v) for v in (b.x_m, b.y_m, b.h_m, b.heading_rad)]


def assert_gimbal(a: Gimbal, b: Gimbal) -> None:
    assert type(a) is Gimbal
    assert [bits(a.pan_rad), bits(a.tilt_rad)] == [bits(b.pan_rad), bits(b.tilt_rad)]


def assert_detections(a: np.ndarray, b: np.ndarray) -> None:
    assert isinstance(a, np.ndarray) and a.dtype == np.float64 and a.shape == b.shape
    assert np.array_equal(a, b)
    assert same_floats(a, b)


@pytest.mark.parametrize("n_det", [0, 3])
def test_obs_round_trip(n_det: int) -> None:
    m = obs_msg(n_det)
    got = wire.decode("obs", wire.encode_obs(m))
    assert isinstance(got, ObsMessage)
    assert (got.uav, got.step, got.live) == (m.uav, m.step, m.live)
    assert_pose(got.pose, m.pose)
    assert_gimbal(got.gimbal, m.gimbal)
    assert_detections(got.detections, m.detections)
    assert got.detections.shape == (n_det, 2)


def test_cmd_round_trip() -> None:
    m = cmd_msg()
    got = wire.decode("cmd", wire.encode_cmd(m))
    assert got == m
    c, g = m.command, got.command
    assert [bits(v) for v in (g.heading_rad, g.pan_rad, g.tilt_rad)] == [bits(v) for v in (c.heading_rad, c.pan_rad, c.tilt_rad)]
    for mine, theirs in zip(got.report.tracks, m.report.tracks, strict=True):
        assert mine[0] == theirs[0] and [bits(v) for v in mine[1:]] == [bits(v) for v in theirs[1:]]
    assert bits(got.report.map_entropy_bits) == bits(m.report.map_entropy_bits)


def test_radio_round_trip() -> None:
    b = radio_bundle()
    got, sent = wire.decode("radio", wire.encode_radio(b, 1700000000.123456))
    assert bits(sent) == bits(1700000000.123456)
    assert isinstance(got, RadioBundle)
    assert (got.sender, got.step, got.mode) == (b.sender, b.step, b.mode)
    assert_pose(got.pose, b.pose)
    assert len(got.records) == len(b.records) == 2
    for mine, theirs in zip(got.records, b.records, strict=True):
        assert isinstance(mine, ObsRecord)
        assert (mine.origin, mine.seq, mine.step) == (theirs.origin, theirs.seq, theirs.step)
        assert_pose(mine.pose, theirs.pose)
        assert_gimbal(mine.gimbal, theirs.gimbal)
        assert_detections(mine.detections, theirs.detections)
    assert [r.detections.shape for r in got.records] == [(0, 2), (3, 2)]


def test_radio_without_a_sent_time_decodes_as_zero() -> None:
    m = msgpack.unpackb(wire.encode_radio(radio_bundle(), 5.0))
    del m["w"]
    _, sent = wire.decode("radio", msgpack.packb(m))
    assert sent == 0.0


def test_ctl_round_trip() -> None:
    m = CtlMessage("stop", 80, "done")
    assert wire.decode("ctl", wire.encode_ctl(m)) == m


def test_final_round_trip() -> None:
    m = final_msg()
    got = wire.decode("final", wire.encode_final(m))
    assert (got.uav, got.step, got.bad_input) == (m.uav, m.step, m.bad_input)
    assert got.q.dtype == np.float64 and got.q.shape == m.q.shape
    assert got.q.tobytes() == m.q.tobytes()
    assert got.stats == m.stats and bits(got.stats["p"]) == bits(0.1 + 0.2)
    got.q[0, 0] = 42.0  # a writable copy, not a view on the message bytes


def test_a_10_mb_final_map_is_not_oversize() -> None:
    """The final map may be larger than the other kinds' 1 MiB limit."""
    m = FinalMessage("uav-1", 3, RNG.uniform(0, 1, (1000, 1250)), {}, {})  # random: compresses little
    payload = wire.encode_final(m)
    assert len(payload) > 8_000_000 > wire.MAX_BYTES
    assert wire.decode("final", payload).q.tobytes() == m.q.tobytes()


PROGRESS_BODY = {"step": 5, "t_s": 0.1 + 0.2, "found": ["t1"], "targets": 3, "alive": ["uav-1", "uav-2"],
                 "modes": {"uav-1": "global_search"}, "all_found": False, "search_done": True}


def test_progress_round_trip() -> None:
    body = PROGRESS_BODY
    got = wire.decode("progress", wire.encode_progress(body))
    assert got == body and bits(got["t_s"]) == bits(0.1 + 0.2)


# ------------------------------------------------------------ bad input
def mutate(payload: bytes, change: Callable[[dict[str, Any]], Any]) -> bytes:
    """Unpack a valid message, change its map in place, pack it again."""
    m = msgpack.unpackb(payload, raw=False)
    change(m)
    return msgpack.packb(m, use_bin_type=True)


def _poisoned_map(z: bytes, x: float) -> bytes:
    """A compressed map with its second cell replaced by ``x``."""
    raw = zlib.decompress(z)
    return zlib.compress(raw[:8] + struct.pack("<d", x) + raw[16:])


def setitem(path: tuple[Any, ...], value: Any) -> Callable[[dict[str, Any]], None]:
    def change(m: dict[str, Any]) -> None:
        for p in path[:-1]:
            m = m[p]
        m[path[-1]] = value

    return change


def delitem(*path: Any) -> Callable[[dict[str, Any]], None]:
    def change(m: dict[str, Any]) -> None:
        for p in path[:-1]:
            m = m[p]
        del m[path[-1]]

    return change


def _poisoned_record(i: int, at: int, x: float) -> Callable[[dict[str, Any]], None]:
    """Record ``i``'s number ``at`` replaced by ``x`` (in its float32 or float64 block)."""
    def change(m: dict[str, Any]) -> None:
        rec = m["r"][i]
        dtype = "<f8" if len(rec) == 5 else "<f4"
        nums = np.frombuffer(rec[3], dtype=dtype).copy()
        nums[at] = x
        rec[3] = nums.astype(dtype).tobytes()

    return change


def own_radio_bundle() -> RadioBundle:
    """A brain's bundle: its own float32-exact record of the step first, at the bundle's pose."""
    from swarm.protocol.records import own_record

    own = own_record("uav-1", 12, Pose(1234.5678, 987.654321, 150.0, 0.1 + 0.2), Gimbal(0.3, -0.7), detections(2))
    return RadioBundle("uav-1", 12, own.pose, "target_tracking", (own, record("uav-2", 1, 3)), (("uav-2", 1),))


OBS = wire.encode_obs(obs_msg(3))
OWN_RADIO = wire.encode_radio(own_radio_bundle())
CMD = wire.encode_cmd(cmd_msg())
RADIO = wire.encode_radio(radio_bundle(), 1.5)
CTL = wire.encode_ctl(CtlMessage("stop", 3, "why not"))
FINAL = wire.encode_final(final_msg())
VALID = {"obs": OBS, "cmd": CMD, "radio": RADIO, "ctl": CTL, "final": FINAL, "progress": wire.encode_progress(PROGRESS_BODY)}
RANDOM = [np.random.default_rng(seed).bytes(n) for seed, n in [(1, 1), (2, 17), (3, 300), (4, 4096)]]

CASES: list[tuple[str, str, bytes, str]] = [
    # (name, kind, payload, cause)
    *[(f"random-{i}-{kind}", kind, b, "undecodable") for i, b in enumerate(RANDOM) for kind in ("obs", "radio", "final")],
    *[(f"empty-{kind}", kind, b"", "undecodable") for kind in VALID],
    ("truncated", "radio", RADIO[:-5], "undecodable"),
    ("trailing-bytes", "cmd", CMD + b"\x00", "undecodable"),
    ("list-not-map", "obs", msgpack.packb([1, "obs", 2.0]), "undecodable"),
    ("int-not-map", "ctl", msgpack.packb(1), "undecodable"),
    ("int-map-keys", "ctl", msgpack.packb({1: 1, 2: "ctl"}), "undecodable"),
    *[(f"version-next-{kind}", kind, mutate(p, setitem(("v",), wire.VERSION + 1)), "version") for kind, p in VALID.items()],
    *[(f"version-1-{kind}", kind, mutate(p, setitem(("v",), 1)), "version") for kind, p in VALID.items()],
    ("version-missing", "cmd", mutate(CMD, delitem("v")), "version"),
    ("version-string", "radio", mutate(RADIO, setitem(("v",), "1")), "version"),
    ("obs-on-radio-key", "radio", OBS, "schema"),
    ("radio-on-obs-key", "obs", RADIO, "schema"),
    ("cmd-on-final-key", "final", CMD, "schema"),
    ("final-on-ctl-key", "ctl", FINAL, "schema"),
    ("kind-missing", "obs", mutate(OBS, delitem("k")), "schema"),
    *[(f"missing-{f}-obs", "obs", mutate(OBS, delitem(f)), "schema") for f in ("u", "s", "p", "g", "d", "l")],
    *[(f"missing-{f}-cmd", "cmd", mutate(CMD, delitem(f)), "schema") for f in ("u", "s", "c", "r")],
    *[(f"missing-report-{f}-cmd", "cmd", mutate(CMD, delitem("r", f)), "schema") for f in ("m", "t", "h", "b")],
    *[(f"missing-{f}-radio", "radio", mutate(RADIO, delitem(f)), "schema") for f in ("u", "s", "p", "m", "r")],
    ("record-of-3", "radio", mutate(RADIO, lambda m: m["r"][0].pop() and m["r"][0].pop()), "schema"),
    ("record-of-6", "radio", mutate(RADIO, lambda m: m["r"][1].append(8)), "schema"),
    ("record-width-marker-4", "radio", mutate(RADIO, setitem(("r", 1, 4), 4)), "schema"),
    ("record-numbers-as-list", "radio", mutate(RADIO, setitem(("r", 1, 3), [1.0] * 6)), "schema"),
    ("record-odd-numbers", "radio", mutate(RADIO, lambda m: m["r"][1].__setitem__(3, m["r"][1][3][:-8])), "schema"),
    ("record-of-5-numbers", "radio", mutate(RADIO, setitem(("r", 1, 3), b"\x00" * 40)), "schema"),
    ("mode-number-out-of-range", "radio", mutate(RADIO, setitem(("m",), 7)), "schema"),
    ("mode-negative", "radio", mutate(RADIO, setitem(("m",), -1)), "schema"),
    ("pose-left-out-without-own-record", "radio", mutate(OWN_RADIO, lambda m: m["r"].pop(0)), "schema"),
    *[(f"missing-{f}-ctl", "ctl", mutate(CTL, delitem(f)), "schema") for f in ("o", "s")],
    *[(f"missing-{f}-final", "final", mutate(FINAL, delitem(f)), "schema") for f in ("u", "s", "q")],
    ("string-in-pose", "obs", mutate(OBS, setitem(("p", 1), "1.0")), "schema"),
    ("string-in-command", "cmd", mutate(CMD, setitem(("c", 0), "north")), "schema"),
    ("string-in-entropy", "cmd", mutate(CMD, setitem(("r", "e"), "0.5")), "schema"),
    ("bytes-by-kind-of-3", "cmd", mutate(CMD, setitem(("r", "bk"), [1, 2, 3])), "schema"),
    ("bytes-by-kind-negative", "cmd", mutate(CMD, setitem(("r", "bk"), [1, 2, 3, -4])), "schema"),
    ("string-as-step", "radio", mutate(RADIO, setitem(("s",), "12")), "schema"),
    ("bytes-in-detection", "obs", mutate(OBS, setitem(("d", 0, 1), b"\x00" * 8)), "schema"),
    ("none-in-gimbal", "obs", mutate(OBS, setitem(("g", 0), None)), "schema"),
    ("bool-in-pose", "radio", mutate(RADIO, setitem(("p", 0), True)), "schema"),
    ("bool-in-detection", "obs", mutate(OBS, setitem(("d", 2, 0), False)), "schema"),
    ("bool-in-track", "cmd", mutate(CMD, setitem(("r", "t", 0, 2), True)), "schema"),
    ("bool-as-step", "ctl", mutate(CTL, setitem(("s",), True)), "schema"),
    ("negative-step", "obs", mutate(OBS, setitem(("s",), -1)), "schema"),
    ("float-as-seq", "radio", mutate(RADIO, setitem(("r", 0, 1), 1.0)), "schema"),
    ("pose-of-3", "obs", mutate(OBS, setitem(("p",), [1.0, 2.0, 3.0])), "schema"),
    ("pose32-of-3", "radio", mutate(OWN_RADIO, lambda m: (m["r"].pop(0), m.__setitem__("p", b"\x00" * 12))), "schema"),
    ("pose-of-5", "radio", mutate(RADIO, setitem(("p",), [1.0, 2.0, 3.0, 4.0, 5.0])), "schema"),
    ("pose-as-map", "obs", mutate(OBS, setitem(("p",), {"x": 1.0})), "schema"),
    ("detection-of-3", "obs", mutate(OBS, setitem(("d", 1), [1.0, 2.0, 3.0])), "schema"),
    ("detections-flat", "obs", mutate(OBS, setitem(("d",), [1.0, 2.0])), "schema"),
    ("too-many-detections", "obs", mutate(OBS, setitem(("d",), [[1.0, 2.0]] * (wire.MAX_ITEMS + 1))), "schema"),
    ("track-of-3", "cmd", mutate(CMD, setitem(("r", "t", 1), ["t9", 1.0, 2.0])), "schema"),
    ("track-id-not-str", "cmd", mutate(CMD, setitem(("r", "t", 0, 0), 7)), "schema"),
    ("report-not-map", "cmd", mutate(CMD, setitem(("r",), [1, 2])), "schema"),
    ("record-not-list", "radio", mutate(RADIO, setitem(("r", 0), {"o": "uav-1"})), "schema"),
    ("empty-uav-name", "obs", mutate(OBS, setitem(("u",), "")), "schema"),
    ("long-uav-name", "cmd", mutate(CMD, setitem(("u",), "u" * 129)), "schema"),
    ("live-not-list", "obs", mutate(OBS, setitem(("l",), "uav-1")), "schema"),
    ("final-wrong-byte-count", "final", mutate(FINAL, setitem(("q", "sh"), [7, 6])), "schema"),
    ("final-truncated-map", "final", mutate(FINAL, lambda m: m["q"].update(z=m["q"]["z"][:-8])), "schema"),
    ("final-map-not-zlib", "final", mutate(FINAL, setitem(("q", "z"), b"not zlib at all")), "undecodable"),
    ("final-map-as-list", "final", mutate(FINAL, setitem(("q",), [0.5] * 35)), "schema"),
    ("final-shape-of-3", "final", mutate(FINAL, setitem(("q", "sh"), [7, 5, 1])), "schema"),
    ("final-zero-shape", "final", mutate(FINAL, setitem(("q", "sh"), [0, 5])), "schema"),
    ("final-huge-shape", "final", mutate(FINAL, setitem(("q", "sh"), [1 << 20, 1 << 20])), "oversize"),
    ("final-bad-counts-map", "final", mutate(FINAL, setitem(("bad",), [1, 2])), "schema"),
    ("final-bad-count-value", "final", mutate(FINAL, setitem(("bad", "obs/stale"), "many")), "schema"),
    ("final-stat-string", "final", mutate(FINAL, setitem(("st", "p"), "fast")), "schema"),
    ("final-nan-in-map", "final",
     mutate(FINAL, setitem(("q", "z"), zlib.compress(np.full((7, 5), np.nan).astype("<f8").tobytes()))), "nonfinite"),
    ("final-nan-stat", "final", mutate(FINAL, setitem(("st", "p"), NAN)), "nonfinite"),
    ("radio-nan-sent-time", "radio", mutate(RADIO, setitem(("w",), NAN)), "nonfinite"),
]
for name, x in [("nan", NAN), ("+inf", INF), ("-inf", -INF)]:
    CASES += [
        (f"{name}-in-obs-pose", "obs", mutate(OBS, setitem(("p", 2), x)), "nonfinite"),
        (f"{name}-in-radio-pose", "radio", mutate(RADIO, setitem(("p", 3), x)), "nonfinite"),
        (f"{name}-in-float32-radio-pose", "radio",
         mutate(OWN_RADIO, setitem(("p",), np.array([1.0, 2.0, x, 4.0], "<f4").tobytes())), "nonfinite"),
        (f"{name}-in-record-pose", "radio", mutate(RADIO, _poisoned_record(0, 0, x)), "nonfinite"),
        (f"{name}-in-float32-record", "radio", mutate(OWN_RADIO, _poisoned_record(0, 2, x)), "nonfinite"),
        (f"{name}-in-obs-gimbal", "obs", mutate(OBS, setitem(("g", 1), x)), "nonfinite"),
        (f"{name}-in-obs-detection", "obs", mutate(OBS, setitem(("d", 1, 0), x)), "nonfinite"),
        (f"{name}-in-record-detection", "radio", mutate(RADIO, _poisoned_record(1, 11, x)), "nonfinite"),
        (f"{name}-in-track", "cmd", mutate(CMD, setitem(("r", "t", 1, 3), x)), "nonfinite"),
        (f"{name}-in-command", "cmd", mutate(CMD, setitem(("c", 1), x)), "nonfinite"),
        (f"{name}-in-entropy", "cmd", mutate(CMD, setitem(("r", "e"), x)), "nonfinite"),
        (f"{name}-in-final-map", "final", mutate(FINAL, lambda m, x=x: m["q"].update(z=_poisoned_map(m["q"]["z"], x))),
         "nonfinite"),
    ]


@pytest.mark.parametrize("name,kind,payload,cause", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_refused_with_its_cause(name: str, kind: str, payload: bytes, cause: str) -> None:
    with pytest.raises(wire.WireError) as err:
        wire.decode(kind, payload)
    assert err.value.cause == cause, err.value.detail
    assert isinstance(err.value, ValueError) and str(err.value).startswith(f"{cause}: ")


def test_the_table_covers_every_cause_and_kind() -> None:
    assert {c[3] for c in CASES} == {"undecodable", "version", "schema", "nonfinite", "oversize"}
    assert {c[1] for c in CASES} == set(VALID)


def test_a_brains_bundle_travels_small_and_whole() -> None:
    """Its own float32-exact record in a float32 block, its pose left out
    (taken from that record), its mode as a number: and still bit for bit."""
    b = own_radio_bundle()
    payload = wire.encode_radio(b)
    m = msgpack.unpackb(payload, raw=False)
    assert "p" not in m and "w" not in m and m["m"] == 2
    assert len(m["r"][0]) == 4 and len(m["r"][0][3]) == 4 * (6 + 2 * 2)  # float32
    assert len(m["r"][1]) == 5 and len(m["r"][1][3]) == 8 * (6 + 2 * 3)  # not float32-exact: float64
    got, sent = wire.decode("radio", payload)
    assert sent == 0.0 and got.mode == "target_tracking" and got.digest == b.digest
    assert_pose(got.pose, b.pose)
    for mine, theirs in zip(got.records, b.records, strict=True):
        assert_pose(mine.pose, theirs.pose)
        assert_gimbal(mine.gimbal, theirs.gimbal)
        assert_detections(mine.detections, theirs.detections)
    own_only = RadioBundle(b.sender, b.step, b.pose, b.mode, b.records[:1], b.digest)
    assert len(wire.encode_radio(own_only)) < 100  # was 180 with float64 numbers, the pose twice and text keys


@pytest.mark.parametrize("n_det", [0, 1, 40])
def test_the_replay_size_estimate_bounds_the_wire_size(n_det: int) -> None:
    from agents.fusion.sizes import bundle_size
    from swarm.protocol.records import own_record

    recs = [own_record(f"uav-{i}", 300 + i, Pose(*RNG.uniform(0, 2000, 4)), Gimbal(*RNG.uniform(-1, 1, 2)),
                       RNG.uniform(0, 2000, (n_det, 2))) for i in range(3)]
    for b in (RadioBundle("uav-0", 300, recs[0].pose, "global_search", tuple(recs), (("uav-1", 299), ("uav-2", 70000))),
              RadioBundle("uav-9", 301, recs[2].pose, "global_search", tuple(recs[1:]))):
        n = len(wire.encode_radio(b))
        assert n <= bundle_size(b) <= n + 8 + 9 * len(b.records) + 4 * len(b.digest)


def test_a_pose_alone_travels_as_float32_when_exact() -> None:
    from swarm.protocol.records import own_record

    own = own_record("uav-1", 12, Pose(1234.5678, 987.654321, 150.0, 0.1 + 0.2), Gimbal(0.0, 0.0), detections(0))
    alone = RadioBundle("uav-1", 12, own.pose, "global_search", ())
    payload = wire.encode_radio(alone)
    assert isinstance(msgpack.unpackb(payload)["p"], bytes) and len(payload) < 50
    assert_pose(wire.decode("radio", payload)[0].pose, own.pose)


def test_a_mode_travels_as_its_number_and_is_read_by_name_too() -> None:
    payload = wire.encode_radio(radio_bundle())
    assert msgpack.unpackb(payload)["m"] == MODES.index("global_search")
    by_name = mutate(payload, setitem(("m",), "target_tracking"))
    assert wire.decode("radio", by_name)[0].mode == "target_tracking"


@pytest.mark.parametrize("mode", ["landing", 7, -1, True])
def test_a_mode_outside_the_vocabulary_is_refused(mode: object) -> None:
    with pytest.raises(wire.WireError, match="mode") as err:
        wire.decode("radio", mutate(wire.encode_radio(radio_bundle()), setitem(("m",), mode)))
    assert err.value.cause == "schema"


def test_the_mutations_start_from_valid_messages() -> None:
    """The table's messages are bad because of the one change each makes."""
    wire.decode("radio", OWN_RADIO)
    for kind, payload in VALID.items():
        wire.decode(kind, payload)
        wire.decode(kind, mutate(payload, lambda m: None))


def padded(kind: str, size: int) -> bytes:
    """A valid message of ``kind`` grown to exactly ``size`` bytes by an extra field
    the decoder ignores."""
    base, n = VALID[kind], size - len(VALID[kind])
    while len(payload := mutate(base, setitem(("pad",), b"\x00" * n))) != size:
        n -= len(payload) - size
    return payload


@pytest.mark.parametrize("kind", ["obs", "cmd", "radio", "ctl", "progress"])
def test_a_10_mb_payload_is_oversize_without_being_unpacked(kind: str, monkeypatch: pytest.MonkeyPatch) -> None:
    payload = padded(kind, 10 * 1024 * 1024)
    calls: list[int] = []
    real_unpackb = msgpack.unpackb
    monkeypatch.setattr(wire.msgpack, "unpackb", lambda *a, **kw: calls.append(1) or real_unpackb(*a, **kw))
    t0 = time.perf_counter()
    with pytest.raises(wire.WireError) as err:
        wire.decode(kind, payload)
    elapsed = time.perf_counter() - t0
    assert err.value.cause == "oversize"
    assert calls == []
    assert elapsed < 0.1  # a length check, not a parse (generous: it takes microseconds)


@pytest.mark.parametrize("kind,limit", [("radio", wire.MAX_BYTES), ("final", wire.MAX_FINAL_BYTES)])
def test_the_size_limit_is_inclusive(kind: str, limit: int) -> None:
    at_limit = padded(kind, limit)
    assert len(at_limit) == limit
    wire.decode(kind, at_limit)
    over = padded(kind, limit + 1)
    with pytest.raises(wire.WireError) as err:
        wire.decode(kind, over)
    assert err.value.cause == "oversize"


def test_random_bytes_never_escape_as_another_exception() -> None:
    """Whatever the bytes, decode returns a value or raises WireError."""
    rng = np.random.default_rng(7)
    causes: set[str] = set()
    for i in range(3000):
        kind = list(VALID)[i % len(VALID)]
        payload = rng.bytes(int(rng.integers(0, 64)))
        try:
            wire.decode(kind, payload)
        except wire.WireError as e:
            causes.add(e.cause)
    assert "undecodable" in causes


def test_flipped_bytes_of_valid_messages_never_escape_as_another_exception() -> None:
    rng = np.random.default_rng(8)
    for kind, payload in VALID.items():
        for _ in range(400):
            b = bytearray(payload)
            for pos in rng.integers(0, len(b), int(rng.integers(1, 4))):
                b[pos] = int(rng.integers(0, 256))
            try:
                wire.decode(kind, bytes(b))
            except wire.WireError:
                pass


def test_an_infinite_bad_input_count_in_a_final_is_schema() -> None:
    with pytest.raises(wire.WireError) as err:
        wire.decode("final", mutate(FINAL, setitem(("bad", "obs/stale"), INF)))
    assert err.value.cause == "schema"


def test_the_finite_check_is_on_values_not_on_their_spelling() -> None:
    """Huge but finite values are fine; only NaN and infinities are nonfinite."""
    p = Pose(1.7976931348623157e308, -1.7976931348623157e308, 5e-324, -0.0)
    got = wire.decode("obs", wire.encode_obs(ObsMessage("u", 0, p, Gimbal(0.0, 0.0), np.zeros((0, 2)), ())))
    assert_pose(got.pose, p)
    assert math.isfinite(got.pose.x_m)


def test_a_bundle_with_a_digest_and_map_cells_round_trips() -> None:
    cells = MapCells((76, 128), np.array([0, 5, 9727], dtype=np.int64), np.array([-13.8, 0.1 + 0.2, 2.5]))
    b = RadioBundle("uav-1", 9, Pose(1.0, 2.0, 150.0, 0.5), "global_search", (), (("uav-1", 9), ("uav-2", -1)), cells)
    got, _ = wire.decode("radio", wire.encode_radio(b, 1.5))
    assert got.digest == b.digest
    assert got.cells is not None and got.cells.shape == (76, 128)
    assert np.array_equal(got.cells.index, cells.index) and got.cells.log_odds.tobytes() == cells.log_odds.tobytes()


def test_cells_outside_the_map_are_refused() -> None:
    cells = MapCells((2, 2), np.array([4], dtype=np.int64), np.array([1.0]))
    b = RadioBundle("uav-1", 9, Pose(1.0, 2.0, 150.0, 0.5), "global_search", (), (), cells)
    with pytest.raises(wire.WireError) as err:
        wire.decode("radio", wire.encode_radio(b))
    assert err.value.cause == "schema"


def test_a_report_carries_its_map_on_metric_steps() -> None:
    q = np.full((76, 128), 0.5)
    q[3, 4] = 0.1 + 0.2
    report = AgentReport("uav-1", 10, "global_search", (), "00000000", 1.0, 412, (100, 200, 30, 0), q)
    got = wire.decode("cmd", wire.encode_cmd(CmdMessage(Command("uav-1", 10, 0.0, 0.0, 0.0), report)))
    assert got.report.radio_bytes == 412 and got.report.radio_kinds == (100, 200, 30, 0) and got.report.q is not None
    assert got.report.q.tobytes() == q.tobytes()


@pytest.mark.parametrize(
    ("dg", "detail"),
    [
        ([["uav-2", 3], ["uav-1", 4]], "not strictly increasing"),
        ([["uav-1", 3], ["uav-1", 4]], "not strictly increasing"),
        ([["uav-1", 3.0]], "seq"),
        ([["uav-1", True]], "seq"),
        ([["uav-1", -2]], "seq"),
        ([["uav-1", 1 << 63]], "seq"),
        ([["", 3]], "origin"),
        ([[7, 3]], "origin"),
        ([["uav-1", 3, 4]], "list of 2"),
        (["uav-1"], "list of 2"),
    ],
)
def test_a_digest_that_makes_no_sense_is_bad_input(dg: list, detail: str) -> None:
    """Origins out of order or repeated, a seq that is no integer >= -1 (or
    past int64), an origin that is no short string: a schema error naming it."""
    b = RadioBundle("uav-1", 9, Pose(1.0, 2.0, 150.0, 0.5), "global_search", (), (("uav-1", 9),))
    body = msgpack.unpackb(wire.encode_radio(b))
    body["dg"] = dg
    with pytest.raises(wire.WireError) as e:
        wire.decode("radio", msgpack.packb(body, use_bin_type=True))
    assert e.value.cause == "schema" and detail in e.value.detail


def _digest_or_error(pairs: list) -> tuple[tuple[str, ...], list[int]] | str:
    """What the Python checks make of a digest's entries: its columns, or the error."""
    try:
        d = wire._ddigest_checked(pairs)
    except wire.WireError as e:
        return str(e)
    return d.origins, d.seqs.tolist()


def _mutated_digest(rng: np.random.Generator) -> list:
    """A digest's msgpack entries, valid or broken in one of the ways a peer could."""
    names = sorted(f"uav-{i}" for i in rng.choice(200, size=int(rng.integers(1, 12)), replace=False))
    pairs: list = [[o, int(rng.integers(-1, 1000))] for o in names]
    i = int(rng.integers(len(pairs)))
    bad = int(rng.integers(12))
    broken = [
        None, None, None,  # valid
        lambda: pairs[i].__setitem__(1, float(pairs[i][1])),
        lambda: pairs[i].__setitem__(1, True),
        lambda: pairs[i].__setitem__(1, -2),
        lambda: pairs[i].__setitem__(1, [1 << 63, (1 << 63) - 1][int(rng.integers(2))]),
        lambda: pairs[i].__setitem__(0, ["", "x" * 128, "x" * 129, 7][int(rng.integers(4))]),
        lambda: pairs.__setitem__(i, pairs[i] + [1]),
        lambda: pairs.__setitem__(i, tuple(pairs[i])),
        lambda: pairs.insert(i, list(pairs[i])),  # repeated
        lambda: pairs.reverse(),  # out of order (when there are two or more)
    ][bad]
    if broken is not None:
        broken()
    return pairs


@pytest.mark.skipif(wire._wirec is None, reason="the compiled decoder pass is not built (no C compiler)")
def test_the_compiled_digest_pass_accepts_exactly_what_the_python_checks_do() -> None:
    """On 3000 digests, valid and broken: the compiled pass accepts those the
    Python checks accept, with the same columns (reusing a known origin's
    string where equal), refuses the others, and decode raises the Python
    checks' error for those."""
    rng = np.random.default_rng(11)
    accepted = refused = 0
    for _ in range(3000):
        pairs = _mutated_digest(rng)
        want = _digest_or_error(pairs)
        known = tuple(sorted({p[0] for p in pairs if isinstance(p, (list, tuple)) and p and isinstance(p[0], str)}))
        got = wire._wirec.digest_columns(pairs, known)
        if isinstance(want, str):
            assert got is None, (pairs, want)
            with pytest.raises(wire.WireError) as e:
                wire._ddigest(pairs)
            assert str(e.value) == want
            refused += 1
            continue
        assert got is not None, pairs
        origins, seqs, top = got
        assert origins == want[0] and np.frombuffer(seqs, dtype=np.int64).tolist() == want[1] and top == max(want[1])
        assert origins is known  # the same names as the known ones, in order: their tuple
        assert wire._ddigest(pairs) == wire._ddigest_checked(pairs)
        assert wire._ddigest(pairs).top == wire._ddigest_checked(pairs).top == max(want[1])  # given, and computed
        accepted += 1
    assert accepted > 500 and refused > 1500


@pytest.mark.skipif(wire._wirec is None, reason="the compiled decoder pass is not built (no C compiler)")
def test_a_digest_naming_the_origins_met_last_reuses_their_tuple() -> None:
    """The usual case, a swarm's ids in order again: the decoded digest's origins are the same tuple object."""
    first = wire._ddigest([["uav-1", 3], ["uav-2", 4]])
    again = wire._ddigest([["uav-1", 5], ["uav-2", 6]])
    assert again.origins is first.origins and again.seqs.tolist() == [5, 6] and not again.seqs.flags.writeable
    other = wire._ddigest([["uav-1", 5], ["uav-3", 6]])
    assert other.origins == ("uav-1", "uav-3") and other.origins[0] is first.origins[0]
