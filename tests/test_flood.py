"""A flood of well-formed messages on the keys of a live run of real
processes over a real Zenoh router: 20,000 on uav-1's observation key, on
uav-1's radio key and on uav-1's command key, put as fast as one session
can, while the run steps. Copies of uav-1's real messages of an early step
(replays) and messages of a step far ahead, alternately. The admission gates
(swarm.drivers.runtime.admission) refuse them before queuing beyond a
budget a step, so the real messages still get through: the run completes,
its timeline and summary equal a clean run's, and its bad input counts
every flooded message, once, as a flood or with the cause the boundary
gave it."""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import time
from collections import Counter
from pathlib import Path
from typing import Any

import helpers_runtime as h
import pytest

from swarm.bus.base import Overflow, Subscription
from swarm.bus.zenoh_bus import ZenohBus, make_config
from swarm.config import loader as scn
from swarm.config.types import Scenario
from swarm.drivers.runtime.launcher import LiveSwarm, open_swarm
from swarm.protocol import keys, wire

log = logging.getLogger(__name__)
OVERRIDES = ["mission.duration_s=180"]
STEPS = 600
FLOOD = 20_000
FLOOD_AT = 10  # the step after which the flood begins
FAR = 2**40
WAIT_S = 120.0  # liveness bounds for a loaded 2-core machine, never timing assertions
# per flooded key: who receives it, and the causes it may be counted with
FLOODED = {"obs": ("uav-1", {"obs/flood", "obs/stale", "obs/ahead"}),
           "radio": ("uav-2", {"radio/flood", "radio/replayed", "radio/ahead"}),
           "cmd": ("world", {"cmd/flood", "cmd/stale", "cmd/ahead"})}


def _step_of(kind: str, payload: bytes) -> int | None:
    """The step of a real message of uav-1 (None for a greeting)."""
    msg: Any = wire.decode(kind, payload)  # type: ignore[arg-type]
    if kind == "obs":
        return int(msg.step)
    if kind == "cmd":
        return int(msg.command.step)
    return int(msg[0].step) if isinstance(msg, tuple) else None


async def _tap(live: LiveSwarm) -> dict[str, bytes]:
    """One real message of uav-1 on each flooded key, the earliest heard."""
    bus = ZenohBus.open(make_config("client", connect=[live.endpoint]))
    try:
        taps: dict[str, Subscription] = {
            "obs": bus.subscribe(keys.obs(live.run_id, "uav-1"), 4096, Overflow.DROP_NEWEST),
            "radio": bus.subscribe(keys.radio(live.run_id, "uav-1"), 4096, Overflow.DROP_NEWEST),
            "cmd": bus.subscribe(keys.cmd(live.run_id, "uav-1"), 4096, Overflow.DROP_NEWEST),
        }
        heard: dict[str, tuple[int, bytes]] = {}
        deadline = asyncio.get_running_loop().time() + WAIT_S
        while len(heard) < len(taps):  # the taps were declared after the run began: wait for a message on each
            assert asyncio.get_running_loop().time() < deadline, f"the taps heard only {sorted(heard)}"
            await asyncio.sleep(0.01)
            for kind, sub in taps.items():
                for s in sub.drain():
                    step = _step_of(kind, s.payload)
                    if step is not None and (kind not in heard or step < heard[kind][0]):
                        heard[kind] = (step, s.payload)
    finally:
        await bus.aclose()
    newest = max(step for step, _ in heard.values())
    await live.wait_until(lambda p: p["step"] >= newest + 2, timeout_s=WAIT_S)  # every copy is of a step past
    return {kind: payload for kind, (_, payload) in heard.items()}


def _far(kind: str, payload: bytes) -> bytes:
    """The same message, of a step far ahead (well-formed: the checks refuse it as "ahead")."""
    if kind == "obs":
        return wire.encode_obs(dataclasses.replace(wire.decode("obs", payload), step=FAR))
    if kind == "cmd":
        msg = wire.decode("cmd", payload)
        return wire.encode_cmd(dataclasses.replace(msg, command=dataclasses.replace(msg.command, step=FAR)))
    got = wire.decode("radio", payload)
    assert isinstance(got, tuple)
    return wire.encode_radio(dataclasses.replace(got[0], step=FAR), got[1])


