"""The launcher: the world process (the run's router) and one process per UAV.

:func:`open_swarm` is an async context manager: it writes the resolved
scenario into the run folder, starts the world as a Zenoh router listening
on a free loopback port (multicast scouting off) and every agent as a client
of it, each a fresh interpreter (``python -m swarm.cli world|agent``; never a
fork of a process that has loaded Zenoh) logging into ``logs/<name>.log``
at the launcher's level (``-v``, ``-q``: :mod:`swarm.drivers.console`),
then connects itself and declares the launcher's liveliness token (children
started by it stop when it is gone). The :class:`LiveSwarm` it yields
follows the world's progress messages, can wait for a condition on them,
kill an agent, or stop the swarm; leaving the context stops whatever is
still running (a stop message, then SIGTERM, then SIGKILL: the agents
within 2 s, the world once it has written the run folder, within
``WRITE_GRACE_S``).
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
from typing import Any, AsyncIterator, Awaitable, Callable, Mapping, Protocol

from swarm.bus.base import Overflow
from swarm.bus.zenoh_bus import ZenohBus, make_config
from swarm.config import loader as scn
from swarm.config.ids import natural_sorted
from swarm.config.types import Scenario
from swarm.config.vocab import TimeMode
from swarm.drivers.console import configured_level, level_flags
from swarm.drivers.live import LiveSpec
from swarm.drivers.runtime.busplan import plan_bus
from swarm.drivers.runtime.common import CONNECT_TIMEOUT_MS, BadInput
from swarm.drivers.runtime.forkserver_client import ForkServer
from swarm.outputs.recording import RecordLevel
from swarm.outputs.run_folder import SUMMARY, write_text_atomic
from swarm.protocol import keys, wire
from swarm.protocol.messages import CtlMessage

log = logging.getLogger(__name__)
STOP_GRACE_S = 1.5  # after a stop message, then SIGTERM/SIGKILL: the agents gone within 2 s
WRITE_GRACE_S = 60.0  # the world, on a stop, still collects the final maps and writes the run folder
POLL_S = 0.05


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


FORKSERVER_ENV = "SWARM_FORKSERVER"  # "0": every agent process a fresh interpreter (no fork server)


class Proc(Protocol):
    """What the launcher uses of a process: an ``asyncio.subprocess.Process``,
    or a :class:`~swarm.drivers.runtime.forkserver.ForkedProcess`."""

    @property
    def pid(self) -> int: ...

    @property
    def returncode(self) -> int | None: ...

    def send_signal(self, sig: int) -> None: ...

    async def wait(self) -> int: ...


class ProcessFailed(RuntimeError):
    def __init__(self, name: str, code: int, log_tail: str) -> None:
        self.name, self.code, self.log_tail = name, code, log_tail
        super().__init__(f"{name} exited with status {code}; the end of its log:\n{log_tail}")


def tail(path: Path, lines: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return "(no log)"


def log_path(out: Path, name: str) -> Path:
    return out / "logs" / f"{name}.log"


async def spawn(out: Path, name: str, args: list[str]) -> asyncio.subprocess.Process:
    """A fresh interpreter running ``swarm <args>``, logging into logs/<name>.log."""
    path = log_path(out, name)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as logfile:  # noqa: ASYNC230 (once per process at start-up, before any step)
        return await asyncio.create_subprocess_exec(
            sys.executable, "-m", "swarm.cli", *args,
            stdin=asyncio.subprocess.DEVNULL, stdout=logfile, stderr=asyncio.subprocess.STDOUT,
            start_new_session=True,  # Ctrl-C reaches the launcher only; it stops the others
        )


async def reap(procs: Mapping[str, Proc], grace_s: float) -> None:
    """Wait up to ``grace_s`` for the processes to end, then SIGTERM, then SIGKILL."""
    running = [p for p in procs.values() if p.returncode is None]
    if running and grace_s > 0:
        await asyncio.wait([asyncio.create_task(p.wait()) for p in running], timeout=grace_s)
    for sig in (signal.SIGTERM, signal.SIGKILL):
        running = [p for p in procs.values() if p.returncode is None]
        for p in running:
            log.warning("ending pid %d with %s", p.pid, sig.name)
            p.send_signal(sig)
        if running:
            await asyncio.wait([asyncio.create_task(p.wait()) for p in running], timeout=0.25)


class LiveSwarm:
    """A running swarm, seen from the launcher."""

    def __init__(
        self,
        sc: Scenario,
        out: Path,
        run_id: str,
        endpoint: str,
        bus: ZenohBus,
        procs: dict[str, Proc],
        start_agent: Callable[[str], Awaitable[Proc]] | None = None,
    ) -> None:
        self.sc, self.out, self.run_id, self.endpoint, self.bus = sc, out, run_id, endpoint, bus
        self.notify = asyncio.Event()
        self.progress_sub = bus.subscribe(keys.progress(run_id), 16, Overflow.DROP_OLDEST, self.notify)
        self.ctl_sub = bus.subscribe(keys.ctl(run_id), 256, Overflow.DROP_NEWEST, self.notify)
        self.progress: dict[str, Any] = {}
        self.procs = procs
        self.killed: set[str] = set()
        self.ended: list[Proc] = []  # processes a restart replaced
        self.start_agent = start_agent  # a new process for a UAV (a scheduled restart)
        self.bad = BadInput()
        self._restarts: set[asyncio.Task[None]] = set()

    def log_path(self, name: str) -> Path:
        return log_path(self.out, name)

    def _pump(self) -> None:
        for s in self.progress_sub.drain():
            msg = self.bad.decode("progress", s)
            if isinstance(msg, dict):
                self.progress = msg
        for s in self.ctl_sub.drain():
            msg = self.bad.decode("ctl", s)
            if msg is not None and msg.op == "fault":
                self._fault(*msg.reason.split(" ", 1))

    def _fault(self, event: str, uav: str) -> None:
        """Do to a UAV's process what the world asks (a scheduled fault, swarm.config.faults)."""
        if uav not in self.procs:
            self.bad.drop("ctl", "stranger", f"a fault for {uav!r}, which is no process of this swarm")
            return
        log.info("fault: %s %s (pid %d)", event, uav, self.procs[uav].pid)
        sig = {"crash": signal.SIGKILL, "freeze": signal.SIGSTOP, "thaw": signal.SIGCONT}.get(event)
        if sig is not None:
            self.kill(uav, sig)
        elif event == "restart" and self.start_agent is not None:
            task = asyncio.ensure_future(self._restart(uav))
            self._restarts.add(task)
            task.add_done_callback(self._restarts.discard)

    async def _restart(self, uav: str) -> None:
        assert self.start_agent is not None
        old = self.procs[uav]
        await old.wait()
        self.ended.append(old)
        self.procs[uav] = await self.start_agent(uav)
        self.killed.discard(uav)
        log.info("fault: %s restarted (pid %d)", uav, self.procs[uav].pid)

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
        self.bus.put(keys.ctl(self.run_id), wire.encode_ctl(CtlMessage("stop", 0, reason)))
        world = {n: p for n, p in self.procs.items() if n == "world"}
        agents = {n: p for n, p in self.procs.items() if n != "world"}
        # the agents stop at once; the world writes the run folder first (a SIGTERM
        # only asks it to stop: it goes on writing), which a loaded machine makes slow
        await asyncio.gather(reap(agents, STOP_GRACE_S), reap(world, WRITE_GRACE_S))

    async def _reap(self, grace_s: float) -> None:
        await reap(self.procs, grace_s)

    def summary(self) -> dict[str, Any]:
        return json.loads((self.out / SUMMARY).read_text())


