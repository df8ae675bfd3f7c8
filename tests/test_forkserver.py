"""The fork server (swarm.drivers.runtime.forkserver): agent processes
forked from a pre-imported parent that never loads Zenoh; their exits and
deaths reach the launcher; and the fresh-interpreter path still runs."""

from __future__ import annotations

import asyncio
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from swarm.config import loader as scn
from swarm.drivers.runtime.forkserver_client import ForkServer
from swarm.drivers.runtime.launcher import FORKSERVER_ENV, free_port, open_swarm


def test_what_the_server_imports_does_not_load_zenoh() -> None:
    code = "import sys, swarm.drivers.runtime.agent_proc, swarm.protocol.wire; print('zenoh' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.strip() == "False"


async def test_forked_children_report_their_exit_and_their_death(tmp_path: Path) -> None:
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(scn.default_text())

    def agent(ids: list[str]) -> dict:
        return {"scenario": str(scenario), "run_id": "r0", "mode": "lockstep", "watch_launcher": False,
                "zenoh_config": None, "connect": f"tcp/127.0.0.1:{free_port()}", "id": ids}

    server = await ForkServer.start(str(tmp_path / "server.log"))
    try:
        unknown = await server.fork("bad", agent(["uav-9"]), str(tmp_path / "bad.log"))
        assert await asyncio.wait_for(unknown.wait(), 60) == 2  # the agent main ran in the child, and said why
        assert "no UAV ['uav-9'] in the scenario" in (tmp_path / "bad.log").read_text()
        waiting = await server.fork("uav-1", agent(["uav-1"]), str(tmp_path / "uav-1.log"))  # no router: it waits
        assert waiting.pid != unknown.pid and waiting.returncode is None
        await asyncio.sleep(0.5)
        assert waiting.returncode is None
        waiting.send_signal(signal.SIGKILL)
        assert await asyncio.wait_for(waiting.wait(), 60) == -signal.SIGKILL
    finally:
        await server.close()
    assert server.proc.returncode == 0
    assert "Traceback" not in (tmp_path / "server.log").read_text()


async def test_without_the_fork_server_each_agent_is_a_fresh_interpreter(tmp_path: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(FORKSERVER_ENV, "0")
    sc = scn.load(None, ["mission.duration_s=3"])
    async with open_swarm(sc, tmp_path, "lockstep") as live:
        assert all(isinstance(p, asyncio.subprocess.Process) for p in live.procs.values())
        await live.wait_finished(120)
        summary = live.summary()
    assert summary["steps"] == 10 and not (tmp_path / "logs" / "forkserver.log").exists()
