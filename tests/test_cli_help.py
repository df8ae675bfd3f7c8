"""The command line as users expect it: help and defaults for every option of
every verb, the exit statuses in every --help, --version, and -v / -q after the verb."""

from __future__ import annotations

import argparse
import logging
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from swarm.cli import _parser
from swarm.drivers import console
from swarm.outputs import provenance

ROOT = Path(__file__).resolve().parents[1]


def _swarm(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "swarm.cli", *args], capture_output=True, text=True, timeout=60)


def _verbs(p: argparse.ArgumentParser, path: tuple[str, ...] = ("swarm",)) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    yield " ".join(path), p
    for action in p._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _verbs(sub, (*path, name))


VERBS = dict(_verbs(_parser()))


def _shown(action: argparse.Action) -> bool:
    return action.help != argparse.SUPPRESS and not isinstance(action, argparse._SubParsersAction)


def test_the_verbs_are_all_there() -> None:
    assert {"swarm run", "swarm sweep", "swarm plot", "swarm world", "swarm agent", "swarm deploy certs"} <= set(VERBS)


@pytest.mark.parametrize("verb", sorted(VERBS))
def test_every_option_has_help_and_shows_its_default(verb: str) -> None:
    p = VERBS[verb]
    text = p.format_help()
    for action in filter(_shown, p._actions):
        assert action.help and len(action.help) > 10, f"{verb} {action.option_strings or action.dest}: no help"
        meaningful = action.default not in (None, False, [], argparse.SUPPRESS)
        if action.option_strings and meaningful:
            assert f"(default: {action.default})" in " ".join(text.split()), f"{verb} {action.option_strings}"


@pytest.mark.parametrize("verb", sorted(VERBS))
def test_every_help_ends_with_the_exit_statuses(verb: str) -> None:
    text = " ".join(VERBS[verb].format_help().split())
    assert "exit status: 0 done, 1 failed" in text and "2 bad input" in text and "130 interrupted" in text


def test_the_help_of_run_as_a_user_sees_it() -> None:
    r = _swarm("run", "--help")
    text = " ".join(r.stdout.split())
    assert r.returncode == 0
    assert "(default: zenoh)" in text and "(default: lockstep)" in text and "(default: 1)" in text
    assert "--watch-launcher" not in text  # the launcher's own options stay hidden


def test_version_prints_the_package_version_and_the_commit() -> None:
    r = _swarm("--version")
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    assert r.returncode == 0
    assert r.stdout.strip() == f"swarm {provenance.version()} (commit {head})"
    assert provenance.version() and len(head) == 40


@pytest.mark.parametrize(
    "argv, level",
    [
        (["run"], None),
        (["run", "-v"], logging.DEBUG),
        (["-v", "run"], logging.DEBUG),
        (["run", "--quiet"], logging.WARNING),
        (["-q", "sweep", "s.toml", "-v"], logging.DEBUG),  # the verb's own flag wins
        (["deploy", "certs", "kit", "--uavs", "a", "-q"], logging.WARNING),
        (["agent", "s.toml", "--id", "uav-1", "-v"], logging.DEBUG),
    ],
)
def test_v_and_q_are_taken_before_and_after_the_verb(argv: list[str], level: int | None) -> None:
    assert getattr(_parser().parse_args(argv), "log_level", None) == level


def test_v_and_q_together_are_refused() -> None:
    r = _swarm("run", "-v", "-q")
    assert r.returncode == 2 and "not allowed with argument" in r.stderr


@pytest.fixture
def clean_logging() -> Iterator[logging.Logger]:
    """The root logger and our levels restored after the test (which clears the root's handlers)."""
    root = logging.getLogger()
    saved = (root.handlers[:], root.level, {n: logging.getLogger(n).level for n in console.OUR_LOGGERS})
    configured = console._configured[:]
    yield root
    root.handlers[:] = saved[0]
    root.setLevel(saved[1])
    for name, lvl in saved[2].items():
        logging.getLogger(name).setLevel(lvl)
    console._configured[:] = configured


def test_the_level_is_our_loggers_only(clean_logging: logging.Logger) -> None:
    clean_logging.handlers.clear()  # as in a fresh process
    dask_level = logging.getLogger("distributed.worker").getEffectiveLevel()  # INFO once a test imported Dask
    console.configure(logging.DEBUG)
    assert [logging.getLogger(n).getEffectiveLevel() for n in ("swarm.cli", "agents.brain", "netem.model")] == [10] * 3
    assert logging.getLogger("a.third.party").getEffectiveLevel() == logging.WARNING  # third parties stay quiet
    assert logging.getLogger("distributed.worker").getEffectiveLevel() == dask_level  # and as they set themselves
    assert [type(h) for h in clean_logging.handlers] == [console.ConsoleHandler]
    console.configure(logging.WARNING)  # again: one handler still, the new level
    assert len(clean_logging.handlers) == 1 and logging.getLogger("swarm").level == logging.WARNING
    assert console.child_flags() == ["-q"]


def test_a_root_logger_someone_else_set_up_keeps_its_handlers(clean_logging: logging.Logger) -> None:
    theirs = logging.StreamHandler()
    clean_logging.handlers[:] = [theirs]
    console.configure(logging.DEBUG)
    assert clean_logging.handlers == [theirs] and logging.getLogger("swarm").level == logging.DEBUG


@pytest.mark.parametrize("level, flags", [(None, []), (logging.INFO, []), (logging.DEBUG, ["-v"]), (logging.WARNING, ["-q"])])
def test_a_child_gets_its_launchers_level_after_the_verb(level: int | None, flags: list[str]) -> None:
    from swarm.drivers.runtime.launcher import _agent_argv

    fields = {"scenario": "s.toml", "run_id": "r1", "mode": "lockstep", "zenoh_config": None,
              "connect": "tcp/127.0.0.1:1", "id": ["uav-1"], "log_level": level}
    argv = _agent_argv(fields)
    assert argv[:2] == ["agent", "s.toml"] and [a for a in argv if a in ("-v", "-q")] == flags
    assert getattr(_parser().parse_args(argv), "log_level", None) == (None if level == logging.INFO else level)
