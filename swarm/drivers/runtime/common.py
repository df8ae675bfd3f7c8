"""What the world and agent processes share: the inbound boundary, membership,
waiting with a deadline."""

from __future__ import annotations

import asyncio
import logging
import resource
import signal
import sys
from dataclasses import dataclass, field
from typing import Any, Callable

from swarm.bus.base import Sample, Subscription
from swarm.core.memo import keep
from swarm.protocol import keys, wire

log = logging.getLogger(__name__)
LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"  # every process's log lines
STEP_TIMEOUT_S = 30.0  # a lockstep wait longer than this is a failure, not a slow step
STARTUP_TIMEOUT_S = 60.0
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


@dataclass
class BadInput:
    """Counts the messages dropped at the inbound boundary, per key kind and cause;
    logs the first of each kind."""

    counts: dict[str, int] = field(default_factory=dict)

    def drop(self, kind: str, cause: str, detail: str) -> None:
        name = f"{kind}/{cause}"
        if name not in self.counts:
            log.warning("dropped a bad %s message (%s): %s; further ones are only counted", kind, cause, detail)
        self.counts[name] = self.counts.get(name, 0) + 1

    shared: SharedDecodes | None = None  # agents hosted in one process decode each radio payload once

    def decode(self, kind: wire.Kind, sample: Sample, claimed: Callable[[Any], str] | None = None) -> Any | None:
        """The decoded message, or None (counted) if it is bad or if the name it
        claims is not the one its key ends with."""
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


async def wait_for(
    notify: asyncio.Event,
    ready: Callable[[], bool],
    timeout_s: float,
    what: Callable[[], str],
) -> None:
    """Call ``ready`` after every wake-up of ``notify`` until it holds; raise
    RuntimeFailure naming ``what()`` is missing after ``timeout_s``."""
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
            await asyncio.wait_for(notify.wait(), left)
        except TimeoutError:
            pass


def install_stop_signals(stop: asyncio.Event) -> None:
    """SIGINT and SIGTERM set ``stop`` instead of raising in the middle of a step."""
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
