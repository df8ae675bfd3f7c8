"""The launcher's side of the fork server (:mod:`swarm.drivers.runtime.forkserver`):
starting it, asking it for agent processes, and a handle of each child with
the part of ``asyncio.subprocess.Process`` the launcher uses."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import sys
from typing import Any

SERVER_MODULE = "swarm.drivers.runtime.forkserver"


class ForkedProcess:
    """A child of the fork server, as the launcher sees it."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.returncode: int | None = None
        self._ended = asyncio.Event()

    def send_signal(self, sig: int) -> None:
        if self.returncode is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def ended(self, code: int) -> None:
        self.returncode = code
        self._ended.set()

    async def wait(self) -> int:
        await self._ended.wait()
        assert self.returncode is not None
        return self.returncode


class ForkServer:
    """The launcher's client of one server."""

    def __init__(self, proc: asyncio.subprocess.Process) -> None:
        self.proc = proc
        self.children: dict[str, ForkedProcess] = {}
        self._started: dict[str, asyncio.Future[int]] = {}
        self._reader = asyncio.create_task(self._read())

    @classmethod
    async def start(cls, log_path: str) -> ForkServer:
        with open(log_path, "wb") as log:  # noqa: ASYNC230 (once, at start-up)
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", SERVER_MODULE, stdin=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE,
                stderr=log, start_new_session=True,
            )
        return cls(proc)

    async def fork(self, name: str, agent: dict[str, Any], log_path: str) -> ForkedProcess:
        """A child running the agent process of ``agent`` (the fields of
        ``swarm agent``'s arguments), logging into ``log_path``."""
        assert self.proc.stdin is not None
        self._started[name] = asyncio.get_running_loop().create_future()
        self.proc.stdin.write((json.dumps({"name": name, "agent": agent, "log": log_path}) + "\n").encode())
        await self.proc.stdin.drain()
        pid = await self._started[name]
        child = self.children[name] = ForkedProcess(pid)
        return child

    async def _read(self) -> None:
        assert self.proc.stdout is not None
        async for line in self.proc.stdout:
            msg = json.loads(line)
            name = msg["name"]
            if "pid" in msg:
                self._started[name].set_result(int(msg["pid"]))
            elif name in self.children:
                self.children[name].ended(int(msg["exit"]))
        for child in self.children.values():  # the server is gone: so are its children's reports
            if child.returncode is None:
                child.ended(-signal.SIGKILL)

    async def close(self) -> None:
        """Close the server's stdin; it leaves once its children have ended."""
        if self.proc.stdin is not None and not self.proc.stdin.is_closing():
            self.proc.stdin.close()
        try:
            await asyncio.wait_for(self.proc.wait(), 5.0)
        except TimeoutError:
            self.proc.kill()
            await self.proc.wait()
        await self._reader
