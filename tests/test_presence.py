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
