"""The live view (``swarm run --live``): a real Foxglove WebSocket client
receives the run's scene, state and maps while it runs, in process and over
Zenoh (where a viewer process serves what the world publishes), and every
message it gets is, byte for byte, the message the run's recording holds at
the same mission time; watching changes none of the run's bits."""

from __future__ import annotations

import asyncio
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from foxglove_ws import Received, collect
from mcap.reader import make_reader

from swarm.bus.base import Sample
from swarm.bus.memory import MemoryBus
from swarm.cli import main
from swarm.config import loader as scn
from swarm.drivers.live import Pacer
from swarm.drivers.runtime.launcher import free_port
from swarm.drivers.runtime.viewer_proc import Viewer
from swarm.outputs import recording as names
from swarm.outputs.live import LiveServer
from swarm.protocol import checks, keys, view
from swarm.protocol.frame import Frame
from swarm.protocol.wire import WireError

SHORT = ["--set", "mission.duration_s=30", "--set", "metrics.every_steps=5"]  # 100 steps, a map every 1.5 s
WANT = {names.TOPIC_AREAS: 1, names.TOPIC_SCENE: 5, names.TOPIC_STATE: 5, names.map_topic("uav-1"): 3,
        names.map_topic("uav-2"): 3}
LIVENESS_S = 120.0  # the client's wait for all of WANT (the run itself takes about 8 s at --pace 4)


def _recorded(path: Path) -> dict[str, dict[int, bytes]]:
    """topic -> log time -> payload, as the recording holds them."""
    out: dict[str, dict[int, bytes]] = {}
    with open(path, "rb") as fh:
        for _schema, channel, message in make_reader(fh).iter_messages():
            out.setdefault(channel.topic, {})[message.log_time] = message.data
    return out


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("live") / "ref"
    assert main(["run", "--runner", "inproc", "--out", str(out), *SHORT]) == 0
    return out


