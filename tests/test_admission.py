"""The admission gate (swarm.drivers.runtime.admission), alone and on the
in-memory bus: the first message of each step for a key's name is always
admitted, a flood of anything else is admitted only up to a budget a step,
and what it refuses is counted in the boundary's bad input as <kind>/flood."""

from __future__ import annotations

import asyncio
import dataclasses
import threading
import time
from pathlib import Path
from typing import Any

import helpers_runtime as h
import numpy as np

from swarm.bus.base import Overflow
from swarm.bus.memory import MemoryBus
from swarm.drivers.runtime.admission import EXTRAS_PER_STEP, GREETING_EVERY_S, QUEUE, WINDOW_STEPS, Gate, header
from swarm.drivers.runtime.common import BadInput
from swarm.protocol import keys, wire
from swarm.protocol.messages import Hello, ObsMessage
from swarm.protocol.records import Gimbal, Pose

RUN = "gate-test"
E = EXTRAS_PER_STEP


def _obs(uav: str, step: int) -> bytes:
    msg = ObsMessage(uav, step, Pose(900.0, 800.0, 150.0, 0.2), Gimbal(0.0, 0.3), np.zeros((0, 2)), ("uav-1", "uav-2"))
    return wire.encode_obs(msg)


def test_the_header_is_read_from_every_kind_with_a_step() -> None:
    assert header(_obs("uav-1", 7)) == ("obs", "uav-1", 7)
    assert header(wire.encode_radio(h.radio_bundle("uav-2", 12), 1.0)) == ("radio", "uav-2", 12)
    assert header(wire.encode_cmd(h.cmd_message("uav-1", 3))) == ("cmd", "uav-1", 3)
    assert header(wire.encode_hello(Hello("uav-2"))) == ("hello", "uav-2", None)
    assert header(b"\xc1 not msgpack") is None
    assert header(h.mutate(_obs("uav-1", 7), lambda m: m.update(v=99))) is None
    assert header(h.mutate(_obs("uav-1", 7), lambda m: m.update(s=-1))) is None


def test_the_first_of_each_step_passes_and_copies_only_up_to_the_budget() -> None:
    gate = Gate("obs", ["uav-1"])
    key = keys.obs(RUN, "uav-1")
    assert gate(key, _obs("uav-1", 0))
    copies = [gate(key, _obs("uav-1", 0)) for _ in range(1000)]
    assert copies == [True] * E + [False] * (1000 - E)
    assert gate(key, _obs("uav-1", 1)), "the real observation of the next step, after the flood"
    assert gate(key, _obs("uav-1", 0)), "a new step renews the budget"
    assert (gate.admitted, gate.refused) == (1 + E + 1 + 1, 1000 - E)


def test_far_steps_other_names_and_garbage_are_extras() -> None:
    gate = Gate("obs", ["uav-1"])
    key = keys.obs(RUN, "uav-1")
    extras = [_obs("uav-1", WINDOW_STEPS + 5), _obs("uav-2", 0), b"garbage", wire.encode_cmd(h.cmd_message("uav-1", 0))]
    assert all(gate(key, p) for p in extras)  # within the budget: the boundary counts each with its own cause
    assert gate.admitted == len(extras) and gate.refused == 0
    assert gate(key, _obs("uav-1", 0)), "none of them took step 0's slot"


def test_a_far_step_cannot_move_the_window() -> None:
    gate = Gate("obs", ["uav-1"], extras_per_step=0)
    key = keys.obs(RUN, "uav-1")
    assert not gate(key, _obs("uav-1", 2**40))
    assert [gate(key, _obs("uav-1", k)) for k in range(5)] == [True] * 5


def test_with_the_receivers_step_the_window_follows_it() -> None:
    """A UAV back after a long death (a restart) sends steps far from its last:
    the window is centred on the receiver's own step, and before the receiver's
    first step (it may be joining at any step) every step is a slot."""
    at = [-1]
    gate = Gate("radio", ["uav-2"], extras_per_step=0, now=lambda: at[0])
    key = keys.radio(RUN, "uav-2")
    bundle = lambda k: wire.encode_radio(h.radio_bundle("uav-2", k), 1.0)  # noqa: E731
    assert gate(key, bundle(700)), "before its first step the receiver takes any step"
    at[0] = 3
    assert gate(key, bundle(4)) and not gate(key, bundle(3 + WINDOW_STEPS + 1))
    at[0] = 900
    assert gate(key, bundle(901)), "far from the key's newest, near the receiver's own step"


def test_a_restarted_uavs_greeting_passes_again() -> None:
    gate = Gate("radio", ["uav-2"])
    key = keys.radio(RUN, "uav-2")
    hello = wire.encode_hello(Hello("uav-2"))
    assert gate(key, hello) and not gate(key, hello)
    time.sleep(GREETING_EVERY_S * 1.5)
    assert gate(key, hello)


def test_repeated_greetings_are_dropped_and_are_not_bad_input() -> None:
    gate = Gate("radio", ["uav-2"])
    key = keys.radio(RUN, "uav-2")
    hello = wire.encode_hello(Hello("uav-2"))
    t0 = time.monotonic()
    got = [gate(key, hello) for _ in range(5000)]
    allowed = 1 + int((time.monotonic() - t0) / GREETING_EVERY_S)  # a loaded machine may take a while
    assert got[0] and 1 <= sum(got) <= allowed
    assert (gate.refused, gate.redundant) == (0, 5000 - sum(got))
    assert gate(key, wire.encode_radio(h.radio_bundle("uav-2", 0), 1.0))


