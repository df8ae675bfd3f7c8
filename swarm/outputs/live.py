"""The live view: the recording's channels served over Foxglove's WebSocket protocol.

:class:`LiveServer` starts the Foxglove SDK's WebSocket server on a context
of its own and logs each :class:`~swarm.protocol.frame.Frame` on the same
topics and schemas as ``mission.mcap`` (:mod:`swarm.outputs.channels`), with
the maps as one byte a cell (``/maps/<uav>``; the exact float grids are the
recording's). In Foxglove: *Open connection*, *Foxglove WebSocket*,
``ws://HOST:PORT``, and the layout of the recordings
(``deploy/foxglove-layout.json``).

A viewer that connects late gets the static scene (``/scene/areas``, which
the recording logs once) again: the server's listener marks a subscription
to it, and the next frame logs it anew. The server holds at most
``BACKLOG`` messages for a slow client and drops the oldest, so a viewer
never slows the run. Messages carry mission time (step * dt_s).
"""

from __future__ import annotations

import logging
import threading

import foxglove
from foxglove import Context
from foxglove.websocket import ChannelView, Client, ServerListener

from swarm.config.types import Scenario
from swarm.outputs import recording as names
from swarm.outputs.channels import FrameChannels
from swarm.protocol.frame import Frame

log = logging.getLogger(__name__)
BACKLOG = 4096  # messages per client (a step of 64 UAVs with maps is about 70)
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765  # Foxglove's own default


class _Listener(ServerListener):
    """Notes a subscription to the static scene (on the server's thread)."""

    def __init__(self) -> None:
        self.areas_wanted = threading.Event()

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        if channel.topic == names.TOPIC_AREAS:
            self.areas_wanted.set()


class LiveServer:
    """A Foxglove WebSocket server showing a run: :meth:`frame` each step, then :meth:`close`."""

    def __init__(self, sc: Scenario, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT) -> None:
        self.ctx = Context()
        self.channels = FrameChannels(self.ctx, sc, "shown")
        self.listener = _Listener()
        self.server = foxglove.start_server(name=f"swarm: {sc.name}", host=host, port=port, context=self.ctx,
                                            server_listener=self.listener, message_backlog_size=BACKLOG)
        self.host, self.frames = host, 0
        log.info("live view at ws://%s:%d (Foxglove: Open connection, Foxglove WebSocket)", host, self.port)

    @property
    def port(self) -> int:
        return int(self.server.port)

    def frame(self, f: Frame) -> None:
        if self.listener.areas_wanted.is_set():
            self.listener.areas_wanted.clear()
            self.channels.log_areas(names.nanoseconds(f.t_s))
        self.channels.frame(f)
        self.frames += 1

    def close(self) -> None:
        self.server.stop()
        log.info("live view closed after %d frames", self.frames)
