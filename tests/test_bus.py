"""MemoryBus and Subscription: key matching, overflow policies, timeouts, liveliness."""

from __future__ import annotations

import asyncio
import time

import pytest
import zenoh

from swarm.bus.base import Overflow, Sample, Subscription
from swarm.bus.memory import MemoryBus, key_matches

MATCHES = [
    # (key expression, concrete key, matches)
    ("a/b/c", "a/b/c", True),  # exact
    ("a/b/c", "a/b/d", False),
    ("a/b", "a/b/c", False),  # a prefix is not a match
    ("a/b/c", "a/b", False),
    ("a/*/c", "a/b/c", True),  # * is exactly one chunk
    ("a/*/c", "a/c", False),
    ("a/*/c", "a/b/x/c", False),
    ("a/*", "a/b", True),
    ("a/*", "a/b/c", False),
    ("*", "a", True),
    ("*", "a/b", False),
    ("a/**", "a/b/c", True),  # ** is any number of chunks, zero included
    ("a/**", "a", True),
    ("a/**", "b/a", False),
    ("**", "a/b/c", True),
    ("a/**/c", "a/c", True),
    ("a/**/c", "a/b/x/c", True),
    ("a/**/c", "a/b/x/d", False),
    ("**/c", "a/b/c", True),
    ("**/c", "a/b/c/d", False),
    ("swarm/*/alive/*", "swarm/r1/alive/uav-1", True),
    ("swarm/*/alive/*", "swarm/r1/cmd/uav-1", False),
    ("swarm/r1/**", "swarm/r2/obs/uav-1", False),  # no match: another run
]


@pytest.mark.parametrize("expr, key, expected", MATCHES)
def test_key_matches_table(expr: str, key: str, expected: bool) -> None:
    assert key_matches(expr, key) is expected


@pytest.mark.parametrize("expr, key, expected", MATCHES)
def test_key_matching_agrees_with_zenoh(expr: str, key: str, expected: bool) -> None:
    # MemoryBus stands in for Zenoh in tests: it must route like Zenoh does
    assert zenoh.KeyExpr(expr).intersects(zenoh.KeyExpr(key)) is expected


async def test_memory_bus_routes_by_key_expression() -> None:
    bus = MemoryBus()
    subs = {expr: bus.subscribe(expr) for expr in ("a/*/c", "a/**", "a/b/c", "x/*")}
    for key in ("a/b/c", "a/b", "a/q/c", "x/y/z"):
        bus.put(key, key.encode())
    got = {expr: [(s.key, s.payload) for s in sub.drain()] for expr, sub in subs.items()}
    assert got == {
        "a/*/c": [("a/b/c", b"a/b/c"), ("a/q/c", b"a/q/c")],
        "a/**": [("a/b/c", b"a/b/c"), ("a/b", b"a/b"), ("a/q/c", b"a/q/c")],
        "a/b/c": [("a/b/c", b"a/b/c")],
        "x/*": [],
    }
    await bus.aclose()
    bus.put("a/b/c", b"after close")
    assert all(len(sub) == 0 for sub in subs.values())


def _fill(sub: Subscription, n: int) -> None:
    for i in range(n):
        sub.offer(Sample("k", str(i).encode()))


async def test_drop_oldest_keeps_the_newest() -> None:
    sub = Subscription(maxsize=5, overflow=Overflow.DROP_OLDEST)
    _fill(sub, 12)
    assert [int(s.payload) for s in sub.drain()] == [7, 8, 9, 10, 11]
    assert (sub.received, sub.dropped) == (12, 7)


async def test_drop_newest_keeps_the_oldest() -> None:
    sub = Subscription(maxsize=5, overflow=Overflow.DROP_NEWEST)
    _fill(sub, 12)
    assert [int(s.payload) for s in sub.drain()] == [0, 1, 2, 3, 4]
    assert (sub.received, sub.dropped) == (12, 7)


@pytest.mark.parametrize("overflow, kept", [(Overflow.DROP_OLDEST, [7, 8, 9]), (Overflow.DROP_NEWEST, [0, 1, 2])])
async def test_overflow_through_memory_bus(overflow: Overflow, kept: list[int]) -> None:
    bus = MemoryBus()
    sub = bus.subscribe("k", maxsize=3, overflow=overflow)
    for i in range(10):
        bus.put("k", str(i).encode())
    assert len(sub) == 3
    assert [int(s.payload) for s in sub.drain()] == kept
    assert (sub.received, sub.dropped) == (10, 7)
    bus.put("k", b"10")  # room again after draining: nothing more is dropped
    assert [s.payload for s in sub.drain()] == [b"10"]
    assert sub.dropped == 7


