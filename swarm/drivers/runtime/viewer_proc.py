"""The viewer process (``swarm view``): a run's live view over Zenoh.

It declares a viewer's liveliness token (``swarm/<run>/viewer/<name>``; the
world publishes frames only while one is there), subscribes to the run's
``view`` key, checks each frame against the scenario
(:func:`swarm.protocol.view.decode_frame`: a bad one is counted and
dropped, as every inbound message is) and shows it on a Foxglove WebSocket
server (:class:`~swarm.outputs.live.LiveServer`). It needs nothing from the
agents, and a run does not wait for it: it may come and go at any step. It
ends when the world's token goes (the run is over), when the launcher's
does (``--watch-launcher``), or on SIGINT/SIGTERM.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os

from swarm.bus.base import Bus, Overflow, Sample
from swarm.config.types import Scenario
from swarm.drivers.runtime.common import BadInput, Membership, install_stop_signals
from swarm.outputs.live import LiveServer
from swarm.protocol import checks, keys, view, wire

log = logging.getLogger(__name__)
QUEUE = 64  # frames held between two looks: the newest kept (a viewer shows the present)
POLL_S = 0.5


class Viewer:
    def __init__(self, sc: Scenario, run_id: str, bus: Bus, server: LiveServer, watch_launcher: bool) -> None:
        self.server, self.watch_launcher = server, watch_launcher
        self.notify = asyncio.Event()
        self.stop = asyncio.Event()
        self.sub = bus.subscribe(keys.view(run_id), QUEUE, Overflow.DROP_OLDEST, self.notify)
        self.members = Membership(bus.watch_alive(keys.all_of(run_id, "alive"), self.notify))
        self.facts = checks.RunFacts.of(sc)
        self.bad = BadInput()
        self.last_step = -1

    def over(self) -> bool:
        self.members.update()
        if "world" in self.members.dead:
            log.info("the world is gone: the run is over")
            return True
        return self.watch_launcher and "launcher" in self.members.dead

    def show(self, sample: Sample) -> None:
        try:
            frame = view.decode_frame(sample.payload, self.facts)
        except wire.WireError as e:
            self.bad.drop("view", e.cause, e.detail)
            return
        if frame.step <= self.last_step:
            self.bad.drop("view", "stale", f"step {frame.step} after {self.last_step}")
            return
        self.last_step = frame.step
        self.server.frame(frame)

    async def serve(self) -> None:
        while not self.stop.is_set() and not self.over():
            for s in self.sub.drain():
                self.show(s)
            self.notify.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self.notify.wait(), POLL_S)


async def run_viewer(sc: Scenario, run_id: str, bus: Bus, host: str, port: int, watch_launcher: bool = False) -> int:
    try:
        server = LiveServer(sc, host, port)
    except RuntimeError as e:  # the port is taken
        log.error("viewer: cannot serve on %s:%d: %s", host, port, e)
        return 2
    viewer = Viewer(sc, run_id, bus, server, watch_launcher)
    install_stop_signals(viewer.stop, viewer.notify)
    token = bus.declare_token(keys.viewer(run_id, f"viewer-{os.getpid()}"))
    try:
        await viewer.serve()
    finally:
        token.undeclare()
        server.close()
        if viewer.bad.counts:
            log.warning("viewer: bad input %s", dict(sorted(viewer.bad.counts.items())))
    return 0
