"""The start-up over linked routers, where a liveliness token or a message
can arrive before the subscription it follows: no observation goes out
before the router has told the world of each agent's subscription to its
observations, and an agent takes no observation (so puts no command) before
it has been told of the world's subscription to its commands."""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np
import pytest

from swarm.bus.base import Overflow
from swarm.bus.memory import MemoryBus
from swarm.config import loader as scn
from swarm.drivers.runtime import world_proc
from swarm.drivers.runtime.agent_proc import Agent
from swarm.drivers.runtime.common import RuntimeFailure
from swarm.drivers.runtime.world_proc import WorldProcess
from swarm.protocol import keys, wire
from swarm.protocol.messages import Gimbal, ObsMessage, Pose

RUN = "start"


def test_the_world_waits_for_every_agents_observation_subscription(tmp_path: Path) -> None:
    async def main() -> list[str]:
        bus = MemoryBus()
        world = WorldProcess(scn.load(None), RUN, bus, "lockstep", tmp_path, 0.0, False)
        waiting = asyncio.create_task(world._await_listening(["uav-1", "uav-2"]))
        seen = []
        for uid in ("uav-1", "uav-2"):
            await asyncio.sleep(0.1)  # ten polls
            seen.append(f"{uid}: {'done' if waiting.done() else 'waiting'}")
            bus.subscribe(keys.obs(RUN, uid), 4, Overflow.DROP_NEWEST)
        await asyncio.wait_for(waiting, 5)
        world.check.close()
        await bus.aclose()
        return seen

    assert asyncio.run(main()) == ["uav-1: waiting", "uav-2: waiting"]


def test_an_agent_never_heard_fails_the_start_naming_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(world_proc, "STARTUP_TIMEOUT_S", 0.2)

    async def main() -> None:
        bus = MemoryBus()
        bus.subscribe(keys.obs(RUN, "uav-1"), 4, Overflow.DROP_NEWEST)
        bus.subscribe(keys.obs("another-run", "uav-2"), 4, Overflow.DROP_NEWEST)  # another run's is no help
        world = WorldProcess(scn.load(None), RUN, bus, "lockstep", tmp_path, 0.0, False)
        try:
            await world._await_listening(["uav-1", "uav-2"])
        finally:
            world.check.close()
            await bus.aclose()

    with pytest.raises(RuntimeFailure, match=r"subscriptions of \['uav-2'\] to their observations"):
        asyncio.run(main())


def test_an_agent_takes_its_first_observation_once_the_world_hears_its_commands() -> None:
    async def main() -> list[str]:
        bus = MemoryBus()
        agent = Agent(scn.load(None), "uav-1", RUN, bus, "lockstep", watch_launcher=False)
        agent.token = bus.declare_token(keys.alive(RUN, "uav-1"))  # it has heard every peer (the greeting)
        world = bus.declare_token(keys.alive(RUN, "world"))
        obs = ObsMessage("uav-1", 0, Pose(0.0, 0.0, 150.0, 0.0), Gimbal(0.0, 0.3), np.zeros((0, 2)), ())
        bus.put(keys.obs(RUN, "uav-1"), wire.encode_obs(obs))  # the observation is there before the subscription
        taking = asyncio.create_task(agent._await_obs())
        seen = []
        await asyncio.sleep(0.1)  # ten polls
        seen.append("done" if taking.done() else "waiting")
        bus.subscribe(keys.all_of(RUN, "cmd"), 4, Overflow.DROP_NEWEST)  # the world's, as in WorldProcess
        got = await asyncio.wait_for(taking, 5)
        seen.append(f"step {got.step}" if got is not None else "none")
        world.undeclare()
        agent.check.close()
        await bus.aclose()
        return seen

    assert asyncio.run(main()) == ["waiting", "step 0"]


def test_a_joining_uavs_observation_is_put_again_until_its_command_comes(tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """The world's first observations lost (routes still forming): they are put
    again, the same bytes, until the commands come; as many copies of a
    command taken as were asked for (and one) are no news, any more are
    duplicates, bad input as before."""
    import helpers_runtime as h

    monkeypatch.setattr(world_proc, "REPEAT_AFTER_S", 0.2)

    async def main() -> tuple[list[int], int, dict[str, int]]:
        bus = MemoryBus()
        world = WorldProcess(scn.load(None), RUN, bus, "lockstep", tmp_path, 0.0, False)
        subs = {u: bus.subscribe(keys.obs(RUN, u), 16, Overflow.DROP_NEWEST) for u in ("uav-1", "uav-2")}
        obs = world._publish_obs()
        first = {u: sub.get_nowait() for u, sub in subs.items()}  # what the world put: taken as lost
        waiting = asyncio.create_task(world._await_cmds(0, obs))
        await asyncio.sleep(0.5)  # a repeat after 0.2 s, the next after 0.4 s more
        repeats = [len(sub) for sub in subs.values()]
        for u, sub in subs.items():
            while (s := sub.get_nowait()) is not None:
                assert s.payload == first[u].payload
        cmds = {u: wire.encode_cmd(h.cmd_message(u, 0)) for u in subs}
        for u, payload in cmds.items():
            bus.put(keys.cmd(RUN, u), payload)
        await asyncio.wait_for(waiting, 5)
        bus.put(keys.cmd(RUN, "uav-1"), cmds["uav-1"])  # the agent's answer to a repeat that crossed its command
        bus.put(keys.cmd(RUN, "uav-1"), cmds["uav-1"])  # and to the one after: one repeat
        world._pump(0)
        copies = world.repeats.cmd_copies
        for _ in range(2):  # more copies than repeats were put, and the one a return from a cut may add
            bus.put(keys.cmd(RUN, "uav-1"), cmds["uav-1"])
        world._pump(0)
        world.check.close()
        await bus.aclose()
        return repeats, copies, dict(world.bad.counts)

    repeats, copies, bad = asyncio.run(main())
    assert repeats == [1, 1] and copies == 2 and bad == {"cmd/duplicate": 2}


def test_an_agent_answers_a_repeated_observation_with_its_command_again() -> None:
    async def main() -> tuple[list[bytes], int, dict[str, int]]:
        bus = MemoryBus()
        agent = Agent(scn.load(None), "uav-1", RUN, bus, "lockstep", watch_launcher=False)
        agent.token = bus.declare_token(keys.alive(RUN, "uav-1"))
        world = bus.declare_token(keys.alive(RUN, "world"))
        cmds = bus.subscribe(keys.all_of(RUN, "cmd"), 16, Overflow.DROP_NEWEST)
        obs = ObsMessage("uav-1", 0, Pose(0.0, 0.0, 150.0, 0.0), Gimbal(0.0, 0.3), np.zeros((0, 2)), ())
        payload = wire.encode_obs(obs)
        bus.put(keys.obs(RUN, "uav-1"), payload)
        got = await asyncio.wait_for(agent._await_obs(), 5)
        assert got is not None
        agent._step(got)
        bus.put(keys.obs(RUN, "uav-1"), payload)  # the world's repeat: its command did not come
        assert agent._next_obs() is None
        out = [s.payload for s in cmds.drain()]
        world.undeclare()
        agent.check.close()
        await bus.aclose()
        return out, agent.obs_repeats, dict(agent.bad.counts)

    out, repeats, bad = asyncio.run(main())
    assert len(out) == 2 and out[0] == out[1] and repeats == 1 and bad == {}
    assert wire.decode("cmd", out[0]).command.step == 0
