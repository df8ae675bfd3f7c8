"""ZenohBus on real Zenoh sessions: clients of a router process on loopback."""

from __future__ import annotations

import asyncio
import itertools
import os
import random
import signal
import struct
import sys
import textwrap
import time
from pathlib import Path
from typing import AsyncIterator, Awaitable, Callable

import pytest

from swarm.bus.base import Overflow, Sample, Subscription
from swarm.bus.zenoh_bus import ZenohBus
from swarm.testing import RouterProcess

BusFactory = Callable[[], ZenohBus]
Spawn = Callable[..., Awaitable[asyncio.subprocess.Process]]


async def wait_routed(pub: ZenohBus, sub_bus: ZenohBus, key: str, timeout_s: float = 10.0,
                      warm: Subscription | None = None) -> Subscription:
    """Return once what ``pub`` puts on ``key`` reaches ``sub_bus`` (through
    ``warm`` if given: then that is the subscription proved routed).

    A subscription is routed some time after ``subscribe()`` returns: a warm-up
    subscription receives numbered probes until the last one sent arrives
    (the earlier ones, before it in order, are all in by then). A subscription
    declared afterwards on ``sub_bus`` gets every later sample and no probe."""
    warm = warm or sub_bus.subscribe(key, maxsize=4096, overflow=Overflow.DROP_NEWEST)
    async with asyncio.timeout(timeout_s):
        for n in itertools.count():
            probe = b"probe-%d" % n
            pub.put(key, probe)
            with_probe = False
            try:
                while not with_probe:
                    with_probe = (await warm.get(timeout_s=0.1)).payload == probe
                return warm
            except TimeoutError:
                continue
    raise AssertionError("unreachable")


async def collect(sub: Subscription, n: int, timeout_s: float) -> list[Sample]:
    async with asyncio.timeout(timeout_s):
        return [await sub.get() for _ in range(n)]


async def wait_received(sub: Subscription, n: int, timeout_s: float) -> None:
    async with asyncio.timeout(timeout_s):
        while sub.received < n:  # noqa: ASYNC110 (a counter the subscription has no event for)
            await asyncio.sleep(0.005)


async def test_round_trip_between_two_clients(zenoh_bus_factory: BusFactory) -> None:
    a, b = zenoh_bus_factory(), zenoh_bus_factory()
    ping, pong = "swarm/test/rt/ping", "swarm/test/rt/pong"
    await wait_routed(a, b, ping)
    await wait_routed(b, a, pong)
    at_b = b.subscribe(ping, maxsize=2000, overflow=Overflow.DROP_NEWEST)
    at_a = a.subscribe(pong, maxsize=2000, overflow=Overflow.DROP_NEWEST)

    rng = random.Random(20240611)
    sizes = [rng.choice([0, 1, 17, 100, 1500]) for _ in range(1000)]
    sizes[500] = 200_000  # one message larger than a Zenoh batch: fragmented and reassembled
    sent = [struct.pack("!I", i) + rng.randbytes(size) for i, size in enumerate(sizes)]

    async def echo() -> list[Sample]:
        got = []
        for _ in sent:
            s = await at_b.get()
            got.append(s)
            b.put(pong, s.payload)
        return got

    echoer = asyncio.create_task(echo())
    try:
        for payload in sent:
            a.put(ping, payload)
        back = await collect(at_a, len(sent), timeout_s=20)
        at_b_samples = await asyncio.wait_for(echoer, 5)
    finally:
        echoer.cancel()

    assert [s.key for s in at_b_samples] == [ping] * len(sent)
    assert [s.key for s in back] == [pong] * len(sent)
    assert [s.payload for s in at_b_samples] == sent  # bytes equal, order kept
    assert [s.payload for s in back] == sent
    assert (at_a.received, at_a.dropped, at_b.received, at_b.dropped) == (1000, 0, 1000, 0)


@pytest.mark.parametrize("overflow, kept", [(Overflow.DROP_OLDEST, range(90, 100)), (Overflow.DROP_NEWEST, range(10))])
async def test_overflow_policy_on_a_real_session(zenoh_bus_factory: BusFactory, overflow: Overflow, kept: range) -> None:
    a, b = zenoh_bus_factory(), zenoh_bus_factory()
    key = "swarm/test/overflow"
    sub = b.subscribe(key, maxsize=10, overflow=overflow)
    await wait_routed(a, b, key, warm=sub)  # this very subscription proved routed (a later one may not be yet)
    a.put(key, b"flush")  # from one publisher samples arrive in order: past it, no probe is still coming
    async with asyncio.timeout(10):
        while (await sub.get()).payload != b"flush":
            pass
    received, dropped = sub.received, sub.dropped  # the probes' and the flush's
    for i in range(100):  # no await in between: all 100 reach the loop before anyone drains
        a.put(key, b"%d" % i)
    await wait_received(sub, received + 100, timeout_s=10)
    assert [int(s.payload) for s in sub.drain()] == list(kept)
    assert (sub.received - received, sub.dropped - dropped) == (100, 90)