def _agent_argv(fields: dict[str, Any]) -> list[str]:
    """``swarm agent``'s command line for the fields of its arguments (what the fork server takes)."""
    args = _child_args("agent", Path(fields["scenario"]), fields["run_id"], fields["mode"], fields["zenoh_config"],
                       fields["log_level"])
    return args + ["--connect", fields["connect"]] + [a for u in fields["id"] for a in ("--id", u)]


def _child_args(kind: str, scenario_path: Path, run_id: str, mode: TimeMode, zenoh_config: str | None,
                log_level: int | None = None) -> list[str]:
    """``swarm world|agent``'s arguments; ``log_level`` (the launcher's, see
    :mod:`swarm.drivers.console`) as ``-v`` or ``-q`` after the verb."""
    args = [kind, str(scenario_path), "--run-id", run_id, "--mode", mode, "--watch-launcher", *level_flags(log_level)]
    if zenoh_config:
        args += ["--zenoh-config", zenoh_config]
    return args


def agent_hosts(uav_ids: list[str], per_process: int) -> dict[str, list[str]]:
    """Process name -> the UAVs it hosts: each UAV its own process, named by
    it (``per_process`` 1), or runs of ``per_process`` UAVs in natural order,
    named ``agents-<first>..<last>``."""
    if per_process == 1:
        return {u: [u] for u in uav_ids}
    runs = [uav_ids[i : i + per_process] for i in range(0, len(uav_ids), per_process)]
    return {(f"agents-{r[0]}..{r[-1]}" if len(r) > 1 else r[0]): r for r in runs}


