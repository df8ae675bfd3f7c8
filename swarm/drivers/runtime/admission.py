"""Admission before queuing: a flood on a key cannot push the real message out.

A :class:`Gate` is a subscription's admission filter (``swarm.bus.base.Admit``):
the bus calls it on Zenoh's callback thread for every sample, before the
sample is handed to the event loop and queued. It reads only the header of
the message (the first entries of its msgpack map, as the wire writes them:
version, kind, name, step; about 2 us) and never blocks (a lock held for a
few dictionary operations).

The rule: on a key whose name (its last chunk) is a UAV of the run, the
first message of each step, for that name, inside a window of steps around
the newest step admitted on the key, is a **slot**: always admitted. One
message per name and step is what the run sends (the world's observation
for a UAV, a UAV's radio bundle, a UAV's command), so the real one is a
slot. Everything else, called an **extra** here (a second message of a step
already admitted, a step outside the window, a name the message does not
claim, a header that does not parse, a key naming nobody of the run), is
admitted only ``EXTRAS_PER_STEP`` times between two slots of the key (keys
naming nobody share one budget, renewed by any slot), so that the boundary
still counts it with its precise cause (``obs/stale``, ``radio/ahead``,
...); beyond that it is refused and counted as ``<kind>/flood``. A UAV's
greeting (:class:`~swarm.protocol.messages.Hello`, no step) is admitted at
most every ``GREETING_EVERY_S`` per key: it is repeated by design until the
first observation (and a restarted UAV greets again), so the repeats
between are dropped uncounted (``redundant``). With ``now`` (the receiver's
own step) the window is centred on it, so a UAV that comes back many steps
later (a restart) is inside it; before the receiver's first step (it may
be joining at any step) every step is.
Whatever is admitted goes through the decode and the semantic checks
(:mod:`swarm.protocol.checks`) unchanged.

So a queue holds, between two drains, the real messages (a step or two of
them) and at most ``EXTRAS_PER_STEP`` extras per real message: sized for
that (:data:`QUEUE`), it never overflows, whatever the flood's rate.

What an attacker on the key can still do: put a message of a future step,
inside the window, for the key's name, before the real one (or the same
step first). That takes the real message's slot; it is not a flood but a
forgery, which the receiver would believe anyway (an observation of the
next step is stepped on). It needs the right to put on the key: the locked
bus (``swarm run --secure``: mutual TLS and the access-control list, where
only the world puts on ``obs/*`` and only UAV i on ``cmd/i`` and
``radio/i``) prevents it. Far-future steps are outside the window (an extra,
refused beyond the budget): they cannot move it.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable

import msgpack

from swarm.protocol import checks, wire

log = logging.getLogger(__name__)
WINDOW_STEPS = checks.AHEAD_STEPS  # a slot's step is at most this far from the newest slot's of its key
EXTRAS_PER_STEP = 32  # extras admitted between two slots of a key: precise counts for a little nonsense
HEADER_FIELDS = 4  # v, k, u, s: the first entries of every message with a step
QUEUE = 8 * EXTRAS_PER_STEP  # a gated key's queue: a few real messages and their extras (3 x 32 + 2), and room
GREETING_EVERY_S = 0.2  # a key's greetings admitted at most this often (a restarted UAV greets again)
FLOOD = "flood"  # the cause of a refused extra: "<kind>/flood"
Header = tuple[str, str, int | None]  # (kind, name, step); step None for a greeting


def header(payload: bytes) -> Header | None:
    """The kind, name and step a message says it is, from the first entries of
    its msgpack map, or None if they are not as the wire writes them."""
    if len(payload) > wire.MAX_FINAL_BYTES:
        return None
    try:
        up = msgpack.Unpacker(max_buffer_size=max(len(payload), 1), max_array_len=16, max_map_len=16)
        up.feed(payload)
        n = up.read_map_header()
        got = {}
        for _ in range(min(n, HEADER_FIELDS)):
            name = up.unpack()
            got[name] = up.unpack()
    except Exception:  # msgpack raises several types for bad bytes
        return None
    kind, name, step = got.get("k"), got.get("u"), got.get("s")
    if type(got.get("v")) is not int or got["v"] != wire.VERSION or type(kind) is not str or type(name) is not str:
        return None
    if type(step) is int and step >= 0:
        return kind, name, step
    return (kind, name, None) if step is None and kind == "hello" else None


@dataclass
class _Lane:
    """What a gate knows of one key's name: the steps admitted lately, the
    newest of them, and the extras admitted since the last slot."""

    seen: set[int] = field(default_factory=set)
    top: int = -1
    extras: int = 0
    greeted_s: float = -math.inf  # when a greeting was last admitted


@dataclass
class Watch:
    """A reader's mark that one of its gates refused something since it last looked."""

    dirty: bool = False


