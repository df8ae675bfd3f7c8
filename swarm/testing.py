"""Pytest fixtures for integration tests of swarms on real Zenoh sessions.

The pytest plugin ``uav_swarm`` (a ``pytest11`` entry point of uav-swarm):
with the package installed, these fixtures are in every test, no import or
``conftest.py`` needed.

- ``zenoh_router``: a Zenoh router process (``python -m swarm.cli router``)
  on a free loopback port, accepting connections; ``.endpoint``
  ("tcp/127.0.0.1:PORT"), ``.pid``. Ended after the test (SIGTERM; SIGKILL
  after 3 s).
- ``zenoh_bus_factory``: ``zenoh_bus_factory()`` opens a ``ZenohBus`` client
  of that router; all are closed after the test.
- ``swarm_factory``: :func:`launch_swarm` with a run folder under ``tmp_path``.

Conditions on the world's progress dict (``step``, ``t_s``, ``found``,
``targets``, ``alive``, ``modes``, ``all_found``, ``search_done``) for
``LiveSwarm.wait_until``, which raises TimeoutError after its timeout and
ProcessFailed if the run ends first: :func:`all_targets_found`,
:func:`in_mode`, :func:`at_step`. With ``asyncio_mode = "auto"`` (else mark
tests ``@pytest.mark.asyncio``)::

    from swarm.testing import in_mode

    async def test_uav2_tracks(swarm_factory):
        async with swarm_factory(None, "mission.stop=search_done") as swarm:
            await swarm.wait_until(in_mode("uav-2", "target_tracking"), timeout_s=60)
            await swarm.wait_finished(timeout_s=60)
        assert swarm.summary()["agents"][1]["final_mode"] == "target_tracking"

A subscription is routed a moment after ``subscribe()`` returns: publish
probes until one arrives before counting messages. Give every wait a
timeout. Zenoh is imported only when a fixture or helper is used.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, AsyncIterator, Callable, Iterator

import pytest

from swarm.config.vocab import TimeMode

try:  # the fixtures also work for users in pytest-asyncio's strict mode
    from pytest_asyncio import fixture as _async_fixture
except ImportError:  # pragma: no cover - a plugin must not break pytest where pytest-asyncio is missing
    _async_fixture = pytest.fixture  # type: ignore[assignment]

if TYPE_CHECKING:
    from swarm.bus.zenoh_bus import ZenohBus
    from swarm.config.types import Scenario
    from swarm.drivers.runtime.launcher import LiveSwarm

log = logging.getLogger(__name__)
Progress = dict[str, Any]
Condition = Callable[[Progress], bool]
ROUTER_START_TIMEOUT_S = 10.0
ROUTER_STOP_GRACE_S = 3.0


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    from swarm.drivers.runtime.launcher import free_port as _free_port

    return _free_port()


@dataclass(frozen=True)
class RouterProcess:
    endpoint: str  # "tcp/127.0.0.1:PORT"
    pid: int
    log_path: Path


def _wait_accepting(proc: subprocess.Popen[bytes], port: int, log_path: Path) -> None:
    deadline = time.monotonic() + ROUTER_START_TIMEOUT_S
    while True:
        if proc.poll() is not None:
            raise RuntimeError(f"the router exited with {proc.returncode}:\n{log_path.read_text(errors='replace')}")
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), timeout=0.5):
            return
        if time.monotonic() > deadline:
            raise TimeoutError(f"the router accepted no connection on port {port} within {ROUTER_START_TIMEOUT_S} s")
        time.sleep(0.05)


def _end(proc: subprocess.Popen[bytes]) -> None:
    """SIGTERM, up to 3 s, then SIGKILL: only this process, by its pid."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(ROUTER_STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            log.warning("router pid %d ignored SIGTERM for %.0f s: SIGKILL", proc.pid, ROUTER_STOP_GRACE_S)
            proc.kill()
            proc.wait(ROUTER_STOP_GRACE_S)