async def test_a_slow_subscriber_does_not_delay_another_key(zenoh_bus_factory: BusFactory) -> None:
    a, b = zenoh_bus_factory(), zenoh_bus_factory()
    slow_key, fast_key = "swarm/test/slow", "swarm/test/fast"
    await wait_routed(a, b, slow_key)
    await wait_routed(a, b, fast_key)
    slow = b.subscribe(slow_key, maxsize=10, overflow=Overflow.DROP_OLDEST)  # never drained
    fast = b.subscribe(fast_key, maxsize=100, overflow=Overflow.DROP_NEWEST)
    batches, per_batch = 20, 200
    latencies: list[float] = []

    async def consume() -> list[int]:
        seen = []
        for _ in range(batches):
            i, t_sent = struct.unpack("!Id", (await fast.get()).payload)
            latencies.append(time.perf_counter() - t_sent)
            seen.append(i)
        return seen

    consumer = asyncio.create_task(consume())
    try:
        filler = bytes(100)
        for i in range(batches):
            for _ in range(per_batch):
                a.put(slow_key, filler)
            a.put(fast_key, struct.pack("!Id", i, time.perf_counter()))
            await asyncio.sleep(0.01)
        await asyncio.wait_for(asyncio.shield(consumer), 5)
    except TimeoutError:
        pytest.fail(f"only {len(latencies)} of {batches} messages on {fast_key} arrived within 5 s")
    finally:
        consumer.cancel()
    seen = consumer.result()
    await wait_received(slow, batches * per_batch, timeout_s=10)

    assert seen == list(range(batches))  # every message of the other key, in order
    assert max(latencies) < 2.0, f"latencies {sorted(latencies)[-3:]}"
    assert (fast.received, fast.dropped) == (batches, 0)
    assert len(slow) == 10 and slow.dropped == batches * per_batch - 10


CHILD = textwrap.dedent(
    """
    import asyncio, sys
    from swarm.bus.zenoh_bus import ZenohBus, make_config

    async def main(endpoint: str, token_key: str, what: str) -> int:
        bus = ZenohBus.open(make_config("client", connect=[endpoint]))
        closed = False
        try:
            bus.declare_token(token_key)
            if what == "wait":  # until killed
                print("ready", flush=True)
                await asyncio.sleep(3600)
            sub = bus.subscribe("swarm/test/to-child")
            watch = bus.watch_alive("swarm/test/alive/parent")
            print("ready", flush=True)
            sample = await sub.get(timeout_s=15)  # both kinds of callbacks have run
            seen = await watch.get(timeout_s=15)
            print("got", sample.payload.decode(), seen.key, seen.alive, flush=True)
            await bus.aclose()
            closed = True
            print("closed", flush=True)
            return 0
        finally:
            if not closed:
                await bus.aclose()

    sys.exit(asyncio.run(main(*sys.argv[1:])))
    """
)


@pytest.fixture
async def spawn(tmp_path: Path) -> AsyncIterator[Spawn]:
    """Start the child script in a fresh interpreter (never a fork of this one,
    which has loaded Zenoh); whatever still runs at teardown is SIGKILLed."""
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    procs: list[asyncio.subprocess.Process] = []

    async def start(*args: str) -> asyncio.subprocess.Process:
        proc = await asyncio.create_subprocess_exec(
            sys.executable, str(script), *args,
            stdin=asyncio.subprocess.DEVNULL, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT,
        )
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()


async def read_line(proc: asyncio.subprocess.Process, timeout_s: float) -> str:
    assert proc.stdout is not None
    return (await asyncio.wait_for(proc.stdout.readline(), timeout_s)).decode().strip()


async def next_liveliness(watch: Subscription, key: str, timeout_s: float) -> bool:
    async with asyncio.timeout(timeout_s):
        while True:
            s = await watch.get()
            if s.key == key:
                return s.alive


async def test_liveliness_sees_a_sigkilled_process(
    zenoh_router: RouterProcess, zenoh_bus_factory: BusFactory, spawn: Spawn
) -> None:
    bus = zenoh_bus_factory()
    key = "swarm/test/alive/child"
    watch = bus.watch_alive("swarm/test/alive/*")
    child = await spawn(zenoh_router.endpoint, key, "wait")
    assert await next_liveliness(watch, key, timeout_s=15) is True
    assert child.returncode is None

    os.kill(child.pid, signal.SIGKILL)
    # a dead process's token goes with its connection, long before the lease (10 s): a generous bound
    assert await next_liveliness(watch, key, timeout_s=8) is False
    assert await asyncio.wait_for(child.wait(), 15) == -signal.SIGKILL


