"""The sweep's progress on stderr.

On a terminal one line is rewritten in place at every finished run (a log
line clears it and draws it again: :class:`~swarm.drivers.console.StatusLine`); anywhere
else (a log file, CI) a log line is written at most every ``EVERY_S`` seconds
and once at the end. The estimate of the time left is the mean time per run
finished in this pass (so runs done in an earlier pass do not skew it) times
the runs left.
"""

from __future__ import annotations

import logging
import sys
import time
from typing import TextIO

from swarm.drivers.console import StatusLine

log = logging.getLogger(__name__)
EVERY_S = 5.0


def duration(seconds: float) -> str:
    """``42s``, ``6m30s``, ``1h02m``."""
    s = int(round(seconds))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{s % 3600 // 60:02d}m"


class Progress:
    """Counts finished runs; ``done_before`` of the ``total`` were done in an earlier pass."""

    def __init__(self, name: str, total: int, done_before: int, stream: TextIO | None = None) -> None:
        self.name, self.total, self.done_before = name, total, done_before
        self.line = StatusLine(stream or sys.stderr)
        self.tty = self.line.tty
        self.finished = self.failed = 0
        self.started = time.monotonic()
        self.last_log = self.started

    def text(self) -> str:
        elapsed = time.monotonic() - self.started
        done = self.done_before + self.finished
        line = f"sweep {self.name}: {done}/{self.total} runs, {self.failed} failed, {duration(elapsed)} elapsed"
        left = self.total - done
        if self.finished and left:
            line += f", ~{duration(elapsed / self.finished * left)} left"
        return line

    def update(self, ok: bool) -> None:
        self.finished += 1
        self.failed += not ok
        if self.tty:
            self.line.show(self.text())
        elif time.monotonic() - self.last_log >= EVERY_S:
            self.last_log = time.monotonic()
            log.info("%s", self.text())

    def close(self) -> None:
        if self.tty:
            self.line.close()
        else:
            log.info("%s", self.text())
