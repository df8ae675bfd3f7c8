"""Well-formed messages that cannot be true in the run, on the keys of a live
run of real processes (the boundary's semantic checks, swarm.protocol.checks):
a step far ahead, a map of the wrong shape, a sender or origin not in the
run, a pose off the map, a replayed bundle. Each is counted per kind and
cause, logged once, raises nothing, and changes nothing: the run's timeline
and summary equal a clean run's (the same scheme as tests/test_bad_input.py)."""

from __future__ import annotations

import asyncio
import dataclasses
from collections import Counter
from pathlib import Path

import helpers_runtime as h
import numpy as np
import pytest

from swarm.bus.base import Overflow
from swarm.bus.zenoh_bus import ZenohBus, make_config
from swarm.config import loader as scn
from swarm.config.types import Scenario
from swarm.drivers.runtime.launcher import open_swarm
from swarm.protocol import keys, wire
from swarm.protocol.messages import CtlMessage, ObsMessage
from swarm.protocol.records import Gimbal, MapCells, Pose

OVERRIDES = ["mission.duration_s=180"]
STEPS = 600
ROUNDS_AT = (5, 9, 13)
R = len(ROUNDS_AT)
AGENTS = ["uav-1", "uav-2"]
AHEAD = 20  # within the checks' window: only the nonsense inside each message makes it bad
FAR = 2**40
EXPECTED = {
    "world": {"cmd/ahead": R, "final/shape": R, "ctl/ahead": R},
    "uav-1": {"obs/ahead": R, "obs/outside": R, "ctl/ahead": R},
    "uav-2": {"radio/ahead": R, "radio/stranger": R, "radio/shape": R, "radio/replayed": R, "ctl/ahead": R},
}


def _expected(process: str) -> Counter[str]:
    return Counter({k: n for k, n in EXPECTED[process].items() if n})


def _inject_round(inj: h.Injector, step: int, heard: list[bytes]) -> None:
    obs = ObsMessage("uav-1", FAR, Pose(900.0, 800.0, 150.0, 0.2), Gimbal(0.0, 0.3), np.zeros((0, 2)), tuple(AGENTS))
    inj.send("obs", "uav-1", wire.encode_obs(obs), "ahead")
    off = dataclasses.replace(obs, step=step + AHEAD, pose=Pose(9e4, 800.0, 150.0, 0.2))
    inj.send("obs", "uav-1", wire.encode_obs(off), "outside")
    bundle = h.radio_bundle("uav-1", step + AHEAD)
    inj.send("radio", "uav-1", wire.encode_radio(dataclasses.replace(bundle, step=FAR), 1.0), "ahead")
    stranger = dataclasses.replace(bundle, records=(dataclasses.replace(bundle.records[0], origin="intruder"),))
    inj.send("radio", "uav-1", wire.encode_radio(stranger, 1.0), "stranger")
    cells = dataclasses.replace(bundle, cells=MapCells((3, 3), np.array([0, 4]), np.array([2.0, -1.0])))
    inj.send("radio", "uav-1", wire.encode_radio(cells, 1.0), "shape")
    inj.send("radio", "uav-1", heard[0], "replayed")  # uav-1's own bundle of an early step, heard and put again
    inj.send("cmd", "uav-1", wire.encode_cmd(h.cmd_message("uav-1", FAR)), "ahead")
    inj.send("final", "uav-1", wire.encode_final(h.final_message("uav-1", step)), "shape")  # a 4 x 4 map
    inj.send("ctl", None, wire.encode_ctl(CtlMessage("stop", FAR, "done")), "ahead")


def _real_bundle(payload: bytes, step: int) -> bool:
    """One of uav-1's own bundles (not a greeting, nor one of ours: the tap hears our puts too)."""
    got = wire.decode("radio", payload)
    return isinstance(got, tuple) and got[0].step <= step


async def _run(sc: Scenario, out: Path, dirty: bool) -> h.Injector | None:
    async with open_swarm(sc, out, "lockstep") as live:
        if not dirty:
            await live.wait_finished(120)
            return None
        bus = ZenohBus.open(make_config("client", connect=[live.endpoint]))
        try:
            tap = bus.subscribe(keys.radio(live.run_id, "uav-1"), 4096, Overflow.DROP_NEWEST)
            inj = h.Injector(bus, live.run_id, AGENTS)
            heard: list[bytes] = []  # uav-1's bundles as the tap heard them, the earliest first
            for at in ROUNDS_AT:
                progress = await live.wait_until(lambda p, at=at: p["step"] >= at, timeout_s=90)
                heard += [s.payload for s in tap.drain() if _real_bundle(s.payload, progress["step"])]
                deadline = asyncio.get_running_loop().time() + 60
                while not heard:  # the tap was declared after the run began: wait for its first bundle
                    assert asyncio.get_running_loop().time() < deadline, "the tap heard no bundle of uav-1"
                    await asyncio.sleep(0.01)
                    heard += [s.payload for s in tap.drain() if _real_bundle(s.payload, progress["step"])]
                _inject_round(inj, progress["step"], heard)
            await live.wait_finished(120)
        finally:
            await bus.aclose()
        return inj


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, h.Injector]:
    root = tmp_path_factory.mktemp("nonsense")
    sc = scn.load(None, OVERRIDES)
    assert sc.mission.steps == STEPS
    asyncio.run(_run(sc, root / "clean", dirty=False))
    inj = asyncio.run(_run(sc, root / "dirty", dirty=True))
    assert inj is not None
    return root / "clean", root / "dirty", inj


def test_each_process_counted_what_it_was_sent(runs: tuple[Path, Path, h.Injector]) -> None:
    _, dirty, inj = runs
    assert {p: Counter(c) for p, c in inj.expected.items()} == {p: _expected(p) for p in EXPECTED}
    total: Counter[str] = Counter()
    for p in EXPECTED:
        total.update(_expected(p))
    assert h.summary(dirty)["bad_input"] == dict(total)


def test_nonsense_changes_nothing(runs: tuple[Path, Path, h.Injector]) -> None:
    clean, dirty, _ = runs
    assert h.timeline(dirty) == h.timeline(clean)
    got, ref = h.summary(dirty), h.summary(clean)
    assert h.comparable(got) == h.comparable(ref) and got["steps"] == STEPS and not got["interrupted"]


def test_each_process_logs_each_cause_once_and_raises_nothing(runs: tuple[Path, Path, h.Injector]) -> None:
    _, dirty, _ = runs
    logs = h.logs(dirty)
    for name in EXPECTED:
        assert h.dropped_warnings(logs[name]) == Counter(dict.fromkeys(_expected(name), 1)), name
        assert "Traceback" not in logs[name] and " ERROR " not in logs[name], name
