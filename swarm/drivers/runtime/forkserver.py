"""A pre-imported parent for agent processes: a swarm's start-up without
an interpreter's imports per UAV.

A fresh interpreter (``python -m swarm.drivers.runtime.forkserver``, never
a fork of a process that has loaded Zenoh: ../shared/ZENOH.md) imports what
an agent needs, numpy and scipy's parts included, but not Zenoh, and then
forks one child per request. The child starts its own session (so it
imports Zenoh itself, after the fork) and runs ``swarm agent ...`` as a
fresh interpreter would, with the same arguments, in its own session
(``setsid``), its output in its log file. The server checks before every
fork that Zenoh is not loaded.

The launcher talks to it by lines of JSON: on stdin, ``{"name", "log",
"agent"}`` per agent process to start (``agent``: the fields of ``swarm
agent``'s arguments: scenario, run_id, mode, watch_launcher, zenoh_config,
connect, id; and log_level, the launcher's, or None); on stdout, ``{"name", "pid"}`` once started and ``{"name",
"exit"}`` when it ends (a negative exit: killed by that signal, as
``asyncio.subprocess`` says it). The launcher's side is
:mod:`swarm.drivers.runtime.forkserver_client`. The server leaves once its
stdin is closed and every child has ended: it ends those still running then
(the launcher stops its agents before it closes stdin, so these are the
orphans of a launcher that was killed).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import sys
import threading
import time
from typing import Any

from swarm.config import loader
from swarm.config.types import Scenario
from swarm.drivers import console

ORPHAN_GRACE_S = 2.0  # for children still running once stdin is closed to end on SIGTERM


# ------------------------------------------------------------------ the server
def _scenario(path: str, loaded: dict[tuple[str, int], Scenario]) -> Scenario | None:
    """The scenario at ``path``, loaded once for all the children that run it
    (a 64-UAV fleet takes 35 ms to load: once, not once a child); None if it
    cannot be loaded, for the child to load and report itself."""
    try:
        key = (path, os.stat(path).st_mtime_ns)
        if key not in loaded:
            loaded[key] = loader.load(path)
        return loaded[key]
    except Exception:  # noqa: BLE001 (the child's log says what is wrong with it)
        return None


def _child(fields: dict[str, Any], log_path: str, sc: Scenario | None = None) -> None:
    """In the forked child: a new session, output to the log, then the agent
    process's main, as ``swarm agent`` would run it."""
    os.setsid()
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGCHLD):
        signal.signal(sig, signal.SIG_DFL)
    null = os.open(os.devnull, os.O_RDONLY)
    log = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(null, 0)
    os.dup2(log, 1)
    os.dup2(log, 2)
    os.close(null)
    os.close(log)
    code = 1
    try:
        console.configure(fields.pop("log_level", None), sys.stderr)  # the launcher's level (-v, -q)
        from swarm.drivers.runtime.child import serve_child  # Zenoh loads here, in the child

        args = argparse.Namespace(**fields)
        code = asyncio.run(serve_child("agent", args, sc if sc is not None else loader.load(args.scenario)))
    except BaseException:  # noqa: BLE001 (the child's last words go to its log)
        import traceback

        traceback.print_exc()
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def _say(lock: threading.Lock, msg: dict[str, Any]) -> None:
    """One line to the launcher; none if it is gone (killed: its orphans are ended)."""
    with lock:
        try:
            sys.stdout.write(json.dumps(msg) + "\n")
            sys.stdout.flush()
        except BrokenPipeError:
            pass


def serve() -> int:
    """The server's loop (see the module)."""
    import swarm.drivers.runtime.agent_proc  # noqa: F401 (the imports a child would pay)

    names: dict[int, str] = {}
    lock = threading.Lock()
    done = threading.Event()

    def reap() -> None:
        while not (done.is_set() and not names):
            try:
                pid, status = os.waitpid(-1, 0)
            except ChildProcessError:
                if done.is_set():
                    return
                threading.Event().wait(0.02)
                continue
            code = -os.WTERMSIG(status) if os.WIFSIGNALED(status) else os.WEXITSTATUS(status)
            with lock:
                name = names.pop(pid, str(pid))
            _say(lock, {"name": name, "exit": code})

    reaper = threading.Thread(target=reap, daemon=True)
    reaper.start()
    loaded: dict[tuple[str, int], Scenario] = {}
    for line in sys.stdin:
        req = json.loads(line)
        sc = _scenario(str(req["agent"]["scenario"]), loaded)
        if "zenoh" in sys.modules:  # a fork after Zenoh is loaded hangs (ZENOH.md)
            raise RuntimeError("zenoh was loaded in the fork server")
        with lock:  # the reaper must not see the child's exit before its name is known
            pid = os.fork()
            if pid == 0:
                _child(dict(req["agent"]), str(req["log"]), sc)
            names[pid] = str(req["name"])
        _say(lock, {"name": req["name"], "pid": pid})
    done.set()
    _end_children(names, lock)
    reaper.join()
    return 0


def _end_children(names: dict[int, str], lock: threading.Lock) -> None:
    """Stdin is closed: the launcher has stopped its agents, or it is gone (killed)
    and they are orphans. End those still running: SIGTERM, then, after
    ``ORPHAN_GRACE_S``, SIGKILL (the reaper reports them as it reaps them)."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        with lock:
            running = list(names)
        if not running:
            return
        for pid in running:
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + ORPHAN_GRACE_S
        while names and time.monotonic() < deadline:
            time.sleep(0.02)


if __name__ == "__main__":
    sys.exit(serve())