def _watch(runner: str, mode: str, out: Path) -> Received:
    port = free_port()
    how = ["--pace", "4"] if mode == "lockstep" else ["--mode", "realtime", "--set", "mission.duration_s=12"]
    cmd = [sys.executable, "-m", "swarm.cli", "run", "--runner", runner, "--out", str(out), "--live", str(port),
           *SHORT, *how]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        got = asyncio.run(collect(f"ws://127.0.0.1:{port}", WANT, LIVENESS_S))
        _, err = proc.communicate(timeout=LIVENESS_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err.decode()[-2000:]
    return got


@pytest.mark.parametrize(("runner", "mode"), [("inproc", "lockstep"), ("zenoh", "lockstep"), ("zenoh", "realtime")])
def test_a_websocket_client_sees_what_the_recording_holds(runner: str, mode: str, reference: Path, tmp_path: Path) -> None:
    got = _watch(runner, mode, tmp_path / "run")
    assert {names.TOPIC_SCENE, names.TOPIC_STATE, names.TOPIC_EVENTS, names.TOPIC_AREAS} <= set(got.channels)
    assert got.channels[names.TOPIC_SCENE]["schemaName"] == "foxglove.SceneUpdate"
    assert got.channels[names.map_topic("uav-1")]["schemaName"] == "foxglove.Grid"
    assert names.exact_topic("uav-1") not in got.channels  # the exact grids are the recording's only
    recorded = _recorded(tmp_path / "run" / names.RECORDING)
    for topic in (names.TOPIC_SCENE, names.TOPIC_STATE, names.map_topic("uav-1"), names.map_topic("uav-2")):
        for t_ns, payload in got.messages[topic]:
            assert recorded[topic][t_ns] == payload, (topic, t_ns)
    assert got.messages[names.TOPIC_AREAS][0][1] == recorded[names.TOPIC_AREAS][0]  # sent again to a late viewer
    scene = got.decoded(names.TOPIC_SCENE)[-1][1]
    assert [e.id for e in scene.entities][:3] == ["uav-1", "uav-2", "targets"]
    t_ns, grid = got.decoded(names.map_topic("uav-1"))[-1]
    assert t_ns % (5 * 300_000_000) == 0 and (grid.column_count, len(grid.data)) == (128, 76 * 128)
    if mode == "realtime":  # a run of the wall clock: its own bits
        return
    # watching changed nothing: the run's timeline and recording are the unwatched run's
    assert (tmp_path / "run" / "timeline.jsonl").read_bytes() == (reference / "timeline.jsonl").read_bytes()
    if runner == "inproc":
        assert (tmp_path / "run" / names.RECORDING).read_bytes() == (reference / names.RECORDING).read_bytes()
    else:
        log = (tmp_path / "run" / "logs" / "viewer.log").read_text()
        assert "the world is gone: the run is over" in log and "bad input" not in log


def _frame(sc_uavs: tuple[str, ...] = ("uav-1", "uav-2"), step: int = 3, shape: tuple[int, int] = (76, 128)) -> Frame:
    rng = np.random.default_rng(7)
    return Frame(
        step=step, t_s=step * 0.3, uavs={u: (100.0 + i, 200.0, 0.5) for i, u in enumerate(sc_uavs)},
        footprints={u: [(1.0, 2.0), (3.0, 4.0), (5.0, 1.0)] for u in sc_uavs},
        gimbals={u: (0.1, 0.7) for u in sc_uavs}, target_xy=np.array([[10.0, 20.0], [30.0, 40.0]]),
        tracks={sc_uavs[0]: (("uav-1:t0", 11.0, 21.0, 4.5),)}, modes={u: "global_search" for u in sc_uavs},
        detected={sc_uavs[0]: ("t1",)}, radio_bytes={u: 120 for u in sc_uavs}, events=("uav-1 detects t1 at 0.9 s",),
        maps={sc_uavs[0]: rng.random(shape)}, radio_bytes_total={u: 360 for u in sc_uavs},
    )


def test_a_view_message_carries_a_frame_to_the_byte_grid() -> None:
    facts = checks.RunFacts.of(scn.load(None))
    f = _frame()
    back = view.decode_frame(view.encode_frame(f), facts)
    for name in ("step", "t_s", "uavs", "footprints", "gimbals", "tracks", "modes", "detected", "radio_bytes", "events",
                 "radio_bytes_total"):
        assert getattr(back, name) == getattr(f, name), name
    assert np.array_equal(back.target_xy, f.target_xy)
    q, shown = f.maps["uav-1"], back.maps["uav-1"]
    assert np.array_equal(np.rint(shown * 255), np.rint(q * 255)) and np.abs(shown - q).max() <= 0.5 / 255


@pytest.mark.parametrize(("bad", "cause"), [
    (b"\xc1 not msgpack", "undecodable"),
    (view.encode_frame(_frame(("uav-1", "uav-9"))), "stranger"),
    (view.encode_frame(_frame(shape=(3, 3))), "shape"),
    (view.encode_frame(_frame(step=10**6)), "ahead"),
])
def test_a_bad_view_message_is_refused_with_its_cause(bad: bytes, cause: str) -> None:
    with pytest.raises(WireError) as e:
        view.decode_frame(bad, checks.RunFacts.of(scn.load(None)))
    assert e.value.cause == cause


async def test_the_viewer_counts_and_drops_bad_frames_and_shows_good_ones() -> None:
    sc = scn.load(None)
    bus = MemoryBus()
    server = LiveServer(sc, port=0)
    try:
        viewer = Viewer(sc, "r1", bus, server, watch_launcher=False)
        key = keys.view("r1")
        for payload in (b"junk", view.encode_frame(_frame(("uav-1", "uav-9"))), view.encode_frame(_frame()),
                        view.encode_frame(_frame()), view.encode_frame(_frame(step=2)), view.encode_frame(_frame(step=4))):
            viewer.show(Sample(key, payload))
        assert server.frames == 2 and viewer.last_step == 4
        assert viewer.bad.counts == {"view/undecodable": 1, "view/stranger": 1, "view/stale": 2}
    finally:
        server.close()
        await bus.aclose()


def test_the_pacer_holds_steps_to_the_wall_clock() -> None:
    pacer = Pacer(0.3, 2.0)  # 0.15 s a step
    assert pacer.delay_s(10, 100.0) == 0.0  # the first step paced starts the clock
    assert pacer.delay_s(11, 100.05) == pytest.approx(0.10)
    assert pacer.delay_s(12, 100.5) == 0.0  # late: no wait, and no drift after it
    assert pacer.delay_s(14, 100.5) == pytest.approx(0.1)
    assert Pacer(0.3, None).delay_s(5, 1.0) == 0.0 and Pacer(0.3, 0.0).delay_s(5, 1.0) == 0.0


@pytest.mark.parametrize("args", [["--runner", "inproc", "--live", "PORT"], ["--mode", "realtime", "--pace", "2"],
                                  ["--secure", "--live", "0"]])
def test_a_live_view_that_cannot_be_is_refused_before_the_run(args: list[str], tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = str(taken.getsockname()[1])
        argv = ["run", "--out", str(tmp_path / "run"), *[port if a == "PORT" else a for a in args]]
        assert main(argv) == 2
    err = capsys.readouterr().err
    flag = "--live" if "--live" in args else "--pace"
    assert flag in err and not (tmp_path / "run" / "summary.json").exists()


async def test_a_viewer_that_cannot_serve_leaves_the_run_going(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """Past the preflight (the port taken by someone since): the viewer
    process fails, the run goes on without its live view, and says so."""
    import socket

    from swarm.drivers.live import LiveSpec
    from swarm.drivers.runtime.launcher import open_swarm

    sc = scn.load(None, ["mission.duration_s=6"])
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        async with open_swarm(sc, tmp_path, "lockstep", view=LiveSpec(taken.getsockname()[1])) as live:
            await live.wait_finished(120)
            summary = live.summary()
    assert summary["steps"] == sc.mission.steps
    assert "cannot serve on 127.0.0.1" in (tmp_path / "logs" / "viewer.log").read_text()
    assert any("the live viewer exited with status 2" in r.getMessage() for r in caplog.records)
