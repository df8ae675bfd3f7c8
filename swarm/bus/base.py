"""The bus: publish bytes on a key, subscribe to key expressions, liveliness.

Two implementations of one interface: ``swarm.bus.memory.MemoryBus`` (one
process, no sockets) and ``swarm.bus.zenoh_bus.ZenohBus`` (Eclipse Zenoh). Every
subscription is a :class:`Subscription`: a bounded queue on the event loop
with an explicit overflow policy, filled without ever blocking the
producer, so one slow consumer never stalls another key. A subscription may
have an admission filter (``admit``: key and payload -> keep it?), which the
bus calls before queuing, on the producer's thread (Zenoh's, for
``ZenohBus``): it must be cheap, thread-safe and never block. It is what
keeps a flood on a key from filling the queue with copies and pushing the
real message out (``swarm.drivers.runtime.admission``).

Key expressions follow Zenoh's: chunks separated by ``/``, ``*`` matches one
chunk, ``**`` any number of chunks.
"""

from __future__ import annotations

import asyncio
import enum
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass
from typing import Callable

Admit = Callable[[str, bytes], bool]  # (key, payload) -> queue it? Runs on the producer's thread


class Overflow(enum.Enum):
    DROP_OLDEST = "drop_oldest"  # keep the newest samples (state-like keys)
    DROP_NEWEST = "drop_newest"  # keep the oldest samples (nothing reordered)


@dataclass(frozen=True)
class Sample:
    key: str
    payload: bytes
    alive: bool = True  # liveliness samples: False when the token went away
    arrived_s: float = 0.0  # wall clock when it reached this process (Zenoh's callback); 0: not stamped


class Subscription:
    """A bounded FIFO of samples; ``offer`` runs on the loop thread and never blocks."""

    def __init__(
        self, maxsize: int = 1024, overflow: Overflow = Overflow.DROP_OLDEST, notify: asyncio.Event | None = None
    ) -> None:
        if maxsize < 1:
            raise ValueError("maxsize must be >= 1")
        self.maxsize, self.overflow = maxsize, overflow
        self.notify = notify  # set on every offer: lets one task wait on several subscriptions
        self._items: deque[Sample] = deque()
        self._ready = asyncio.Event()
        self.received = 0
        self.dropped = 0
        self.closed = False

    def offer(self, sample: Sample) -> None:
        if self.closed:
            return
        self.received += 1
        if len(self._items) >= self.maxsize:
            self.dropped += 1
            if self.overflow is Overflow.DROP_NEWEST:
                return
            self._items.popleft()
        self._items.append(sample)
        self._ready.set()
        if self.notify is not None:
            self.notify.set()

    def get_nowait(self) -> Sample | None:
        if not self._items:
            return None
        item = self._items.popleft()
        if not self._items:
            self._ready.clear()
        return item

    def drain(self) -> list[Sample]:
        items = list(self._items)
        self._items.clear()
        self._ready.clear()
        return items

    async def get(self, timeout_s: float | None = None) -> Sample:
        """The next sample; ``TimeoutError`` after ``timeout_s``."""
        while not self._items:
            async with asyncio.timeout(timeout_s):
                await self._ready.wait()
        item = self.get_nowait()
        assert item is not None
        return item

    def __len__(self) -> int:
        return len(self._items)


class Token(ABC):
    @abstractmethod
    def undeclare(self) -> None: ...


class Bus(ABC):
    """Bytes on keys. Implementations must be used from one event loop."""

    @abstractmethod
    def put(self, key: str, payload: bytes, droppable: bool = False) -> None:
        """Publish without waiting for anyone; ``droppable``: a congested path
        may drop it rather than slow the sender (what a watcher is sent)."""

    @abstractmethod
    def has_subscriber(self, key: str) -> bool:
        """Whether a subscription matching ``key`` is known here now (over
        Zenoh: the publisher's matching status, as this session's router has
        told it): a put on ``key`` then reaches someone."""

    @abstractmethod
    def subscribe(
        self,
        key_expr: str,
        maxsize: int = 1024,
        overflow: Overflow = Overflow.DROP_OLDEST,
        notify: asyncio.Event | None = None,
        admit: Admit | None = None,
    ) -> Subscription:
        """Samples of every key matching ``key_expr``, from now on; only those
        that ``admit`` keeps, if given (called before queuing, on the
        producer's thread)."""

    @abstractmethod
    def declare_token(self, key: str) -> Token:
        """Say "I am alive" on ``key`` until undeclared or the process dies."""

    @abstractmethod
    def watch_alive(self, key_expr: str, notify: asyncio.Event | None = None) -> Subscription:
        """Liveliness samples (``alive`` True or False) of matching tokens,
        starting with the tokens alive now."""

    @abstractmethod
    async def alive_now(self, key_expr: str, timeout_s: float = 5.0) -> list[str]:
        """The keys of the liveliness tokens matching ``key_expr`` that are alive
        now (as the router knows them, over Zenoh), sorted; whatever answered
        within ``timeout_s``."""

    @abstractmethod
    async def aclose(self) -> None:
        """Undeclare everything and close."""
