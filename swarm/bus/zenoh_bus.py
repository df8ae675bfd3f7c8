"""The bus over Eclipse Zenoh (zenoh-python, which has no asyncio API).

Zenoh calls our handlers on its own threads. A handler does one thing: hand
the sample to the event loop with ``loop.call_soon_threadsafe`` into the
subscription's bounded queue (see :class:`swarm.bus.Subscription`), if the
subscription's admission filter, called first on that thread, keeps it
(batched: one wake-up of the loop for a burst); it never blocks and never
calls Zenoh. Publishers are declared once per key, reliable
and with ``CongestionControl.BLOCK`` so that lockstep traffic is never
dropped silently at the sender. Sessions are opened with explicit endpoints
and multicast scouting off, and always closed (a process that exits with
callbacks declared and its session open hangs: zenoh-python#434).
"""

from __future__ import annotations

import asyncio
import json
import logging
import threading
import time
from collections import deque
from typing import Any, Mapping, Sequence

import zenoh

from swarm.bus.base import Admit, Bus, Overflow, Sample, Subscription, Token

log = logging.getLogger(__name__)
SessionError = zenoh.ZError  # a session that cannot open: no router there, or refused (TLS)


def make_config(
    mode: str | None = None,
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    config_file: str | None = None,
    connect_timeout_ms: int | None = None,
    settings: Mapping[str, Any] | None = None,
) -> zenoh.Config:
    """A Zenoh config: ``config_file``'s settings (or, without one, client
    mode and multicast scouting off), then what the caller gives, which wins:
    ``mode``, ``connect`` / ``listen`` endpoints, and ``settings`` (config
    path -> value, e.g. ``{"transport/link/tls/enable_mtls": True}``). Pass
    only what the user asked for: a command line's defaults must not
    replace the file's values."""
    conf = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    if not config_file:
        conf.insert_json5("mode", json.dumps(mode or "client"))
        conf.insert_json5("scouting/multicast/enabled", "false")
    elif mode:
        conf.insert_json5("mode", json.dumps(mode))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if connect_timeout_ms is not None:  # keep trying, every 50-200 ms, a router that is still starting
        conf.insert_json5("connect/timeout_ms", str(int(connect_timeout_ms)))
        conf.insert_json5("connect/retry", "{period_init_ms: 50, period_max_ms: 200, period_increase_factor: 1.5}")
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if mode == "router" and not config_file:
        conf.insert_json5("scouting/delay", "0")
    for path, value in (settings or {}).items():
        conf.insert_json5(path, json.dumps(value))
    return conf


def listen_endpoints(conf: zenoh.Config) -> list[str]:
    """The endpoints a config listens on, if it names them (Zenoh's default
    is a table per mode, which names none)."""
    got = json.loads(conf.get_json("listen/endpoints"))
    return list(got) if isinstance(got, list) else []


def config_document(conf: zenoh.Config) -> dict[str, Any]:
    """The whole config as a JSON document (to write a process's config file)."""
    doc: dict[str, Any] = json.loads(str(conf))
    return doc


class _ZenohToken(Token):
    def __init__(self, token: Any) -> None:
        self._token: Any = token

    def undeclare(self) -> None:
        if self._token is not None:
            self._token.undeclare()
            self._token = None


