"""What the world and agent processes share: the inbound boundary, membership,
waiting with a deadline."""

from __future__ import annotations

import asyncio
import logging
import math
import resource
import signal
import sys
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

from swarm.bus.base import Bus, Sample, Subscription
from swarm.core.memo import keep
from swarm.drivers.runtime.admission import FLOOD, Gate, Watch
from swarm.protocol import checks, keys, wire
from swarm.protocol.records import RadioBundle

log = logging.getLogger(__name__)
STEP_TIMEOUT_S = 30.0  # a lockstep wait longer than this is a failure, not a slow step
STARTUP_TIMEOUT_S = 60.0
HINT_AFTER_S = 5.0  # a start-up that waits this long says which runs the router has instead
CONNECT_TIMEOUT_MS = int(STARTUP_TIMEOUT_S * 1000)  # a child may start before its router listens, on a loaded machine


def max_rss_mib() -> float:
    """This process's peak resident size so far, in MiB (Linux reports KiB, macOS bytes)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1 << 20) if sys.platform == "darwin" else peak / 1024


class RuntimeFailure(RuntimeError):
    """The run cannot go on (a peer never came, a wait ran past its deadline)."""


class SharedDecodes:
    """The radio payloads decoded lately in this process, with what they
    decoded to (or the error): agents hosted together hear each peer's
    bundle once each, and decode it once between them. Decoding is a pure
    function of the bytes, and what it gives is never mutated."""

    LIMIT = 4096  # payloads kept: more than a step's bundles of a big swarm

    def __init__(self) -> None:
        self._seen: dict[bytes, Any] = {}
        self._bodies: OrderedDict[bytes, tuple[str, str] | None] = OrderedDict()  # payload -> what checks.check_bundle_body said

    def check_bundle(self, payload: bytes, bundle: RadioBundle, facts: checks.RunFacts, now: int) -> None:
        """:func:`checks.check_bundle` of the bundle ``payload`` decoded to, at
        step ``now``: its head for each agent that asks, its body once for
        the agents hosted here (they share the scenario, so the facts); the
        same WireError, raised afresh, for each."""
        checks.check_bundle_head(bundle, facts, now)
        if payload not in self._bodies:
            try:
                checks.check_bundle_body(bundle, facts)
                verdict = None
            except wire.WireError as e:
                verdict = (e.cause, e.detail)
            keep(self._bodies, payload, verdict, self.LIMIT)
        else:
            verdict = self._bodies[payload]
        if verdict is not None:
            raise wire.WireError(*verdict)

    def decode(self, payload: bytes) -> Any:
        got = self._seen.get(payload)
        if got is None:
            try:
                got = wire.decode("radio", payload)
            except wire.WireError as e:
                got = e
            keep(self._seen, payload, got, self.LIMIT)
        if isinstance(got, wire.WireError):
            raise got
        return got


class BadInput:
    """Counts the messages dropped at the inbound boundary, per key kind and cause;
    logs the first of each kind. The gates it watches (:meth:`gate`) refuse
    floods before queuing, on Zenoh's threads; their counts join these
    (``<kind>/flood``) when they are read and at every decode."""

    def __init__(self, shared: SharedDecodes | None = None) -> None:
        self._counts: dict[str, int] = {}
        self.shared = shared  # agents hosted in one process decode each radio payload once
        self._watch = Watch()
        self._gates: list[tuple[str, Gate, list[int]]] = []  # (kind, gate, [refusals already counted])

    @property
    def counts(self) -> dict[str, int]:
        self.absorb()
        return self._counts

    def drop(self, kind: str, cause: str, detail: str, n: int = 1) -> None:
        name = f"{kind}/{cause}"
        if name not in self._counts:
            log.warning("dropped a bad %s message (%s): %s; further ones are only counted", kind, cause, detail)
        self._counts[name] = self._counts.get(name, 0) + n

    def gate(self, kind: str, names: Iterable[str], now: Callable[[], int] | None = None) -> Gate:
        """A new admission filter for a subscription to keys of ``kind`` named
        ``names``, watched; ``now``: the receiver's step, the window's centre."""
        return self.watch(Gate(kind, names, now=now))

    def watch(self, gate: Gate) -> Gate:
        """Count what ``gate`` refuses (gates shared by hosted agents: each counts it, as if alone)."""
        gate.watchers.append(self._watch)
        self._gates.append((gate.kind, gate, [gate.refused]))
        return gate

    def absorb(self) -> None:
        """The gates' refusals since the last look, into the counts (on the loop's thread)."""
        if not self._watch.dirty:
            return
        self._watch.dirty = False
        for kind, gate, taken in self._gates:
            n = gate.refused - taken[0]
            if n > 0:
                taken[0] += n
                extra = gate.extras_per_step
                self.drop(kind, FLOOD, f"{n} refused before queuing (more than {extra} a step besides the first)", n)

    def sane(self, kind: str, check: Callable[..., None], *args: Any) -> bool:
        """``check(*args)``, a semantic check of a decoded message
        (:mod:`swarm.protocol.checks`); one that fails is counted and dropped
        like a malformed payload."""
        try:
            check(*args)
        except wire.WireError as e:
            self.drop(kind, e.cause, e.detail)
            return False
        return True

    def decode(self, kind: wire.Kind, sample: Sample, claimed: Callable[[Any], str] | None = None) -> Any | None:
        """The decoded message, or None (counted) if it is bad or if the name it
        claims is not the one its key ends with."""
        self.absorb()
        try:
            if kind == "radio" and self.shared is not None:
                msg = self.shared.decode(sample.payload)
            else:
                msg = wire.decode(kind, sample.payload)
        except wire.WireError as e:
            self.drop(kind, e.cause, e.detail)
            return None
        if claimed is not None and claimed(msg) != keys.last_segment(sample.key):
            self.drop(kind, "spoofed", f"claims {claimed(msg)!r} on {sample.key}")
            return None
        return msg


@dataclass
class Membership:
    """Who is alive, from liveliness tokens ``swarm/<run>/alive/<name>``."""

    sub: Subscription
    alive: set[str] = field(default_factory=set)
    dead: set[str] = field(default_factory=set)
    departures: dict[str, int] = field(default_factory=dict)  # how often each name's token went (it may be back)

    def update(self) -> None:
        for s in self.sub.drain():
            name = keys.last_segment(s.key)
            if s.alive:
                self.alive.add(name)
                self.dead.discard(name)
            else:
                if name in self.alive:
                    log.info("%s is gone", name)
                self.alive.discard(name)
                self.dead.add(name)
                self.departures[name] = self.departures.get(name, 0) + 1


class Refused(RuntimeFailure):
    """The run cannot start with this process in it (another scenario): exit status 2."""


class RunCheck:
    """The run as this process sees it on the router: it announces its
    scenario's digest (a liveliness token ``swarm/<run>/scenario/<name>/<digest>``)
    and reads those of ``whose`` (a name, or ``*``), and it watches the
    liveliness tokens of every run, to name a wrong run id when nobody of its
    own comes (:meth:`hint`): every process declares its scenario token as
    soon as its session is open, before it is alive in its run."""

    def __init__(self, bus: Bus, run: str, names: list[str], digest: str, whose: str, notify: asyncio.Event) -> None:
        self.run, self.digest = run, digest
        self.tokens = [bus.declare_token(keys.scenario(run, n, digest)) for n in names]
        self.sub = bus.watch_alive(keys.scenarios(run, whose), notify)
        self.runs = bus.watch_alive(keys.any_run("scenario", "*") + "/*")
        self.digests: dict[str, str] = {}  # name -> the digest it announces
        self.elsewhere: dict[str, set[str]] = {}  # run id -> names alive in it

    def update(self) -> None:
        for s in self.sub.drain():
            name, digest = keys.scenario_parts(s.key)
            if s.alive:
                self.digests[name] = digest
            elif self.digests.get(name) == digest:
                del self.digests[name]
        for s in self.runs.drain():
            names = self.elsewhere.setdefault(keys.run_of(s.key), set())
            (names.add if s.alive else names.discard)(keys.scenario_parts(s.key)[0])

    def check(self, among: set[str]) -> None:
        """Raise :class:`Refused` if one of ``among`` runs another scenario."""
        self.update()
        for name in sorted(among & set(self.digests)):
            if self.digests[name] != self.digest:
                raise Refused(
                    f"{name} runs another scenario (digest {self.digests[name]}; this process's {self.digest}): "
                    "every host must load the same scenario file with the same --set overrides"
                )

    def hint(self, missing: str) -> str:
        """One line for a start-up that waits too long: which runs the router has instead."""
        self.update()
        others = {r: sorted(n) for r, n in self.elsewhere.items() if n and r != self.run}
        if not others:
            return f"waiting for {missing} of run {self.run}; nobody of another run is on this router either"
        seen = "; ".join(f"run {r}: {', '.join(n)}" for r, n in sorted(others.items()))
        return f"waiting for {missing} of run {self.run}; this router has {seen} (a wrong --run-id?)"

    def close(self) -> None:
        for t in self.tokens:
            t.undeclare()


RUN_QUERY_TIMEOUT_S = 5.0  # a liveliness query of the router at start-up: answered in milliseconds


async def run_id_taken(bus: Bus, run: str) -> str | None:
    """Why a world may not start with run id ``run`` on this router (None if it
    may): another world of that run id is alive there. Asked before this world
    declares any token of its own. What else is detectable is refused by
    :class:`RunCheck` already: agents of the run alive with another scenario.
    Agents past step 0 of a world that has gone are not there to find: they
    stop as soon as its token is gone. Two worlds started within the same few
    milliseconds may both pass (a query, then a token: not atomic)."""
    if await bus.alive_now(keys.alive(run, "world"), RUN_QUERY_TIMEOUT_S):
        return f"run id {run} is in use on this router by another world: choose another --run-id"
    return None


async def wait_for(
    notify: asyncio.Event,
    ready: Callable[[], bool],
    timeout_s: float,
    what: Callable[[], str],
    poll_s: float = math.inf,
) -> None:
    """Call ``ready`` after every wake-up of ``notify`` (and every ``poll_s``) until
    it holds; raise RuntimeFailure naming ``what()`` is missing after ``timeout_s``."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while True:
        notify.clear()
        if ready():
            return
        left = deadline - loop.time()
        if left <= 0:
            raise RuntimeFailure(f"gave up after {timeout_s:.0f} s waiting for {what()}")
        try:
            await asyncio.wait_for(notify.wait(), min(left, poll_s))
        except TimeoutError:
            pass


def install_stop_signals(stop: asyncio.Event, notify: asyncio.Event | None = None) -> None:
    """SIGINT and SIGTERM set ``stop`` instead of raising in the middle of a
    step, and wake whoever waits on ``notify`` to see it."""
    loop = asyncio.get_running_loop()

    def on_signal() -> None:
        stop.set()
        if notify is not None:
            notify.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, on_signal)
