"""The progress line and the log lines share the terminal: a log line clears
the progress line first and draws it again after; off a terminal, no
carriage-return tricks."""

from __future__ import annotations

import io
import logging
from collections.abc import Iterator

import pytest

from swarm.drivers.console import ConsoleHandler, StatusLine
from swarm.drivers.runtime.run import ProgressLine


class FakeTerminal(io.StringIO):
    """A stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def screen(text: str) -> list[str]:
    """What a terminal shows for ``text``: each carriage return goes back to the
    line's start and overwrites, each newline starts a line (trailing blanks dropped)."""
    lines, line, col = [], [], 0
    for ch in text:
        if ch == "\n":
            lines.append("".join(line).rstrip())
            line, col = [], 0
        elif ch == "\r":
            col = 0
        else:
            line[col:col + 1] = [ch]
            col += 1
    return [*lines, "".join(line).rstrip()]


@pytest.fixture
def logger() -> Iterator[logging.Logger]:
    """A logger of ours whose lines go to a ConsoleHandler on the stream the test sets."""
    log = logging.getLogger("swarm.test_console")
    log.propagate, log.level = False, logging.DEBUG
    yield log
    log.handlers.clear()
    log.propagate = True
    StatusLine.active = None


def _attach(log: logging.Logger, stream: io.StringIO) -> None:
    handler = ConsoleHandler(stream)
    handler.setFormatter(logging.Formatter("%(levelname)s %(message)s"))
    log.addHandler(handler)


def test_a_log_line_clears_the_progress_line_and_redraws_it(logger: logging.Logger) -> None:
    term = FakeTerminal()
    _attach(logger, term)
    line = StatusLine(term)
    line.show("step 10/100  targets found 0/3")
    logger.warning("uav-2 died")
    assert screen(term.getvalue()) == ["WARNING uav-2 died", "step 10/100  targets found 0/3"]
    line.show("step 20/100")  # shorter than before: no leftovers
    logger.info("found t1")
    line.close()
    assert screen(term.getvalue()) == ["WARNING uav-2 died", "INFO found t1", "step 20/100", ""]


def test_without_a_progress_line_a_log_line_is_written_as_is(logger: logging.Logger) -> None:
    term = FakeTerminal()
    _attach(logger, term)
    logger.info("hello")
    StatusLine(term).close()
    logger.info("again")
    assert term.getvalue() == "INFO hello\nINFO again\n"


def test_off_a_terminal_the_progress_is_a_log_line_every_tenth(logger: logging.Logger,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    pipe = io.StringIO()  # not a terminal
    monkeypatch.setattr("sys.stderr", pipe)
    monkeypatch.setattr("swarm.drivers.runtime.run.log", logger)
    _attach(logger, pipe)
    progress = ProgressLine(steps=100)
    for k in range(0, 100, 5):
        progress({"step": k, "t_s": 0.3 * k, "found": [], "targets": 3, "alive": ["uav-1"]})
    progress.close()
    text = pipe.getvalue()
    assert "\r" not in text
    assert [ln.split()[2] for ln in text.splitlines()] == [f"{k}/100" for k in range(0, 100, 10)]


def test_on_a_terminal_the_progress_is_one_line_rewritten(logger: logging.Logger, monkeypatch: pytest.MonkeyPatch) -> None:
    term = FakeTerminal()
    monkeypatch.setattr("sys.stderr", term)
    _attach(logger, term)
    progress = ProgressLine(steps=50)
    for k in (1, 2, 3):
        progress({"step": k, "t_s": 0.3 * k, "found": ["t1"] if k > 1 else [], "targets": 3, "alive": ["uav-1"]})
        if k == 2:
            logger.warning("a bad message dropped")
    progress.close()
    shown = screen(term.getvalue())
    assert shown[0] == "WARNING a bad message dropped"
    assert shown[1].startswith("step 3/50  t = 0.9 s  targets found 1/3") and shown[2:] == [""]


def test_a_line_off_the_terminal_leaves_the_terminals_line_coordinated(logger: logging.Logger) -> None:
    term = FakeTerminal()
    _attach(logger, term)
    sweep = StatusLine(term)
    sweep.show("sweep loss: 1/4 runs")
    run = StatusLine(io.StringIO())  # a run of the sweep whose stderr is a buffer
    run.show("step 3/20")
    run.close()
    logger.warning("run 2 failed")
    assert screen(term.getvalue()) == ["WARNING run 2 failed", "sweep loss: 1/4 runs"]


def test_the_sweeps_progress_is_redrawn_after_a_log_line(logger: logging.Logger) -> None:
    from swarm.sweep.progress import Progress

    term = FakeTerminal()
    _attach(logger, term)
    progress = Progress("loss", 4, 0, term)
    progress.update(True)
    logger.warning("run 2 failed")
    progress.update(False)
    progress.close()
    shown = screen(term.getvalue())
    assert shown[0] == "WARNING run 2 failed" and shown[1].startswith("sweep loss: 2/4 runs, 1 failed") and shown[2:] == [""]
