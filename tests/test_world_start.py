"""The world's start-up: no observation goes out before the router has told
the world of each agent's subscription to its observations (over linked
routers a liveliness token can arrive before the subscription it follows)."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from swarm.bus.base import Overflow
from swarm.bus.memory import MemoryBus
from swarm.config import loader as scn
from swarm.drivers.runtime import world_proc
from swarm.drivers.runtime.common import RuntimeFailure
from swarm.drivers.runtime.world_proc import WorldProcess
from swarm.protocol import keys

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
