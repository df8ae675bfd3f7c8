"""The uav_swarm pytest plugin (swarm/testing.py): its fixtures and helpers work."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path
from typing import Any, Callable

import pytest
import zenoh

from swarm.bus.zenoh_bus import make_config
from swarm.testing import (
    RouterProcess,
    all_targets_found,
    at_step,
    in_mode,
    launch_swarm,
)


def pid_exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_router_endpoint_accepts_a_session(zenoh_router: RouterProcess) -> None:
    assert zenoh_router.endpoint.startswith("tcp/127.0.0.1:")
    assert pid_exists(zenoh_router.pid)
    with zenoh.open(make_config("client", connect=[zenoh_router.endpoint])) as session:
        assert len(session.info.routers_zid()) == 1  # connected to that router


INNER = """
import asyncio
from pathlib import Path

from swarm.bus.base import Overflow

PIDS = Path({pids!r})


def test_router(zenoh_router):
    PIDS.write_text(str(zenoh_router.pid))


async def test_buses_left_open_by_the_test(zenoh_router, zenoh_bus_factory):
    # subscriptions, a watch and a token left declared: the factory must close
    # the buses, or this pytest process hangs at exit (zenoh-python#434)
    a, b = zenoh_bus_factory(), zenoh_bus_factory()
    sub = b.subscribe("inner/k", maxsize=100, overflow=Overflow.DROP_NEWEST)
    a.watch_alive("inner/alive/*")
    b.declare_token("inner/alive/b")
    async with asyncio.timeout(10):
        while not len(sub):
            a.put("inner/k", b"x")
            await asyncio.sleep(0.05)
    with open(PIDS, "a") as f:
        f.write(" " + str(zenoh_router.pid))
"""


def test_fixture_teardown_ends_the_router_and_the_buses(pytester: pytest.Pytester, tmp_path: Path) -> None:
    pids_file = tmp_path / "pids"
    pytester.makepyfile(test_inner=INNER.format(pids=str(pids_file)))
    t0 = time.monotonic()
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-o", "asyncio_mode=auto", timeout=30)
    assert time.monotonic() - t0 < 30  # the inner pytest did not hang at exit
    result.assert_outcomes(passed=2)
    pids = [int(p) for p in pids_file.read_text().split()]
    assert len(pids) == 2 and pids[0] != pids[1]  # a router per test (function scope)
    left = [p for p in pids if pid_exists(p)]
    for pid in left:  # a router the fixture failed to end: end it (ours, by its pid), then fail
        os.kill(pid, signal.SIGKILL)
    assert left == [], f"router processes still running after the inner session: {left}"


def test_predicates() -> None:
    p: dict[str, Any] = {
        "step": 20, "t_s": 6.0, "found": ["t1"], "targets": 3, "alive": ["uav-1", "uav-2"],
        "modes": {"uav-1": "target_tracking", "uav-2": "search"}, "all_found": False, "search_done": False,
    }
    assert at_step(20)(p) and at_step(19)(p) and not at_step(21)(p)
    assert in_mode("uav-1", "target_tracking")(p) and not in_mode("uav-2", "target_tracking")(p)
    assert not in_mode("uav-9", "search")(p)
    assert not all_targets_found(p) and all_targets_found({**p, "all_found": True})


async def test_launch_swarm_runs_a_short_mission(tmp_path: Path) -> None:
    out = tmp_path / "run"
    async with launch_swarm(None, "mission.duration_s=30", out=out) as swarm:
        p = await swarm.wait_until(at_step(20), timeout_s=30)
        assert p["step"] >= 20
        assert sorted(p["alive"]) == ["uav-1", "uav-2"] and p["targets"] == 3
        await swarm.wait_finished(timeout_s=60)
    summary = swarm.summary()
    assert (summary["steps"], summary["runner"], summary["interrupted"]) == (100, "zenoh", False)
    assert swarm.out == out and (out / "summary.json").is_file()
    assert {name: proc.returncode for name, proc in swarm.procs.items()} == {"world": 0, "uav-1": 0, "uav-2": 0}


async def test_swarm_factory_hosts_agents_together(swarm_factory: Callable[..., Any]) -> None:
    async with swarm_factory(None, "fleet.count=5", "mission.duration_s=6", agents_per_process=2) as swarm:
        p = await swarm.wait_until(at_step(5), timeout_s=60)
        assert sorted(p["alive"]) == [f"uav-{i}" for i in range(1, 6)]
        await swarm.wait_finished(timeout_s=60)
    assert sorted(swarm.procs) == ["agents-uav-1..uav-2", "agents-uav-3..uav-4", "uav-5", "world"]
    assert all(proc.returncode == 0 for proc in swarm.procs.values())
    assert swarm.summary()["steps"] == 20 and len(swarm.summary()["runtime"]["agent_busy_s"]) == 5


async def test_wait_until_a_condition_that_never_holds_times_out(swarm_factory: Callable[..., Any]) -> None:
    def never(p: dict[str, Any]) -> bool:
        return False

    async with swarm_factory(mode="realtime") as swarm:  # 300 s of wall time: still running at the timeout
        await swarm.wait_until(at_step(1), timeout_s=30)
        t0 = time.monotonic()
        with pytest.raises(TimeoutError):
            await swarm.wait_until(never, timeout_s=1.0)
        assert time.monotonic() - t0 >= 1.0  # it waited its timeout, then gave up
    assert all(proc.returncode is not None for proc in swarm.procs.values())  # leaving the context stopped the swarm
    assert swarm.out.name == "swarm-0" and swarm.out.parent.is_dir()  # a folder under tmp_path


async def test_docstring_example_uav2_tracks(swarm_factory: Callable[..., Any]) -> None:
    async with swarm_factory(None, "mission.stop=search_done") as swarm:
        p = await swarm.wait_until(in_mode("uav-2", "target_tracking"), timeout_s=60)
        assert p["modes"]["uav-2"] == "target_tracking"
        await swarm.wait_finished(timeout_s=60)
    assert swarm.summary()["agents"][1]["final_mode"] == "target_tracking"
