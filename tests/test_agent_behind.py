"""An agent behind the world (swarm/drivers/runtime/agent_proc.py): it
steps on its observations in turn, in realtime too; cut off, it steps on none
until it is back, and then puts the command it may have lost before any later
one; at a realtime run's end the positions of the observations it did not
step on place its peers' bundles of those steps."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from swarm.bus.base import Overflow
from swarm.bus.memory import MemoryBus
from swarm.config import loader as scn
from swarm.drivers.runtime.agent_proc import Agent
from swarm.protocol import keys, wire
from swarm.protocol.messages import Gimbal, ObsMessage, Pose

RUN = "behind"


def _obs(k: int) -> ObsMessage:
    return ObsMessage("uav-1", k, Pose(10.0 * k, 0.0, 150.0, 0.0), Gimbal(0.0, 0.3), np.zeros((0, 2)), ())


@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_an_agent_steps_on_its_observations_in_turn(mode: str) -> None:
    """Three observations queued: each mode takes the first (stepping on the
    newest in realtime was tried twice: see the README)."""
    async def main() -> tuple[int, dict[str, int]]:
        bus = MemoryBus()
        agent = Agent(scn.load(None), "uav-1", RUN, bus, mode, watch_launcher=False)  # type: ignore[arg-type]
        agent.token = bus.declare_token(keys.alive(RUN, "uav-1"))
        world = bus.declare_token(keys.alive(RUN, "world"))
        bus.subscribe(keys.all_of(RUN, "cmd"), 16, Overflow.DROP_NEWEST)
        for k in range(3):
            bus.put(keys.obs(RUN, "uav-1"), wire.encode_obs(_obs(k)))
        got = await asyncio.wait_for(agent._await_obs(), 5)
        assert got is not None
        world.undeclare()
        agent.check.close()
        await bus.aclose()
        return got.step, dict(agent.bad.counts)

    assert asyncio.run(main()) == (0, {})


def test_an_agent_cut_off_steps_on_nothing_until_it_is_back() -> None:
    """Thawed after its session was dropped, an agent finds the observations
    the world put before it declared it dead. Stepping on one while still cut
    off would put a command that is lost, and the world takes a UAV's
    commands in step order, so the lost one of the step it froze in could
    never follow: the world would not know records the swarm holds (seen:
    the frozen-agent test's held check false, when a realtime agent stepped
    on the newest of 31 observations queued at the thaw, which is why that
    was taken out again). Back, it first puts
    its last command again (a freeze between its bundle's put and its
    command's, realtime's order, lost that one), once, then steps."""
    async def main() -> None:
        bus = MemoryBus()
        agent = Agent(scn.load(None), "uav-1", RUN, bus, "realtime", watch_launcher=False)
        agent.token = bus.declare_token(keys.alive(RUN, "uav-1"))
        world = bus.declare_token(keys.alive(RUN, "world"))
        cmds = bus.subscribe(keys.all_of(RUN, "cmd"), 16, Overflow.DROP_NEWEST)
        agent._pump()
        agent._step(_obs(0))
        agent.token.undeclare()  # the router dropped its session: every token goes, its own too
        world.undeclare()
        for k in (1, 2):
            bus.put(keys.obs(RUN, "uav-1"), wire.encode_obs(_obs(k)))
        agent._pump()
        assert agent.presence.cut_off and agent._take_obs() is None and len(agent.obs_sub) == 2
        agent.token = bus.declare_token(keys.alive(RUN, "uav-1"))  # Zenoh reconnected it
        world = bus.declare_token(keys.alive(RUN, "world"))
        agent._pump()
        agent._pump()  # (it puts its last command once a return)
        assert not agent.presence.cut_off and agent.presence.rejoining
        got = agent._take_obs()
        assert got is not None and got.step == 1
        agent._step(got)
        steps = [wire.decode("cmd", s.payload).command.step for s in cmds.drain()]
        assert steps == [0, 0, 1]  # step 0's command, again once back, then the new step's
        world.undeclare()
        agent.check.close()
        await bus.aclose()

    asyncio.run(main())


def test_at_the_end_an_agent_behind_places_the_bundles_of_steps_it_did_not_step_on(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Realtime, at the stop: the peer's bundle of the last step is heard
    before this agent's observations of the steps since its own last (late,
    behind the stop). It waits for them, and netem places the bundle by its
    position at that step (seen: 399 bundles never placed in a run of 64
    hosted agents, when the wait ended as soon as every last bundle was heard)."""
    from helpers_runtime import radio_bundle

    from swarm.drivers.runtime import agent_proc

    monkeypatch.setattr(agent_proc, "LAST_BUNDLES_TIMEOUT_S", 60.0)  # (the wait's bound: not what is tested)

    async def main() -> None:
        bus = MemoryBus()
        agent = Agent(scn.load(None), "uav-1", RUN, bus, "realtime", watch_launcher=False)
        agent.token = bus.declare_token(keys.alive(RUN, "uav-1"))
        world = bus.declare_token(keys.alive(RUN, "world"))
        bus.subscribe(keys.all_of(RUN, "cmd"), 16, Overflow.DROP_NEWEST)
        agent._pump()
        agent._step(_obs(0))
        agent.stop_step = 3  # the world stopped after step 2
        bus.put(keys.radio(RUN, "uav-2"), wire.encode_radio(radio_bundle("uav-2", 2), 1.0))
        waiting = asyncio.create_task(agent._hear_last_bundles())
        await asyncio.sleep(0.2)
        assert not waiting.done() and list(agent.unfiled) == [2]  # no position of step 2 yet
        for k in (1, 2):
            bus.put(keys.obs(RUN, "uav-1"), wire.encode_obs(_obs(k)))
        await asyncio.wait_for(waiting, 30)
        assert agent.unfiled == {} and agent.poses[1] == (10.0, 0.0) and agent.poses[2] == (20.0, 0.0)
        assert [t.counts()["sent"] for t in agent.radio.counters.links.values()] == [1]
        assert agent.bad.counts == {}
        world.undeclare()
        agent.check.close()
        await bus.aclose()

    asyncio.run(main())
