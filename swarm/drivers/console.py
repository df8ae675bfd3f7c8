"""What a process writes on its console: our log lines, and one live status line.

Theory of operation. :func:`configure` gives the root logger one
:class:`ConsoleHandler` (the stream: stderr, or a child's log file) and sets
the level of *our* loggers only (``swarm``, ``agents``, ``netem``): ``-v``
is DEBUG, ``-q`` WARNING, neither INFO. The root logger stays at WARNING, so
a third-party library's INFO and DEBUG lines never show, and its warnings
still do.

A :class:`StatusLine` is one line rewritten in place (``swarm run``'s
progress) at the bottom of a terminal. A log line emitted while it is on
screen would be glued to its end; so the handler, holding the status line's
lock, clears it first (carriage return, blanks, carriage return), writes the
log line, and draws it again. On a stream that is not a terminal (a file, a
pipe, CI) a status line writes nothing: no carriage-return tricks there (the
caller logs its progress now and then instead).

The level a process was configured with is passed on to the processes it
starts (:func:`child_flags`: ``swarm world -v ...``), so ``swarm run -v``
makes the world and every agent log at DEBUG too.
"""

from __future__ import annotations

import logging
import sys
import threading
from typing import TextIO

LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"  # every process's log lines
OUR_LOGGERS = ("swarm", "agents", "netem")
DEFAULT_LEVEL = logging.INFO
THIRD_PARTY_LEVEL = logging.WARNING  # the root logger's: other libraries' noise stays out

_configured: list[int] = []  # the level :func:`configure` set in this process (none: never called)


def _is_tty(stream: TextIO) -> bool:
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty())


class StatusLine:
    """One line rewritten in place on a terminal; nothing on any other stream.
    The :class:`ConsoleHandler` writing to the same stream clears and redraws it
    around each log line. One status line at a time is coordinated: the last
    opened on a terminal (a run's inside a sweep's); closed, the one before it again."""

    active: StatusLine | None = None

    def __init__(self, stream: TextIO | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = _is_tty(self.stream)
        self.text = ""  # what is on screen now ("" once cleared or closed)
        self.lock = threading.RLock()
        self._before: StatusLine | None = None
        if self.tty:
            self._before, StatusLine.active = StatusLine.active, self

    def show(self, text: str) -> None:
        """Put ``text`` on the line, in place of what was there."""
        if not self.tty:
            return
        with self.lock:
            self._blank()
            self.stream.write(text)
            self.stream.flush()
            self.text = text

    def clear(self) -> str:
        """Take the line off the screen (the cursor back at its start); what it said."""
        with self.lock:
            shown = self.text
            self._blank()
            self.text = ""
            return shown

    def close(self) -> None:
        """Leave the last text on screen and end its line; no more coordination."""
        with self.lock:
            if self.text:
                self.stream.write("\n")
                self.stream.flush()
                self.text = ""
            if StatusLine.active is self:
                StatusLine.active = self._before

    def _blank(self) -> None:
        if self.text:
            self.stream.write("\r" + " " * len(self.text) + "\r")


class ConsoleHandler(logging.StreamHandler[TextIO]):
    """A stream handler that keeps the active :class:`StatusLine` on the same
    stream intact: cleared before a log line, redrawn after it."""

    def emit(self, record: logging.LogRecord) -> None:
        status = StatusLine.active
        if status is None or status.stream is not self.stream or not status.tty:
            super().emit(record)
            return
        with status.lock:
            shown = status.clear()
            super().emit(record)
            if shown:
                status.show(shown)


def configure(level: int | None = None, stream: TextIO | None = None) -> None:
    """This process's logging: our loggers at ``level`` (default INFO) and, on
    the root logger, one :class:`ConsoleHandler` (in place of one an earlier
    call put there), the root at ``THIRD_PARTY_LEVEL``. Like
    ``logging.basicConfig``, it leaves a root logger that another owner has
    given handlers (a host application, pytest) as it is, but for our levels."""
    level = DEFAULT_LEVEL if level is None else level
    for name in OUR_LOGGERS:
        logging.getLogger(name).setLevel(level)
    _configured[:] = [level]
    root = logging.getLogger()
    ours = [h for h in root.handlers if isinstance(h, ConsoleHandler)]
    if len(ours) < len(root.handlers):
        return
    for old in ours:
        root.removeHandler(old)
    handler = ConsoleHandler(stream if stream is not None else sys.stderr)
    handler.setFormatter(logging.Formatter(LOG_FORMAT))
    root.addHandler(handler)
    root.setLevel(THIRD_PARTY_LEVEL)


def configured_level() -> int | None:
    """The level :func:`configure` set in this process; None if it never ran
    (a library use, a test): then the children log as they always did."""
    return _configured[0] if _configured else None


def level_flags(level: int | None) -> list[str]:
    """The command-line flags that give a ``swarm`` process ``level``."""
    if level is None or level == DEFAULT_LEVEL:
        return []
    return ["-v"] if level < DEFAULT_LEVEL else ["-q"]


def child_flags() -> list[str]:
    """The flags that give a child process this process's level."""
    return level_flags(configured_level())