@pytest.fixture
def zenoh_router(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RouterProcess]:
    """A Zenoh router process on a free loopback port, accepting connections."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    log_path = tmp_path_factory.mktemp("zenoh-router") / "router.log"
    with open(log_path, "wb") as logfile:  # exec of a fresh interpreter: never a fork of this one
        proc = subprocess.Popen(
            [sys.executable, "-m", "swarm.cli", "router", "--listen", endpoint],
            stdin=subprocess.DEVNULL, stdout=logfile, stderr=subprocess.STDOUT,
        )
    try:
        _wait_accepting(proc, port, log_path)
        log.info("router pid %d on %s", proc.pid, endpoint)
        yield RouterProcess(endpoint, proc.pid, log_path)
    finally:
        _end(proc)
    assert proc.returncode is not None, f"router pid {proc.pid} is still running"


@_async_fixture
async def zenoh_bus_factory(zenoh_router: RouterProcess) -> AsyncIterator[Callable[[], ZenohBus]]:
    """``factory()`` opens a ZenohBus client of ``zenoh_router`` (call it in the test's loop)."""
    from swarm.bus.zenoh_bus import ZenohBus, make_config

    buses: list[ZenohBus] = []

    def factory() -> ZenohBus:
        bus = ZenohBus.open(make_config("client", connect=[zenoh_router.endpoint]))
        buses.append(bus)
        return bus

    try:
        yield factory
    finally:
        for bus in reversed(buses):  # a session left open with callbacks hangs the process at exit
            await bus.aclose()


@contextlib.asynccontextmanager
async def launch_swarm(
    scenario_or_path: Scenario | str | os.PathLike[str] | None = None,
    *overrides: str,
    out: str | os.PathLike[str] | None = None,
    mode: TimeMode = "lockstep",
    agents_per_process: int = 1,
    secure: bool = False,
) -> AsyncIterator[LiveSwarm]:
    """A running swarm (see ``swarm.drivers.runtime.launcher.open_swarm``): the
    default scenario, a TOML file merged over it, or a Scenario; then the
    ``KEY=VALUE`` overrides; ``agents_per_process`` agents hosted in each
    agent process (``swarm run --agents-per-process``); ``secure``: mutual
    TLS and the access-control list, fresh credentials in the run folder's
    ``secrets`` (``swarm run --secure``). Whatever still runs is stopped on
    leaving."""
    from swarm.config import loader as scn
    from swarm.config.types import Scenario
    from swarm.drivers.runtime.launcher import open_swarm

    if isinstance(scenario_or_path, Scenario):
        sc = scn.with_overrides(scenario_or_path, *overrides)
    else:
        sc = scn.load(None if scenario_or_path is None else os.fspath(scenario_or_path), overrides)
    folder = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="swarm-test-"))
    log.info("swarm %r (%s) in %s", sc.name, mode, folder)
    async with open_swarm(sc, folder, mode, agents_per_process=agents_per_process, secure=secure) as live:
        yield live


@pytest.fixture
def swarm_factory(tmp_path: Path) -> Callable[..., contextlib.AbstractAsyncContextManager[LiveSwarm]]:
    """:func:`launch_swarm`, each call with its own run folder under ``tmp_path`` by default."""
    counter = itertools.count()

    def factory(
        scenario_or_path: Scenario | str | os.PathLike[str] | None = None,
        *overrides: str,
        out: str | os.PathLike[str] | None = None,
        mode: TimeMode = "lockstep",
        agents_per_process: int = 1,
        secure: bool = False,
    ) -> contextlib.AbstractAsyncContextManager[LiveSwarm]:
        folder = out if out is not None else tmp_path / f"swarm-{next(counter)}"
        return launch_swarm(scenario_or_path, *overrides, out=folder, mode=mode,
                            agents_per_process=agents_per_process, secure=secure)

    return factory


def all_targets_found(p: Progress) -> bool:
    """Every target of the scenario has been detected."""
    return bool(p["all_found"])


def in_mode(uav_id: str, mode: str) -> Condition:
    """A condition: ``uav_id`` is in ``mode`` (e.g. "target_tracking")."""
    return lambda p: p["modes"].get(uav_id) == mode


def at_step(n: int) -> Condition:
    """A condition: the world has finished step ``n`` (or a later one)."""
    return lambda p: p["step"] >= n
