"""Processes started by hand on one router (as on several hosts) that do not
belong together: a UAV with another scenario file is refused, and a process
with a wrong run id says which runs the router has."""

from __future__ import annotations

import asyncio
import json
import logging
import subprocess
import sys
import time
from pathlib import Path

from swarm.config import loader as scn
from swarm.testing import RouterProcess

log = logging.getLogger(__name__)

WAIT_S = 90.0  # generous; the hint comes after HINT_AFTER_S (5 s)
ORPHAN_EXIT_S = 10.0  # a liveness bound for a loaded machine, a third of the step timeout
REFUSAL_S = 30.0  # a refusal at start-up, not the 60 s start-up timeout of a world that waits for its agents


def _start(argv: list[str], log: Path) -> subprocess.Popen[bytes]:
    with open(log, "wb") as f:
        return subprocess.Popen([sys.executable, "-m", "swarm.cli", *argv], stdin=subprocess.DEVNULL, stdout=f,
                                stderr=subprocess.STDOUT)


def _until(cond: object, procs: dict[str, subprocess.Popen[bytes]], logs: dict[str, Path], what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while not cond():  # type: ignore[operator]
        if time.monotonic() > deadline:
            tails = "\n".join(f"--- {n}\n{p.read_text()[-2000:]}" for n, p in logs.items())
            raise AssertionError(f"{what} within {WAIT_S} s\n{tails}")
        time.sleep(0.05)


def _end(procs: dict[str, subprocess.Popen[bytes]]) -> None:
    for p in procs.values():
        if p.poll() is None:
            p.terminate()
    for p in procs.values():
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(10)


def test_a_uav_with_another_scenario_is_refused(zenoh_router: RouterProcess, tmp_path: Path) -> None:
    ours, theirs = tmp_path / "ours.toml", tmp_path / "theirs.toml"
    ours.write_text(scn.to_toml(scn.load(None, ["mission.duration_s=30"])))
    theirs.write_text(scn.to_toml(scn.load(None, ["mission.duration_s=30", "seed=2"])))  # one value differs
    common = ["--connect", zenoh_router.endpoint, "--run-id", "mixed"]
    logs = {n: tmp_path / f"{n}.log" for n in ("world", "uav-1", "uav-2")}
    procs = {
        "world": _start(["world", str(ours), *common, "--out", str(tmp_path / "run")], logs["world"]),
        "uav-1": _start(["agent", str(ours), "--id", "uav-1", *common], logs["uav-1"]),
    }
    try:
        _until(lambda: "the world of run mixed is here" in logs["uav-1"].read_text(), procs, logs, "uav-1 to see the world")
        procs["uav-2"] = _start(["agent", str(theirs), "--id", "uav-2", *common], logs["uav-2"])
        _until(lambda: all(p.poll() is not None for p in procs.values()), procs, logs, "every process to exit")
    finally:
        _end(procs)
    codes = {n: p.returncode for n, p in procs.items()}
    assert codes == {"world": 2, "uav-1": 0, "uav-2": 2}, codes
    digest_ours, digest_theirs = (scn.digest(scn.load(str(f))) for f in (ours, theirs))
    assert f"uav-2 runs another scenario (digest {digest_theirs}; this process's {digest_ours})" in logs["world"].read_text()
    said = logs["uav-2"].read_text()  # whichever it learnt first: the world's digest, or the world's refusal
    assert "uav-2 refuses to join: world runs another scenario" in said or \
        "uav-2 refuses to join: the world refused: uav-2 runs another scenario" in said
    assert "refused: uav-2 runs another scenario" in logs["uav-1"].read_text()  # told why it stops
    assert not (tmp_path / "run" / "summary.json").exists()  # no run record of a mixed swarm


def test_a_wrong_run_id_is_named(zenoh_router: RouterProcess, tmp_path: Path) -> None:
    sc = tmp_path / "scenario.toml"
    sc.write_text(scn.to_toml(scn.load(None, [])))
    logs = {n: tmp_path / f"{n}.log" for n in ("world", "uav-1")}
    procs = {
        "world": _start(["world", str(sc), "--connect", zenoh_router.endpoint, "--run-id", "mission-7",
                         "--out", str(tmp_path / "run")], logs["world"]),
        "uav-1": _start(["agent", str(sc), "--id", "uav-1", "--connect", zenoh_router.endpoint, "--run-id", "mission-8"],
                        logs["uav-1"]),
    }
    try:
        _until(lambda: "a wrong --run-id?" in logs["uav-1"].read_text() and "a wrong --run-id?" in logs["world"].read_text(),
               procs, logs, "both hints")
        for p in procs.values():
            p.terminate()  # a process waiting at start-up stops at once on SIGTERM
        _until(lambda: all(p.poll() is not None for p in procs.values()), procs, logs, "both to stop on SIGTERM")
    finally:
        _end(procs)
    assert "stopped before step 0, waiting for ['uav-1', 'uav-2']" in logs["world"].read_text()
    assert "waiting for the world of run mission-8; this router has run mission-7: world" in logs["uav-1"].read_text()
    assert "of run mission-7; this router has run mission-8: uav-1 (a wrong --run-id?)" in logs["world"].read_text()


def test_agents_stop_soon_after_the_world_dies(zenoh_router: RouterProcess, tmp_path: Path) -> None:
    """Started by hand (no launcher to watch): a world killed mid-run takes its
    agents down once its liveliness token has been gone for a second (the
    agents' GONE_CONFIRM_S: a session the router drops takes the world's
    token too), 1.26-1.31 s in three runs, not after their 30 s step
    timeout."""
    sc = tmp_path / "scenario.toml"
    sc.write_text(scn.to_toml(scn.load(None, [])))
    common = ["--connect", zenoh_router.endpoint, "--run-id", "orphans"]
    logs = {n: tmp_path / f"{n}.log" for n in ("world", "uav-1", "uav-2")}
    procs = {"world": _start(["world", str(sc), *common, "--out", str(tmp_path / "run")], logs["world"])}
    procs |= {u: _start(["agent", str(sc), "--id", u, *common], logs[u]) for u in ("uav-1", "uav-2")}
    try:
        _until(lambda: "stepping" in logs["world"].read_text(), procs, logs, "the mission to begin")
        time.sleep(0.5)  # a few steps in
        procs["world"].kill()
        procs["world"].wait(10)
        killed = time.monotonic()
        _until(lambda: all(procs[u].poll() is not None for u in ("uav-1", "uav-2")), procs, logs, "the agents to exit")
        took_s = time.monotonic() - killed
    finally:
        _end(procs)
    log.info("the agents exited %.2f s after the world was killed", took_s)
    assert took_s < ORPHAN_EXIT_S, f"the agents took {took_s:.1f} s"
    assert all("the world is gone: stopping" in logs[u].read_text() for u in ("uav-1", "uav-2"))


def test_a_second_process_with_the_same_uav_id_is_refused(zenoh_router: RouterProcess, tmp_path: Path) -> None:
    sc = tmp_path / "scenario.toml"
    sc.write_text(scn.to_toml(scn.load(None, ["mission.duration_s=600"])))
    common = ["--connect", zenoh_router.endpoint, "--run-id", "twice"]
    logs = {n: tmp_path / f"{n}.log" for n in ("world", "uav-1", "uav-2", "uav-2-again")}
    procs = {"world": _start(["world", str(sc), *common, "--out", str(tmp_path / "run")], logs["world"])}
    procs |= {u: _start(["agent", str(sc), "--id", u, *common], logs[u]) for u in ("uav-1", "uav-2")}
    try:
        _until(lambda: "stepping" in logs["world"].read_text(), procs, logs, "the mission to begin")
        procs["uav-2-again"] = _start(["agent", str(sc), "--id", "uav-2", *common], logs["uav-2-again"])
        _until(lambda: procs["uav-2-again"].poll() is not None, procs, logs, "the second uav-2 to exit")
        assert procs["world"].poll() is None, "the run was over before the second uav-2 came"
        _until(lambda: all(p.poll() is not None for p in procs.values()), procs, logs, "the run to end")
    finally:
        _end(procs)
    codes = {n: p.returncode for n, p in procs.items()}
    assert codes == {"world": 0, "uav-1": 0, "uav-2": 0, "uav-2-again": 2}, codes
    assert "uav-2 of run twice is alive already" in logs["uav-2-again"].read_text()
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["bad_input"] == {} and summary["died"] == []  # it put nothing on the run's keys


def _world_alive(endpoint: str, run: str) -> bool:
    """Whether the router knows a world of ``run`` (a liveliness query from a session of our own)."""
    from swarm.bus.zenoh_bus import ZenohBus, make_config
    from swarm.protocol import keys

    async def ask() -> bool:
        bus = ZenohBus.open(make_config("client", connect=[endpoint]))
        try:
            return bool(await bus.alive_now(keys.alive(run, "world")))
        finally:
            await bus.aclose()

    return asyncio.run(ask())


def test_a_second_world_with_the_same_run_id_is_refused(zenoh_router: RouterProcess, tmp_path: Path) -> None:
    sc = tmp_path / "scenario.toml"
    sc.write_text(scn.to_toml(scn.load(None, ["mission.duration_s=30"])))
    common = ["--connect", zenoh_router.endpoint, "--run-id", "taken"]
    logs = {n: tmp_path / f"{n}.log" for n in ("world", "world-again", "uav-1", "uav-2")}
    procs = {"world": _start(["world", str(sc), *common, "--out", str(tmp_path / "run")], logs["world"])}
    try:
        _until(lambda: _world_alive(zenoh_router.endpoint, "taken"), procs, logs, "the first world to be alive")
        procs["world-again"] = _start(["world", str(sc), *common, "--out", str(tmp_path / "run-again")],
                                      logs["world-again"])
        started = time.monotonic()
        _until(lambda: procs["world-again"].poll() is not None, procs, logs, "the second world to exit")
        took_s = time.monotonic() - started
        assert procs["world"].poll() is None, "the first world is gone"
        procs |= {u: _start(["agent", str(sc), "--id", u, *common], logs[u]) for u in ("uav-1", "uav-2")}
        _until(lambda: all(p.poll() is not None for p in procs.values()), procs, logs, "the run to end")
    finally:
        _end(procs)
    codes = {n: p.returncode for n, p in procs.items()}
    assert codes == {"world": 0, "world-again": 2, "uav-1": 0, "uav-2": 0}, codes
    assert took_s < REFUSAL_S, f"the second world took {took_s:.1f} s to refuse"
    said = [line for line in logs["world-again"].read_text().splitlines() if " ERROR " in line]
    assert len(said) == 1 and said[0].endswith(
        "run id taken is in use on this router by another world: choose another --run-id"), said
    assert "refus" not in logs["world"].read_text()
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["steps"] == 100 and not summary["interrupted"] and summary["bad_input"] == {}
    assert not (tmp_path / "run-again").exists()
