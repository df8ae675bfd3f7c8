"""A ``swarm sweep`` killed outright (SIGKILL: no handler runs) leaves no process behind.

The processes are found through ``/proc/<pid>/task/*/children`` (Linux), and
each is known by its pid and start time, so a pid the system hands out again
is not taken for a survivor.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux's /proc")

TINY = """
seeds = 2
[set]
"mission.duration_s" = 300
[grid]
"network.loss" = [0.0, 0.3]
"""
START_S = 120.0  # for the sweep to start its pool (or its swarm): generous, on a loaded machine
GONE_S = 20.0  # for every process of the sweep to end once it is killed


def _stat(pid: int) -> tuple[str, str] | None:
    """The process's state letter and start time (clock ticks after boot); None if it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()  # after "pid (comm) "
    return fields[0], fields[19]


def _children(pid: int) -> set[int]:
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*/children"):
        try:
            out |= {int(c) for c in task.read_text().split()}
        except OSError:  # the thread ended meanwhile
            pass
    return out


def _descendants(pid: int) -> dict[int, str]:
    """Every live process under ``pid``, with its start time."""
    found: dict[int, str] = {}
    todo = list(_children(pid))
    while todo:
        child = todo.pop()
        stat = _stat(child)
        if stat is not None and stat[0] != "Z" and child not in found:
            found[child] = stat[1]
            todo.extend(_children(child))
    return found


def _alive(procs: dict[int, str]) -> dict[int, str]:
    """Those of ``procs`` still running (a zombie has ended; a new start time is another process)."""
    return {p: t for p, t in procs.items() if (s := _stat(p)) is not None and s[0] != "Z" and s[1] == t}


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _wait_for(proc: subprocess.Popen[bytes], enough: int, log: Path) -> dict[int, str]:
    """The sweep's processes, once there are ``enough`` of them."""
    deadline = time.monotonic() + START_S
    while time.monotonic() < deadline and proc.poll() is None:
        procs = _descendants(proc.pid)
        if len(procs) >= enough:
            return procs
        time.sleep(0.05)
    raise AssertionError(f"not {enough} processes under the sweep within {START_S} s\n{log.read_text()[-3000:]}")


@pytest.mark.parametrize("runner, jobs, enough", [
    ("inproc", 2, 3),  # multiprocessing's resource tracker and the pool's two workers
    ("zenoh", 1, 6),  # the tracker, a worker, and its swarm: the world, the fork server, two agents
])
def test_a_sweep_killed_by_sigkill_leaves_no_process_behind(runner: str, jobs: int, enough: int,
                                                            tmp_path: Path) -> None:
    file = tmp_path / "tiny.toml"
    file.write_text(TINY)
    log = tmp_path / "sweep.log"
    cmd = [sys.executable, "-m", "swarm.cli", "sweep", str(file), "--out", str(tmp_path / "out"),
           "--jobs", str(jobs), "--runner", runner]
    with open(log, "wb") as fh:  # a session of its own: the cleanup below ends only what this test started
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=fh, stderr=fh, start_new_session=True)
    procs: dict[int, str] = {}
    try:
        procs = _wait_for(proc, enough, log)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        deadline = time.monotonic() + GONE_S
        while _alive(procs) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = {p: _cmdline(p) for p in _alive(procs)}
        assert not left, f"still running {GONE_S} s after the sweep was killed: {left}"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        for pid in _alive(procs):  # only a failed test gets here: end the survivors it started
            os.kill(pid, signal.SIGKILL)


WATCHER = """
import os, subprocess, sys, time
code = "import sys; from swarm.sweep.lifeline import watch_parent; watch_parent(int(sys.argv[1]))"
child = subprocess.Popen([sys.executable, "-c", code, str(os.getpid())])
print(child.pid, flush=True)
time.sleep(600)
"""


def test_without_the_parent_death_signal_a_worker_sees_its_parent_go() -> None:
    """The portable watch (what a worker runs where prctl is not there), on its own."""
    parent = subprocess.Popen([sys.executable, "-c", WATCHER], stdout=subprocess.PIPE, text=True,
                              start_new_session=True)
    child: dict[int, str] = {}
    try:
        assert parent.stdout is not None
        pid = int(parent.stdout.readline())
        stat = _stat(pid)
        assert stat is not None
        child = {pid: stat[1]}
        time.sleep(0.5)  # let it begin to watch (had it not, it would exit at once all the same)
        assert _alive(child)
        parent.kill()
        parent.wait(10)
        deadline = time.monotonic() + GONE_S
        while _alive(child) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(child)
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait(10)
        if parent.stdout is not None:
            parent.stdout.close()
        for pid in _alive(child):
            os.kill(pid, signal.SIGKILL)
