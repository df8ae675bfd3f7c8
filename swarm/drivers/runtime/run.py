"""`swarm run --runner zenoh`: the launcher's side of a run over Zenoh (the processes' own mains are in :mod:`.child`)."""

from __future__ import annotations

import asyncio
import logging
import sys
from pathlib import Path
from typing import Any

from swarm.config.types import Scenario
from swarm.config.vocab import TimeMode
from swarm.drivers.console import StatusLine
from swarm.drivers.live import LiveSpec
from swarm.drivers.runtime.common import install_stop_signals
from swarm.drivers.runtime.launcher import ProcessFailed, open_swarm
from swarm.outputs.recording import RecordLevel

log = logging.getLogger(__name__)


class ProgressLine:
    """One live line on a terminal (log lines clear and redraw it:
    :class:`~swarm.drivers.console.StatusLine`); a log line every 10 % elsewhere."""

    def __init__(self, steps: int) -> None:
        self.steps = steps
        self.line = StatusLine(sys.stderr)
        self.last_decile = -1

    def __call__(self, p: dict[str, Any]) -> None:
        text = (
            f"step {p['step']}/{self.steps}  t = {p['t_s']:.1f} s  "
            f"targets found {len(p['found'])}/{p['targets']}  agents alive {len(p['alive'])}"
        )
        if self.line.tty:
            self.line.show(text)
        elif (decile := 10 * p["step"] // max(self.steps, 1)) > self.last_decile:
            self.last_decile = decile
            log.info("%s", text)

    def close(self) -> None:
        self.line.close()


async def run_zenoh(
    sc: Scenario, out: Path, mode: TimeMode, zenoh_config: str | None, agents_per_process: int = 1, secure: bool = False,
    record: RecordLevel = "none", live: LiveSpec | None = None, pace: float | None = None,
) -> dict[str, Any] | None:
    """Run a swarm of processes; the summary, or None if a process failed
    (``record``: the world's recording, ``mission.mcap``; ``live``: a viewer
    process serving the live view, and ``pace`` the lockstep's: :mod:`swarm.drivers.live`)."""
    stop = asyncio.Event()
    install_stop_signals(stop)
    line = ProgressLine(sc.mission.steps)
    try:
        async with open_swarm(sc, out, mode, zenoh_config, agents_per_process, secure, record, live, pace) as swarm:
            finished = asyncio.create_task(swarm.wait_finished(float("inf"), line))
            stopped = asyncio.create_task(stop.wait())
            await asyncio.wait({finished, stopped}, return_when=asyncio.FIRST_COMPLETED)
            line.close()
            if not finished.done():
                log.warning("interrupted: stopping the swarm")
                finished.cancel()
                await swarm.stop("interrupted")
            else:
                stopped.cancel()
                finished.result()
            return swarm.summary()
    except ProcessFailed as e:
        line.close()
        log.error("%s", e)
        return None
    except FileNotFoundError:
        log.error("the run ended without a summary; see the logs in %s", out / "logs")
        return None
