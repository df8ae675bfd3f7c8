"""The launcher: one router, the world process and one process per UAV.

:func:`open_swarm` is an async context manager: it opens a Zenoh router in
this process on a free loopback port (multicast scouting off), declares the
launcher's liveliness token (children started by it stop when it is gone),
writes the resolved scenario into the run folder, and starts the world and
every agent as fresh interpreters (``python -m swarm.cli world|agent``;
never a fork of a process that has loaded Zenoh), each logging into
``logs/<name>.log`` of the run folder. The :class:`LiveSwarm` it yields
follows the world's progress messages, can wait for a condition on them,
kill an agent, or stop the swarm; leaving the context stops whatever is
still running (a stop message, then SIGTERM, then SIGKILL, within 2 s).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import os
import secrets
import signal
import socket
import sys
import time
from pathlib import Path
from typing import Any, AsyncIterator, Callable

from swarm import keys, wire
from swarm import scenario as scn
from swarm.bus import Overflow
from swarm.outputs import SUMMARY, write_text_atomic
from swarm.runtime.common import BadInput
from swarm.zenoh_bus import ZenohBus, make_config

log = logging.getLogger(__name__)
STOP_GRACE_S = 1.5  # after a stop message, then SIGTERM/SIGKILL: all gone within 2 s
POLL_S = 0.05


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class ProcessFailed(RuntimeError):
    def __init__(self, name: str, code: int, log_tail: str) -> None:
        self.name, self.code, self.log_tail = name, code, log_tail
        super().__init__(f"{name} exited with status {code}; the end of its log:\n{log_tail}")


def tail(path: Path, lines: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return "(no log)"


class LiveSwarm:
    """A running swarm, seen from the launcher."""

    def __init__(self, sc: scn.Scenario, out: Path, run_id: str, endpoint: str, bus: ZenohBus) -> None:
        self.sc, self.out, self.run_id, self.endpoint, self.bus = sc, out, run_id, endpoint, bus
        self.notify = asyncio.Event()
        self.progress_sub = bus.subscribe(keys.progress(run_id), 16, Overflow.DROP_OLDEST, self.notify)
        self.progress: dict[str, Any] = {}
        self.procs: dict[str, asyncio.subprocess.Process] = {}
        self.killed: set[str] = set()
        self.bad = BadInput()

    def log_path(self, name: str) -> Path:
        return self.out / "logs" / f"{name}.log"

    async def spawn(self, name: str, args: list[str]) -> None:
        self.log_path(name).parent.mkdir(parents=True, exist_ok=True)
        with open(self.log_path(name), "wb") as logfile:
            self.procs[name] = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "swarm.cli", *args,
                stdin=asyncio.subprocess.DEVNULL, stdout=logfile, stderr=asyncio.subprocess.STDOUT,
                start_new_session=True,  # Ctrl-C reaches the launcher only; it stops the others
            )

    def _pump(self) -> None:
        for s in self.progress_sub.drain():
            msg = self.bad.decode("progress", s)
            if isinstance(msg, dict):
                self.progress = msg

    def failures(self) -> list[ProcessFailed]:
        """Processes that ended with an error (an agent killed by a signal is a
        death the swarm survives, not a failure; the world must end cleanly)."""
        out = []
        for name, p in self.procs.items():
            rc = p.returncode
            if rc is None or rc == 0 or name in self.killed:
                continue
            if name != "world" and rc < 0:
                continue
            out.append(ProcessFailed(name, rc, tail(self.log_path(name))))
        return out

    @property
    def world_done(self) -> bool:
        return self.procs["world"].returncode is not None

    async def wait_until(self, condition: Callable[[dict[str, Any]], bool], timeout_s: float) -> dict[str, Any]:
        """Wait until ``condition(progress)`` holds; raise TimeoutError after
        ``timeout_s``, or ProcessFailed if a process fails or the world ends first."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while True:
            self._pump()
            if self.progress and condition(self.progress):
                return self.progress
            if fails := self.failures():
                raise fails[0]
            if self.world_done:
                raise ProcessFailed("world", self.procs["world"].returncode or 0, "the run ended before the condition held")
            if loop.time() > deadline:
                raise TimeoutError(f"condition not met within {timeout_s} s; last progress: {self.progress}")
            self.notify.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self.notify.wait(), POLL_S)

    async def wait_finished(self, timeout_s: float, on_progress: Callable[[dict[str, Any]], None] | None = None) -> None:
        """Wait for the world to end (it writes the run folder), following progress."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while not self.world_done:
            self._pump()
            if on_progress and self.progress:
                on_progress(self.progress)
            if fails := self.failures():
                raise fails[0]
            if loop.time() > deadline:
                raise TimeoutError(f"the run did not finish within {timeout_s} s")
            self.notify.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self.notify.wait(), POLL_S)
        await self._reap(STOP_GRACE_S)
        if fails := self.failures():
            raise fails[0]

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        """Send ``sig`` to one process of the swarm (fault injection)."""
        self.killed.add(name)
        self.procs[name].send_signal(sig)

    async def stop(self, reason: str = "interrupted") -> None:
        """Ask everyone to stop; whatever is left after the grace time is ended."""
        self.bus.put(keys.ctl(self.run_id), wire.encode_ctl(wire.CtlMessage("stop", 0, reason)))
        await self._reap(STOP_GRACE_S)

    async def _reap(self, grace_s: float) -> None:
        running = [p for p in self.procs.values() if p.returncode is None]
        if running:
            await asyncio.wait([asyncio.create_task(p.wait()) for p in running], timeout=grace_s)
        for sig in (signal.SIGTERM, signal.SIGKILL):
            running = [p for p in self.procs.values() if p.returncode is None]
            for p in running:
                log.warning("ending pid %d with %s", p.pid, sig.name)
                p.send_signal(sig)
            if running:
                await asyncio.wait([asyncio.create_task(p.wait()) for p in running], timeout=0.25)

    def summary(self) -> dict[str, Any]:
        return json.loads((self.out / SUMMARY).read_text())


def _child_args(kind: str, scenario_path: Path, live: LiveSwarm, mode: str, zenoh_config: str | None) -> list[str]:
    args = [kind, str(scenario_path), "--connect", live.endpoint, "--run-id", live.run_id, "--mode", mode, "--watch-launcher"]
    if zenoh_config:
        args += ["--zenoh-config", zenoh_config]
    return args


@contextlib.asynccontextmanager
async def open_swarm(
    sc: scn.Scenario, out: Path, mode: str = "lockstep", zenoh_config: str | None = None
) -> AsyncIterator[LiveSwarm]:
    t0 = time.time()
    out.mkdir(parents=True, exist_ok=True)
    scenario_path = out / "scenario.toml"
    write_text_atomic(scenario_path, scn.to_toml(sc))
    run_id = f"r{secrets.token_hex(4)}"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    bus = ZenohBus.open(make_config("router", listen=[endpoint]))
    live = LiveSwarm(sc, out, run_id, endpoint, bus)
    token = bus.declare_token(keys.alive(run_id, "launcher"))
    try:
        world_args = _child_args("world", scenario_path, live, mode, zenoh_config) + ["--out", str(out), "--t0", repr(t0)]
        await live.spawn("world", world_args)
        for u in sorted(x.id for x in sc.uavs):
            await live.spawn(u, _child_args("agent", scenario_path, live, mode, zenoh_config) + ["--id", u])
        log.info("swarm %s: router %s, %d processes, logs in %s", run_id, endpoint, len(live.procs), out / "logs")
        yield live
    finally:
        if any(p.returncode is None for p in live.procs.values()):
            await live.stop()
        token.undeclare()
        await bus.aclose()
        log.debug("launcher closed (pid %d)", os.getpid())