class ZenohBus(Bus):
    def __init__(self, session: zenoh.Session, loop: asyncio.AbstractEventLoop) -> None:
        self.session = session
        self.loop = loop
        self._publishers: dict[str, Any] = {}
        self._declared: list[Any] = []
        self._subs: list[Subscription] = []
        self._tokens: list[_ZenohToken] = []
        self._arrived: deque[tuple[Subscription, Sample]] = deque()  # handed over, not yet offered
        self._arm_lock = threading.Lock()
        self._armed = False  # a drain is scheduled on the loop

    @classmethod
    def open(cls, config: zenoh.Config) -> "ZenohBus":
        return cls(zenoh.open(config), asyncio.get_running_loop())

    @classmethod
    async def open_async(cls, config: zenoh.Config) -> "ZenohBus":
        """Open in a worker thread, so that a session that waits for its router
        does not block the event loop (signals are still handled)."""
        loop = asyncio.get_running_loop()
        return cls(await asyncio.to_thread(zenoh.open, config), loop)

    def put(self, key: str, payload: bytes, droppable: bool = False) -> None:
        """Reliable, and blocking on congestion (a lockstep message must not be
        lost); ``droppable``: dropped on congestion instead (a stuck viewer
        must not stall the world)."""
        self._publisher(key, droppable).put(payload)

    def _publisher(self, key: str, droppable: bool = False) -> Any:
        """The key's publisher, declared at its first use (its congestion
        control is the first use's)."""
        pub = self._publishers.get(key)
        if pub is None:
            congestion = zenoh.CongestionControl.DROP if droppable else zenoh.CongestionControl.BLOCK
            pub = self.session.declare_publisher(key, congestion_control=congestion, reliability=zenoh.Reliability.RELIABLE)
            self._publishers[key] = pub
        return pub

    def has_subscriber(self, key: str) -> bool:
        return bool(self._publisher(key).matching_status.matching)

    def _handoff(self, sub: Subscription, sample: Sample) -> None:
        """Runs on a Zenoh thread: hand over to the loop, never block. Samples
        wait in one queue, and the loop is woken once for all that arrive
        before it drains them (a swarm's step is a burst of a bundle per
        peer: one wake-up, not one each)."""
        self._arrived.append((sub, sample))
        with self._arm_lock:
            if self._armed:
                return
            self._armed = True
        try:
            self.loop.call_soon_threadsafe(self._drain)
        except RuntimeError:  # the loop is closed: the process is shutting down
            pass

    def _drain(self) -> None:
        """On the loop: offer every sample arrived, in arrival order."""
        with self._arm_lock:
            self._armed = False  # (before draining: one arriving from now on wakes the loop again)
        arrived = self._arrived
        while arrived:
            sub, sample = arrived.popleft()
            sub.offer(sample)

    def subscribe(
        self,
        key_expr: str,
        maxsize: int = 1024,
        overflow: Overflow = Overflow.DROP_OLDEST,
        notify: asyncio.Event | None = None,
        admit: Admit | None = None,
    ) -> Subscription:
        sub = Subscription(maxsize, overflow, notify)

        def handler(s: zenoh.Sample) -> None:
            arrived_s = time.time()
            key, payload = str(s.key_expr), s.payload.to_bytes()
            if admit is None or admit(key, payload):
                self._handoff(sub, Sample(key, payload, True, arrived_s))

        self._declared.append(self.session.declare_subscriber(key_expr, handler))
        self._subs.append(sub)
        return sub

    def declare_token(self, key: str) -> Token:
        token = _ZenohToken(self.session.liveliness().declare_token(key))
        self._tokens.append(token)
        return token

    def watch_alive(self, key_expr: str, notify: asyncio.Event | None = None) -> Subscription:
        sub = Subscription(4096, Overflow.DROP_NEWEST, notify)

        def handler(s: zenoh.Sample) -> None:
            self._handoff(sub, Sample(str(s.key_expr), b"", s.kind == zenoh.SampleKind.PUT))

        self._declared.append(self.session.liveliness().declare_subscriber(key_expr, handler, history=True))
        self._subs.append(sub)
        return sub

    async def alive_now(self, key_expr: str, timeout_s: float = 5.0) -> list[str]:
        """A liveliness query, in a worker thread (its replies are waited for)."""

        def query() -> list[str]:
            replies = self.session.liveliness().get(key_expr, timeout=timeout_s)
            return sorted({str(r.ok.key_expr) for r in replies if r.ok is not None})

        return await asyncio.to_thread(query)

    async def aclose(self) -> None:
        """Undeclare everything, then close the session, whatever fails on the
        way (an open session with callbacks declared hangs the exit)."""
        try:
            for sub in self._subs:
                sub.closed = True
            for handle in self._tokens + self._declared + list(self._publishers.values()):
                try:
                    handle.undeclare()
                except Exception as e:  # already gone with a dead router: nothing to undo
                    log.debug("undeclare: %s", e)
        finally:
            self._tokens.clear()
            self._declared.clear()
            self._publishers.clear()
            self.session.close()
