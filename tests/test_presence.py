"""What an agent makes of the run's liveliness tokens (swarm/drivers/runtime/
presence.py): the world gone for a second ends it, a dropped session (its own
token gone with the others) does not, and once back it rejoins."""

from __future__ import annotations

import asyncio

import pytest

from swarm.bus.base import Sample, Subscription
from swarm.drivers.runtime import presence as pr
from swarm.drivers.runtime.common import Membership
from swarm.protocol import keys

RUN = "r1"


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def _setup(monkeypatch: pytest.MonkeyPatch) -> tuple[Subscription, Membership, pr.Presence, Clock]:
    clock = Clock()
    monkeypatch.setattr(pr.time, "monotonic", clock)
    sub = Subscription(64)
    members = Membership(sub)
    p = pr.Presence(members, "uav-2", watch_launcher=True, notify=asyncio.Event())
    tokens(sub, ["world", "launcher", "uav-1", "uav-2"], alive=True)
    members.update()
    return sub, members, p, clock


def tokens(sub: Subscription, names: list[str], alive: bool) -> None:
    for n in names:
        sub.offer(Sample(keys.alive(RUN, n), b"", alive=alive))


def _look(members: Membership, p: pr.Presence) -> str | None:
    members.update()
    return p.why_stop(joined=True)


async def test_the_world_gone_for_a_second_ends_the_agent(monkeypatch: pytest.MonkeyPatch) -> None:
    sub, members, p, clock = _setup(monkeypatch)
    assert _look(members, p) is None
    tokens(sub, ["world"], alive=False)
    assert _look(members, p) is None  # not yet: it may be a dropped session, whose own token goes a moment later
    clock.now += pr.GONE_CONFIRM_S - 0.01
    assert _look(members, p) is None
    clock.now += 0.02
    assert _look(members, p) == "the world is gone" and not p.away


async def test_a_dropped_session_is_a_cut_and_the_agent_rejoins(monkeypatch: pytest.MonkeyPatch) -> None:
    sub, members, p, clock = _setup(monkeypatch)
    tokens(sub, ["launcher", "world"], alive=False)  # the others' tokens may go first
    assert _look(members, p) is None
    tokens(sub, ["uav-1", "uav-2"], alive=False)
    assert _look(members, p) is None and p.away
    clock.now += 30.0  # a cut is no reason to stop, for CUT_OFF_GRACE_S
    assert _look(members, p) is None and p.away
    tokens(sub, ["world", "launcher", "uav-1", "uav-2"], alive=True)  # Zenoh reconnected it
    assert _look(members, p) is None and p.away and p.rejoining
    p.stepped()
    assert not p.away


async def test_a_token_gone_and_back_within_one_look_is_still_a_cut(monkeypatch: pytest.MonkeyPatch) -> None:
    sub, members, p, _ = _setup(monkeypatch)
    tokens(sub, ["world", "launcher", "uav-1", "uav-2"], alive=False)
    tokens(sub, ["world", "launcher", "uav-1", "uav-2"], alive=True)
    assert _look(members, p) is None and p.rejoining  # the world is far ahead now: its gates must follow it


async def test_a_cut_that_lasts_past_the_grace_ends_the_agent(monkeypatch: pytest.MonkeyPatch) -> None:
    sub, members, p, clock = _setup(monkeypatch)
    tokens(sub, ["world", "launcher", "uav-1", "uav-2"], alive=False)
    assert _look(members, p) is None
    tokens(sub, ["uav-2"], alive=True)  # back on the bus, but the run is gone
    clock.now += pr.CUT_OFF_GRACE_S
    why = _look(members, p)
    assert why is not None and "not back in the run" in why


async def test_an_agent_back_from_a_cut_puts_its_last_command_again() -> None:
    """A freeze between its bundle's put and its command's (realtime's order)
    puts the command while the session is down: lost, and the world would
    never know that record. Back, the agent puts it again (a copy is no news)."""
    import numpy as np

    from swarm.bus.base import Overflow
    from swarm.bus.memory import MemoryBus
    from swarm.config import loader as scn
    from swarm.drivers.runtime.agent_proc import Agent
    from swarm.protocol import wire
    from swarm.protocol.messages import Gimbal, ObsMessage, Pose

    bus = MemoryBus()
    agent = Agent(scn.load(None), "uav-1", RUN, bus, "realtime", watch_launcher=False)
    agent.token = bus.declare_token(keys.alive(RUN, "uav-1"))
    world = bus.declare_token(keys.alive(RUN, "world"))
    cmds = bus.subscribe(keys.all_of(RUN, "cmd"), 16, Overflow.DROP_NEWEST)
    agent._pump()
    agent._step(ObsMessage("uav-1", 0, Pose(0.0, 0.0, 150.0, 0.0), Gimbal(0.0, 0.3), np.zeros((0, 2)), ()))
    agent.token.undeclare()  # the router dropped its session: every token goes, its own too
    world.undeclare()
    agent._pump()
    assert agent.presence.away and len(cmds) == 1
    agent.token = bus.declare_token(keys.alive(RUN, "uav-1"))  # Zenoh reconnected it
    world = bus.declare_token(keys.alive(RUN, "world"))
    agent._pump()
    got = [s.payload for s in cmds.drain()]
    assert agent.presence.rejoining and len(got) == 2 and got[0] == got[1]
    assert wire.decode("cmd", got[0]).command.step == 0
    agent._pump()
    assert len(cmds) == 0  # once a return
    world.undeclare()
    agent.check.close()
    await bus.aclose()
