"""The start-up greeting (swarm.drivers.runtime.agent_proc): an agent
declares itself alive, which the world waits for before step 0, only once it
has heard every peer on the peer's radio key; until its first observation it
greets on its own. Over a real Zenoh router: this agent is uav-1 of the
default scenario, the test plays uav-2 on a second session."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable

from swarm.bus.base import Overflow, Subscription
from swarm.bus.zenoh_bus import ZenohBus
from swarm.config import loader
from swarm.drivers.runtime.admission import GREETING_EVERY_S
from swarm.drivers.runtime.agent_proc import GREET_EVERY_S, GREET_MAX_S, Agent
from swarm.protocol import keys, wire
from swarm.protocol.messages import Hello

RUN = "greet"


async def _alive(watch: Subscription, name: str, timeout_s: float) -> bool:
    """Whether ``name``'s liveliness token appears within ``timeout_s``."""
    try:
        async with asyncio.timeout(timeout_s):
            while True:
                s = await watch.get()
                if s.alive and keys.last_segment(s.key) == name:
                    return True
    except TimeoutError:
        return False


async def test_an_agent_is_alive_only_once_it_has_heard_every_peer(zenoh_bus_factory: Callable[[], ZenohBus]) -> None:
    me, peer = zenoh_bus_factory(), zenoh_bus_factory()
    watch = peer.watch_alive(keys.all_of(RUN, "alive"))
    heard = peer.subscribe(keys.radio(RUN, "uav-1"), 1024, Overflow.DROP_OLDEST)
    agent = Agent(loader.load(None), "uav-1", RUN, me, "lockstep", watch_launcher=False)
    greeter = asyncio.create_task(agent._greet())
    try:
        # uav-1 greets on its radio key, and is not alive while uav-2 stays silent
        greeting = wire.decode("radio", (await heard.get(15.0)).payload)
        assert greeting == Hello("uav-1")
        assert not await _alive(watch, "uav-1", 1.0)
        assert agent.token is None
        # uav-2's greeting makes it alive; it keeps greeting until its first observation
        peer.put(keys.radio(RUN, "uav-2"), wire.encode_hello(Hello("uav-2")))
        assert await _alive(watch, "uav-1", 15.0)
        assert agent.greeted == {"uav-2"}
        n = heard.received
        await asyncio.sleep(GREET_MAX_S + 0.2)  # the greetings back off to one every GREET_MAX_S
        assert heard.received > n
        agent.step = 0  # the first observation has been taken: the greeting ends
        await asyncio.wait_for(greeter, 5.0)
    finally:
        greeter.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await greeter


async def test_a_peer_already_stepping_is_heard_by_its_bundles(zenoh_bus_factory: Callable[[], ZenohBus]) -> None:
    """A bundle proves the path as well as a greeting (a peer past its start greets no more)."""
    import helpers_runtime as h

    me, peer = zenoh_bus_factory(), zenoh_bus_factory()
    watch = peer.watch_alive(keys.all_of(RUN, "alive"))
    agent = Agent(loader.load(None), "uav-1", RUN, me, "lockstep", watch_launcher=False)
    greeter = asyncio.create_task(agent._greet())
    try:
        for _ in range(100):  # until uav-1's subscription reaches this session
            peer.put(keys.radio(RUN, "uav-2"), wire.encode_radio(h.radio_bundle("uav-2", 5)))
            if await _alive(watch, "uav-1", 0.1):
                break
        assert agent.token is not None and agent.held == {"uav-2": 5}
    finally:
        agent.stop.set()
        await asyncio.wait_for(greeter, 5.0)


async def test_a_stepping_agent_answers_only_peers_not_alive(zenoh_bus_factory: Callable[[], ZenohBus]) -> None:
    """A restarted peer greets until it has heard everyone, so a stepping agent
    answers it; a peer already alive is not answered (an answer is a greeting
    too: answering answers kept a whole swarm greeting for the whole run)."""
    me, peer = zenoh_bus_factory(), zenoh_bus_factory()
    heard = peer.subscribe(keys.radio(RUN, "uav-1"), 1024, Overflow.DROP_OLDEST)
    agent = Agent(loader.load(None), "uav-1", RUN, me, "lockstep", watch_launcher=False)
    agent.step = 0  # stepping
    hello = wire.encode_hello(Hello("uav-2"))
    for _ in range(150):  # uav-2, not alive, greets until answered
        peer.put(keys.radio(RUN, "uav-2"), hello)
        await asyncio.sleep(0.1)
        agent._pump()
        if heard.received:
            break
    assert wire.decode("radio", (await heard.get(1.0)).payload) == Hello("uav-1")
    token = peer.declare_token(keys.alive(RUN, "uav-2"))
    for _ in range(150):
        await asyncio.sleep(0.1)
        agent._pump()
        if "uav-2" in agent.members.alive:
            break
    assert "uav-2" in agent.members.alive
    await asyncio.sleep(GREET_EVERY_S + 0.1)
    agent._pump()
    answers, greetings = heard.received, agent.radio_sub.received
    for _ in range(5):  # greetings of an alive peer, each past the admission's GREETING_EVERY_S
        peer.put(keys.radio(RUN, "uav-2"), hello)
        await asyncio.sleep(GREETING_EVERY_S + 0.1)
        agent._pump()
    assert agent.radio_sub.received >= greetings + 4  # they reached the agent
    await asyncio.sleep(0.5)
    assert heard.received == answers  # and none was answered
    token.undeclare()
