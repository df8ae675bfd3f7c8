"""The live view of a running swarm (``swarm run --live [PORT]``).

Both runners hang a :class:`LiveSink` on the recorder, beside the
recording: it makes each step's frame with the recording's
:class:`~swarm.drivers.recording.FrameMaker` and hands it on. In process it
goes straight to a :class:`~swarm.outputs.live.LiveServer` (Foxglove's
WebSocket server). Over Zenoh the world publishes it on the run's ``view``
key (:mod:`swarm.protocol.view`) while a viewer's liveliness token is there,
and the viewer process (``swarm view``, which the launcher starts) serves it;
nothing of it reaches the agents, and nothing is built while nobody watches
(the events' state is kept, so a viewer that comes late is told the right
ones).

A lockstep run goes as fast as it can, a hundred times real time for the
default mission: too fast to watch. With ``--live`` it is paced
(:class:`Pacer`) at ``--pace`` times real time (1 unless given; 0: not
paced), which changes its wall time and none of its bits. Realtime mode
runs at the wall clock's pace anyway.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from swarm.config.types import Scenario
from swarm.drivers.recording import FrameMaker
from swarm.outputs.live import DEFAULT_HOST, DEFAULT_PORT
from swarm.protocol.frame import Frame
from swarm.protocol.messages import AgentReport
from swarm.world.truth import Truth

DEFAULT_PACE = 1.0  # lockstep with a live view: real time


@dataclass(frozen=True)
class LiveSpec:
    """Where the live view listens."""

    port: int = DEFAULT_PORT
    host: str = DEFAULT_HOST


class LiveSink:
    """A recorder sink: each step's frame to ``show`` while ``watched()``."""

    def __init__(self, sc: Scenario, show: Callable[[Frame], None], watched: Callable[[], bool] = lambda: True) -> None:
        self.maker = FrameMaker(sc, with_maps=True)
        self.show, self.watched = show, watched
        self.shown = 0

    def __call__(self, truth: Truth, reports: Mapping[str, AgentReport]) -> None:
        if self.watched():
            self.show(self.maker.frame(truth, reports))
            self.shown += 1
        else:  # nobody watches: only what the next frame's events are told from
            self.maker.skip(truth, reports)


class Pacer:
    """Lockstep at most ``speed`` times real time: step k begins no earlier
    than ``start + k * dt_s / speed`` (absolute times: a slow step is caught up)."""

    def __init__(self, dt_s: float, speed: float | None) -> None:
        self.period_s = dt_s / speed if speed else 0.0
        self.start: tuple[float, int] | None = None  # (clock, step) of the first step paced

    def delay_s(self, step: int, now_s: float) -> float:
        """How long to wait before ``step`` begins, at clock time ``now_s``."""
        if self.period_s <= 0.0:
            return 0.0
        if self.start is None:
            self.start = (now_s, step)
        return max(0.0, self.start[0] + (step - self.start[1]) * self.period_s - now_s)