def _flood(bus: ZenohBus, run_id: str, real: dict[str, bytes]) -> float:
    """FLOOD messages on each of uav-1's keys, interleaved, as fast as the session takes them; the seconds it took."""
    key = {"obs": keys.obs(run_id, "uav-1"), "radio": keys.radio(run_id, "uav-1"), "cmd": keys.cmd(run_id, "uav-1")}
    payloads = {kind: (p, _far(kind, p)) for kind, p in real.items()}
    t0 = time.perf_counter()
    for i in range(FLOOD):
        for kind, pair in payloads.items():
            bus.put(key[kind], pair[i % 2])
    return time.perf_counter() - t0


async def _run(sc: Scenario, out: Path, dirty: bool, per_process: int = 1) -> dict[str, float]:
    async with open_swarm(sc, out, "lockstep", agents_per_process=per_process) as live:
        facts: dict[str, float] = {}
        if dirty:
            await live.wait_until(lambda p: p["step"] >= FLOOD_AT, timeout_s=WAIT_S)
            real = await _tap(live)
            bus = ZenohBus.open(make_config("client", connect=[live.endpoint]))
            try:
                facts["flood_s"] = _flood(bus, live.run_id, real)
                facts["step_after"] = float(live.progress.get("step", -1))
                log.info("flooded 3 x %d messages in %.2f s", FLOOD, facts["flood_s"])
                await live.wait_finished(WAIT_S * 2)
            finally:
                await bus.aclose()
        else:
            await live.wait_finished(WAIT_S * 2)
        return facts


def _runs(root: Path, per_process: int) -> tuple[Path, Path, dict[str, float]]:
    sc = scn.load(None, OVERRIDES)
    assert sc.mission.steps == STEPS and sorted(u.id for u in sc.uavs) == ["uav-1", "uav-2"]
    asyncio.run(_run(sc, root / "clean", False, per_process))
    facts = asyncio.run(_run(sc, root / "dirty", True, per_process))
    return root / "clean", root / "dirty", facts


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, float]]:
    return _runs(tmp_path_factory.mktemp("flood"), 1)


def _assert_equal_runs(clean: Path, dirty: Path) -> None:
    got, ref = h.summary(dirty), h.summary(clean)
    assert got["steps"] == STEPS and not got["interrupted"] and got["died"] == []
    assert h.timeline(dirty) == h.timeline(clean)
    assert h.comparable(got) == h.comparable(ref)
    assert ref["bad_input"] == {}


def _assert_counted_once(dirty: Path, facts: dict[str, float]) -> None:
    bad = h.summary(dirty)["bad_input"]
    for kind, (_, causes) in FLOODED.items():
        mine = {name: n for name, n in bad.items() if name.startswith(f"{kind}/")}
        assert set(mine) <= causes, mine
        assert sum(mine.values()) == FLOOD, (kind, mine)  # refused before queuing, or admitted and dropped after decoding
        assert mine.get(f"{kind}/flood", 0) > FLOOD // 2, (kind, mine)  # most never reached a queue
    assert set(bad) <= set().union(*(c for _, c in FLOODED.values()))
    assert facts["step_after"] < STEPS, "the flood was over only after the run"


def test_the_flooded_run_equals_a_clean_one(runs: tuple[Path, Path, dict[str, float]]) -> None:
    clean, dirty, _ = runs
    _assert_equal_runs(clean, dirty)


def test_every_flooded_message_is_counted_once(runs: tuple[Path, Path, dict[str, float]]) -> None:
    _, dirty, facts = runs
    _assert_counted_once(dirty, facts)


def test_agents_hosted_in_one_process_are_flooded_as_if_alone(tmp_path: Path) -> None:
    """Two agents in one process share one gate per radio key (the radio hub): the same results and counts."""
    clean, dirty, facts = _runs(tmp_path, 2)
    _assert_equal_runs(clean, dirty)
    _assert_counted_once(dirty, facts)


def test_each_process_logs_each_cause_once_and_raises_nothing(runs: tuple[Path, Path, dict[str, float]]) -> None:
    _, dirty, _ = runs
    logs = h.logs(dirty)
    bad = h.summary(dirty)["bad_input"]
    for kind, (process, _) in FLOODED.items():
        said = h.dropped_warnings(logs[process])
        assert said == Counter(dict.fromkeys((n for n in bad if n.startswith(f"{kind}/")), 1)), (process, said)
    for name, text in logs.items():
        assert "Traceback" not in text and " ERROR " not in text, name
