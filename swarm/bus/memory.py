"""The in-memory bus: every subscriber in this process, delivery immediate and in order.

Key expressions match as Zenoh's do: chunks separated by ``/``, ``*``
matches one chunk, ``**`` any number of chunks.
"""

from __future__ import annotations

import asyncio

from swarm.bus.base import Admit, Bus, Overflow, Sample, Subscription, Token


def key_matches(key_expr: str, key: str) -> bool:
    """Zenoh-style matching of one concrete key against an expression."""
    return _match(key_expr.split("/"), key.split("/"))


def _match(pattern: list[str], chunks: list[str]) -> bool:
    if not pattern:
        return not chunks
    head, rest = pattern[0], pattern[1:]
    if head == "**":
        return any(_match(rest, chunks[i:]) for i in range(len(chunks) + 1))
    if not chunks:
        return False
    return (head == "*" or head == chunks[0]) and _match(rest, chunks[1:])


class _MemoryToken(Token):
    def __init__(self, bus: "MemoryBus", key: str) -> None:
        self.bus, self.key, self.declared = bus, key, True

    def undeclare(self) -> None:
        if self.declared:
            self.declared = False
            self.bus._release(self.key)


class MemoryBus(Bus):
    """All subscribers in this process; delivery is immediate and in order."""

    def __init__(self) -> None:
        self._subs: list[tuple[str, Subscription, Admit | None]] = []
        self._watches: list[tuple[str, Subscription]] = []
        self._tokens: dict[str, int] = {}  # key -> tokens declared on it; alive while > 0 (as Zenoh)

    def put(self, key: str, payload: bytes, droppable: bool = False) -> None:
        for expr, sub, admit in list(self._subs):
            if key_matches(expr, key) and (admit is None or admit(key, payload)):
                sub.offer(Sample(key, payload))

    def has_subscriber(self, key: str) -> bool:
        return any(key_matches(expr, key) for expr, _, _ in self._subs)

    def subscribe(
        self,
        key_expr: str,
        maxsize: int = 1024,
        overflow: Overflow = Overflow.DROP_OLDEST,
        notify: asyncio.Event | None = None,
        admit: Admit | None = None,
    ) -> Subscription:
        sub = Subscription(maxsize, overflow, notify)
        self._subs.append((key_expr, sub, admit))
        return sub

    def declare_token(self, key: str) -> Token:
        self._tokens[key] = self._tokens.get(key, 0) + 1
        if self._tokens[key] == 1:
            self._publish_alive(key, True)
        return _MemoryToken(self, key)

    def watch_alive(self, key_expr: str, notify: asyncio.Event | None = None) -> Subscription:
        sub = Subscription(4096, Overflow.DROP_NEWEST, notify)
        for key in sorted(self._tokens):
            if key_matches(key_expr, key):
                sub.offer(Sample(key, b"", True))
        self._watches.append((key_expr, sub))
        return sub

    async def alive_now(self, key_expr: str, timeout_s: float = 5.0) -> list[str]:
        return sorted(k for k in self._tokens if key_matches(key_expr, k))

    def _release(self, key: str) -> None:
        self._tokens[key] -= 1
        if self._tokens[key] == 0:
            del self._tokens[key]
            self._publish_alive(key, False)

    def _publish_alive(self, key: str, alive: bool) -> None:
        for expr, sub in self._watches:
            if key_matches(expr, key):
                sub.offer(Sample(key, b"", alive))

    async def aclose(self) -> None:
        for sub in [s for _, s, _ in self._subs] + [s for _, s in self._watches]:
            sub.closed = True
        self._subs.clear()
        self._watches.clear()