def test_keys_naming_nobody_of_the_run_share_one_budget() -> None:
    gate = Gate("cmd", ["uav-1", "uav-2"])
    got = [gate(keys.cmd(RUN, f"intruder-{i}"), wire.encode_cmd(h.cmd_message(f"intruder-{i}", 0))) for i in range(500)]
    assert sum(got) == E and gate.refused == 500 - E
    assert gate(keys.cmd(RUN, "uav-1"), wire.encode_cmd(h.cmd_message("uav-1", 0)))


def test_the_gate_is_thread_safe() -> None:
    gate = Gate("radio", ["uav-1"])
    key = keys.radio(RUN, "uav-1")
    copy = wire.encode_radio(h.radio_bundle("uav-1", 0), 1.0)
    gate(key, copy)

    def flood() -> None:
        for _ in range(2000):
            gate(key, copy)

    threads = [threading.Thread(target=flood) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert (gate.admitted, gate.refused) == (1 + E, 8000 - E)


def test_refusals_join_the_bad_input_counts() -> None:
    bad = BadInput()
    gate = bad.gate("obs", ["uav-1"])
    key = keys.obs(RUN, "uav-1")
    for _ in range(100 + E):
        gate(key, _obs("uav-1", 3))
    assert bad.counts == {"obs/flood": 99}  # the first was step 3's slot, E more were extras
    for _ in range(10):
        gate(key, _obs("uav-1", 3))
    assert bad.counts == {"obs/flood": 109}
    other = BadInput()
    other.watch(gate)  # a second reader (hosted agents) counts from when it began to watch
    gate(key, _obs("uav-1", 3))
    assert (bad.counts, other.counts) == ({"obs/flood": 110}, {"obs/flood": 1})


def test_a_flood_on_the_memory_bus_leaves_the_real_message_in_the_queue() -> None:
    async def main() -> list[int]:
        bus = MemoryBus()
        bad = BadInput()
        key = keys.obs(RUN, "uav-1")
        sub = bus.subscribe(key, QUEUE, Overflow.DROP_NEWEST, None, bad.gate("obs", ["uav-1"]))
        bus.put(key, _obs("uav-1", 0))
        for _ in range(20_000):
            bus.put(key, _obs("uav-1", 0))
        bus.put(key, _obs("uav-1", 1))
        got = [wire.decode("obs", s.payload).step for s in sub.drain()]
        assert sub.dropped == 0 and bad.counts == {"obs/flood": 20_000 - E}
        await bus.aclose()
        return got

    got = asyncio.run(main())
    assert got == [0] * (1 + E) + [1]


def test_a_bundle_with_a_spoofed_name_is_not_a_slot() -> None:
    gate = Gate("radio", ["uav-1"], extras_per_step=0)
    bundle = dataclasses.replace(h.radio_bundle("uav-1", 0), sender="uav-2")
    assert not gate(keys.radio(RUN, "uav-1"), wire.encode_radio(bundle, 1.0))
    assert gate(keys.radio(RUN, "uav-1"), wire.encode_radio(h.radio_bundle("uav-1", 0), 1.0))


def test_a_flood_of_finals_leaves_every_agents_real_final_map(tmp_path: Path) -> None:
    """The world's finals are gated too: 20,000 copies of uav-1's final, of a
    step far ahead and of the run's own step, put before the real ones, do
    not push uav-1's or uav-2's real final map out of the world's queue."""
    from swarm.config import loader as scn
    from swarm.drivers.runtime.world_proc import WorldProcess
    from swarm.protocol.messages import FinalMessage

    async def main() -> dict[str, Any]:
        sc = scn.load(None)
        bus = MemoryBus()
        world = WorldProcess(sc, RUN, bus, "lockstep", tmp_path, 0.0, False)
        q = np.full((76, 128), 0.5)

        def final(uav: str, step: int, busy_s: float) -> bytes:
            return wire.encode_final(FinalMessage(uav, step, q, {}, {"busy_s": busy_s}, {}, None))

        fake_far, fake_now = final("uav-1", 999, 0.0), final("uav-1", 0, 0.0)
        for i in range(20_000):
            bus.put(keys.final(RUN, "uav-1"), fake_far if i % 2 else fake_now)
        bus.put(keys.final(RUN, "uav-1"), final("uav-1", 1, 7.0))
        bus.put(keys.final(RUN, "uav-2"), final("uav-2", 1, 8.0))
        world._pump(0)
        got = {u: f.stats["busy_s"] for u, f in world.finals.items()}
        counts = dict(world.bad.counts)
        world.check.close()
        await bus.aclose()
        return {"got": got, "counts": counts, "dropped": world.final_sub.dropped}

    out = asyncio.run(main())
    assert out["got"] == {"uav-1": 7.0, "uav-2": 8.0} and out["dropped"] == 0
    assert out["counts"]["final/flood"] >= 20_000 - 2 * E