@contextlib.asynccontextmanager
async def open_swarm(
    sc: Scenario,
    out: Path,
    mode: TimeMode = "lockstep",
    zenoh_config: str | None = None,
    agents_per_process: int = 1,
    secure: bool = False,
    record: RecordLevel = "none",
    view: LiveSpec | None = None,
    pace: float | None = None,
) -> AsyncIterator[LiveSwarm]:
    """Start a swarm; the world process is the run's Zenoh router (one hop
    fewer on the lockstep's critical path than a separate router), the agents
    and the launcher connect to it as clients, ``agents_per_process`` agents
    in each agent process (:func:`agent_hosts`); ``zenoh_config`` and
    ``secure`` as in :mod:`~swarm.drivers.runtime.busplan`; ``record``:
    the world's recording (``swarm.drivers.recording``); ``view``: a viewer
    process (``swarm view``) serving the live view; ``pace``: the lockstep's.
    The viewer is no member of the swarm: whatever becomes of it, the run
    goes on, and it is ended with the run."""
    t0 = time.time()
    out.mkdir(parents=True, exist_ok=True)  # noqa: ASYNC240 (once, before anything runs)
    scenario_path = out / "scenario.toml"
    write_text_atomic(scenario_path, scn.to_toml(sc))
    run_id = f"r{secrets.token_hex(4)}"
    hosts = agent_hosts(natural_sorted(x.id for x in sc.uavs), agents_per_process)
    plan = plan_bus(out, free_port(), zenoh_config, secure, hosts)
    procs: dict[str, Proc] = {}
    live: LiveSwarm | None = None
    server: ForkServer | None = None
    viewer: Proc | None = None
    try:
        level = configured_level()  # this process's -v / -q, passed on to every child
        base = _child_args("world", scenario_path, run_id, mode, plan.config("world"), level)
        world_args = ["--listen", plan.listen, "--out", str(out), "--t0", repr(t0), "--launcher-pid", str(os.getpid()),
                      "--record", record]
        if pace:
            world_args += ["--pace", repr(pace)]
        procs["world"] = await spawn(out, "world", base + world_args)
        if view is not None:
            viewer = await spawn(out, "viewer", _child_args("view", scenario_path, run_id, mode, None, level)
                                 + ["--connect", plan.connect, "--host", view.host, "--port", str(view.port)])
        if os.environ.get(FORKSERVER_ENV, "1") != "0":
            log_path(out, "forkserver").parent.mkdir(parents=True, exist_ok=True)  # noqa: ASYNC240 (once)
            server = await ForkServer.start(str(log_path(out, "forkserver")))
        starts: dict[str, int] = {}

        async def start(name: str) -> Proc:
            fields = {"scenario": str(scenario_path), "run_id": run_id, "mode": mode, "watch_launcher": True,
                      "zenoh_config": plan.config(name), "connect": plan.connect, "id": hosts[name], "log_level": level}
            n = starts[name] = starts.get(name, 0) + 1
            logname = name if n == 1 else f"{name}.{n}"  # a restarted process logs into uav-2.2.log
            if server is not None:
                return await server.fork(name, fields, str(log_path(out, logname)))
            return await spawn(out, logname, _agent_argv(fields))

        for name in hosts:
            procs[name] = await start(name)
        conf = make_config("client", [plan.connect], config_file=plan.config("launcher"),
                           connect_timeout_ms=CONNECT_TIMEOUT_MS)
        live = LiveSwarm(sc, out, run_id, plan.connect, await ZenohBus.open_async(conf), procs, start)
        token = live.bus.declare_token(keys.alive(run_id, "launcher"))
        log.info("swarm %s: world at %s%s, %d processes, logs in %s", run_id, plan.listen,
                 " (mutual TLS, access control)" if plan.secure else "", len(procs), out / "logs")
        yield live
        token.undeclare()
    finally:
        if live is not None:
            if any(p.returncode is None for p in procs.values()):
                await live.stop()
            await live.bus.aclose()
        else:
            await reap(procs, 0.0)
        if viewer is not None:
            await reap({"viewer": viewer}, STOP_GRACE_S)  # it ends when the world's token goes
            if viewer.returncode not in (0, -signal.SIGTERM):  # the run went on without its live view
                log.warning("the live viewer exited with status %s: %s", viewer.returncode,
                            tail(log_path(out, "viewer"), 3))
        if server is not None:
            await server.close()