async def test_clean_shutdown_does_not_hang_at_exit(
    zenoh_router: RouterProcess, zenoh_bus_factory: BusFactory, spawn: Spawn
) -> None:
    bus = zenoh_bus_factory()
    key = "swarm/test/alive/closer"
    watch = bus.watch_alive("swarm/test/alive/*")
    bus.declare_token("swarm/test/alive/parent")  # for the child's liveliness watch
    child = await spawn(zenoh_router.endpoint, key, "close")
    assert await read_line(child, 15) == "ready"
    assert await next_liveliness(watch, key, timeout_s=10) is True

    async def ping() -> None:  # until the child's subscription is routed and has a sample
        while True:
            bus.put("swarm/test/to-child", b"ping")
            await asyncio.sleep(0.05)

    pinger = asyncio.create_task(ping())
    try:
        assert await read_line(child, 15) == "got ping swarm/test/alive/parent True"
    finally:
        pinger.cancel()
    assert await read_line(child, 5) == "closed"
    try:
        code = await asyncio.wait_for(child.wait(), 15)
    except TimeoutError:
        pytest.fail("the child hung at exit after bus.aclose() (it is SIGKILLed at teardown)")
    assert code == 0
    assert await next_liveliness(watch, key, timeout_s=8) is False  # aclose undeclared its token


async def test_alive_now_asks_the_router(zenoh_bus_factory: BusFactory) -> None:
    a, b = zenoh_bus_factory(), zenoh_bus_factory()
    key = "swarm/test-now/alive/world"
    assert await b.alive_now(key) == []
    token = a.declare_token(key)
    a.declare_token("swarm/test-other/alive/world")
    async with asyncio.timeout(10):  # a declaration reaches the router a moment after it returns
        while await b.alive_now(key) != [key]:  # noqa: ASYNC110 (a query, not an event)
            await asyncio.sleep(0.02)
    token.undeclare()
    async with asyncio.timeout(10):
        while await b.alive_now(key):  # noqa: ASYNC110 (a query, not an event)
            await asyncio.sleep(0.02)
    assert await b.alive_now("swarm/*/alive/world") == ["swarm/test-other/alive/world"]


async def test_a_droppable_put_drops_on_congestion_and_the_others_block(zenoh_bus_factory: BusFactory) -> None:
    """What a watcher is sent (the live view's frames) may be dropped rather
    than stall the sender; every other key blocks (a lockstep message must not be lost)."""
    import zenoh

    a = zenoh_bus_factory()
    a.put("swarm/test/cc/view", b"frame", droppable=True)
    a.put("swarm/test/cc/cmd", b"command")
    assert a._publishers["swarm/test/cc/view"].congestion_control == zenoh.CongestionControl.DROP
    assert a._publishers["swarm/test/cc/cmd"].congestion_control == zenoh.CongestionControl.BLOCK


async def test_has_subscriber_is_the_routers_word(zenoh_bus_factory: BusFactory) -> None:
    """False while nobody subscribes; true once another client's subscription
    has reached this session through the router, and a put then arrives."""
    a, b = zenoh_bus_factory(), zenoh_bus_factory()
    key = "swarm/test-heard/obs/uav-1"
    assert not a.has_subscriber(key)
    await asyncio.sleep(0.5)  # the publisher's interest answered: still nobody
    assert not a.has_subscriber(key)
    sub = b.subscribe("swarm/test-heard/obs/*", maxsize=4, overflow=Overflow.DROP_NEWEST)
    async with asyncio.timeout(10):
        while not a.has_subscriber(key):  # noqa: ASYNC110 (a status, not an event)
            await asyncio.sleep(0.01)
    assert not a.has_subscriber("swarm/test-heard/cmd/uav-1")
    a.put(key, b"obs")
    assert (await sub.get(timeout_s=10)).payload == b"obs"


async def test_a_sample_is_stamped_when_it_reaches_the_process(zenoh_bus_factory: BusFactory) -> None:
    """``arrived_s``: the wall clock on Zenoh's callback, after the put and
    before the loop hands the sample out (the realtime radio's latency is
    put to arrival, its wait arrival to the agent's taking it)."""
    a, b = zenoh_bus_factory(), zenoh_bus_factory()
    key = "swarm/test-stamp/radio/uav-1"
    warm = await wait_routed(a, b, key)
    warm.drain()
    put_s = time.time()
    a.put(key, b"bundle")
    async with asyncio.timeout(10):
        while not len(warm):  # noqa: ASYNC110 (a queue's length, not an event)
            await asyncio.sleep(0.005)
    await asyncio.sleep(0.3)  # the sample waits in the queue, already stamped
    got = await warm.get(timeout_s=10)
    taken_s = time.time()
    assert got.payload == b"bundle"
    assert put_s <= got.arrived_s <= taken_s - 0.3