async def test_no_drop_below_maxsize_and_fifo_order() -> None:
    sub = Subscription(maxsize=5)
    _fill(sub, 5)
    assert [int((await sub.get(timeout_s=1)).payload) for _ in range(5)] == [0, 1, 2, 3, 4]
    assert (sub.received, sub.dropped, len(sub)) == (5, 0, 0)
    assert sub.get_nowait() is None


def test_maxsize_must_be_positive() -> None:
    with pytest.raises(ValueError, match=r"maxsize must be >= 1"):
        Subscription(maxsize=0)


async def test_get_times_out() -> None:
    sub = Subscription()
    t0 = time.monotonic()
    with pytest.raises(TimeoutError):
        await sub.get(timeout_s=0.1)
    assert time.monotonic() - t0 >= 0.09  # it waited its timeout (how much longer is the machine's)


async def test_get_waits_for_a_later_sample() -> None:
    sub = Subscription()
    asyncio.get_running_loop().call_later(0.05, sub.offer, Sample("k", b"late"))
    sample = await sub.get(timeout_s=2)
    assert sample == Sample("k", b"late")
    with pytest.raises(TimeoutError):  # it was consumed: nothing is left
        await sub.get(timeout_s=0.05)


async def test_notify_is_set_on_offer() -> None:
    bus, ev = MemoryBus(), asyncio.Event()
    sub_a, sub_b = bus.subscribe("a", notify=ev), bus.subscribe("b", notify=ev)
    bus.put("b", b"1")
    assert ev.is_set() and len(sub_b) == 1 and len(sub_a) == 0


async def test_liveliness_history_then_changes() -> None:
    bus = MemoryBus()
    before = bus.declare_token("swarm/r/alive/uav-1")
    bus.declare_token("swarm/other/alive/uav-9")  # does not match the watch
    watch = bus.watch_alive("swarm/r/alive/*")
    assert watch.drain() == [Sample("swarm/r/alive/uav-1", b"", True)]  # history: alive before the watch

    after = bus.declare_token("swarm/r/alive/uav-2")
    assert watch.drain() == [Sample("swarm/r/alive/uav-2", b"", True)]

    before.undeclare()
    after.undeclare()
    assert watch.drain() == [Sample("swarm/r/alive/uav-1", b"", False), Sample("swarm/r/alive/uav-2", b"", False)]
    before.undeclare()  # undeclaring twice says nothing more
    assert watch.drain() == []

    late = bus.watch_alive("swarm/r/alive/*")  # nobody is alive any more: no history
    assert late.drain() == []


async def test_liveliness_two_tokens_on_one_key_like_zenoh() -> None:
    bus = MemoryBus()
    watch = bus.watch_alive("swarm/r/alive/*")
    first, second = bus.declare_token("swarm/r/alive/uav-1"), bus.declare_token("swarm/r/alive/uav-1")
    assert watch.drain() == [Sample("swarm/r/alive/uav-1", b"", True)]  # one PUT for the key, as Zenoh
    first.undeclare()
    first.undeclare()
    assert watch.drain() == []  # the other token still holds the key
    second.undeclare()
    assert watch.drain() == [Sample("swarm/r/alive/uav-1", b"", False)]


async def test_alive_now_names_the_tokens_alive() -> None:
    bus = MemoryBus()
    token = bus.declare_token("swarm/r/alive/world")
    bus.declare_token("swarm/other/alive/world")
    assert await bus.alive_now("swarm/r/alive/world") == ["swarm/r/alive/world"]
    token.undeclare()
    assert await bus.alive_now("swarm/r/alive/world") == []
    assert await bus.alive_now("swarm/*/alive/world") == ["swarm/other/alive/world"]


async def test_memory_bus_knows_whether_a_key_has_a_subscriber() -> None:
    bus = MemoryBus()
    assert not bus.has_subscriber("swarm/r/obs/uav-1")
    bus.subscribe("swarm/r/obs/uav-2")
    assert not bus.has_subscriber("swarm/r/obs/uav-1")
    bus.subscribe("swarm/*/obs/**")
    assert bus.has_subscriber("swarm/r/obs/uav-1") and not bus.has_subscriber("swarm/r/cmd/uav-1")