class Gate:
    """The admission filter of a subscription to keys of ``kind`` whose last
    chunk is one of ``names`` (the module's docstring). Thread-safe; counts
    what it refuses in ``refused`` (cumulative), and marks its watchers."""

    def __init__(self, kind: str, names: Iterable[str], window_steps: int = WINDOW_STEPS,
                 extras_per_step: int = EXTRAS_PER_STEP, now: Callable[[], int] | None = None) -> None:
        self.kind, self.window_steps, self.extras_per_step = kind, window_steps, extras_per_step
        self.now = now  # the receiver's own step (-1 before its first): the window's centre, if given
        self._lanes = {n: _Lane() for n in names}
        self._strangers = _Lane()  # keys naming nobody of the run: one budget for them all
        self._lock = threading.Lock()
        self.admitted = 0
        self.refused = 0  # extras beyond the budget: "<kind>/flood"
        self.redundant = 0  # repeated greetings, not bad input
        self.watchers: list[Watch] = []

    def __call__(self, key: str, payload: bytes) -> bool:
        """Runs on Zenoh's thread: keep this sample? Never raises, never blocks."""
        head = header(payload)
        name = key.rsplit("/", 1)[-1]
        with self._lock:
            lane = self._lanes.get(name)
            verdict = self._judge(lane, name, head) if lane is not None else self._extra(self._strangers)
            if verdict:
                self.admitted += 1
            elif verdict is False:
                self.refused += 1
        if verdict is False:
            for w in self.watchers:
                w.dirty = True
        return bool(verdict)

    def _judge(self, lane: _Lane, name: str, head: Header | None) -> bool | None:
        """True: admit; False: refuse (a flood); None: drop uncounted (a repeated greeting)."""
        if head is not None and head[1] == name:
            kind, _, step = head
            if kind == "hello" and self.kind == "radio":
                t = time.monotonic()
                if t - lane.greeted_s < GREETING_EVERY_S:
                    self.redundant += 1
                    return None
                lane.greeted_s = t
                return True
            if kind == self.kind and step is not None and self._slot(lane, step):
                return True
        return self._extra(lane)

    def _slot(self, lane: _Lane, step: int) -> bool:
        """Take ``step``'s slot of ``lane`` if it is free and inside the window."""
        if step in lane.seen:
            return False
        if self.now is None:
            far = abs(step - lane.top) > self.window_steps
        else:
            centre = self.now()
            far = centre >= 0 and abs(step - centre) > self.window_steps
        if far:
            return False
        lane.seen.add(step)
        lane.extras = 0
        self._strangers.extras = 0
        if step > lane.top:
            lane.top = step
            if len(lane.seen) > 4 * self.window_steps:  # forget the steps that left the window, now and then
                lane.seen = {s for s in lane.seen if s >= step - self.window_steps}
        return True

    def _extra(self, lane: _Lane) -> bool:
        if lane.extras >= self.extras_per_step:
            return False
        lane.extras += 1
        return True
