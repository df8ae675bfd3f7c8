"""The multi-process runtime on real processes and a real Zenoh router.

The decisive test: one core, two drivers, same bits. Then deaths, signals
and failures of processes, and the realtime mode.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from swarm.config import loader as scn
from swarm.drivers.lockstep import run_inproc
from swarm.drivers.runtime.launcher import ProcessFailed, open_swarm

NOT_COMPARED = ("wall_time_s", "runner", "runtime", "bad_input", "version", "commit")  # the last two: summary.json's only


def _timeline(folder: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (folder / "timeline.jsonl").read_text().splitlines()]


def _comparable(summary: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in summary.items() if k not in NOT_COMPARED}


@pytest.mark.parametrize(
    "seed, network",
    [
        (1, []),
        (2, ["mission.duration_s=120"]),  # other seeds: other flights, a shorter mission (the suite's time)
        (3, ["mission.duration_s=120"]),
        (1, ["network.profile=contested"]),
        (2, ["network.loss=0.3", "network.range_m=600", "network.delay_s=1.0", "network.jitter_s=2.0"]),
        (1, ["fusion.strategy=consensus", "network.profile=lossy", "mission.duration_s=90"]),
        (1, ["fusion.strategy=none", "network.profile=lossy", "mission.duration_s=90"]),
        (1, ["fusion.strategy=replay", "network.profile=contested", "mission.duration_s=90"]),
    ],
    ids=["seed1", "seed2", "seed3", "contested", "lossy-delayed", "consensus-lossy", "none-lossy", "replay-contested"],
)
async def test_zenoh_lockstep_gives_the_inproc_bits(seed: int, network: list[str], tmp_path: Path) -> None:
    sc = scn.load(None, [f"seed={seed}", *network])
    ref = run_inproc(sc)
    async with open_swarm(sc, tmp_path, "lockstep") as live:
        await live.wait_finished(180)
        summary = live.summary()
    assert summary["runner"] == "zenoh" and summary["steps"] == sc.mission.steps
    assert _comparable(summary) == _comparable(json.loads(json.dumps(ref.summary())))
    got = _timeline(tmp_path)
    assert len(got) == len(ref.recorder.rows)
    for mine, theirs in zip(got, json.loads(json.dumps(ref.recorder.rows))):
        assert mine["agents"] == theirs["agents"], f"step {mine['step']} differs"
        assert mine == theirs
    assert summary["bad_input"] == {}
    assert set(summary["runtime"]["agent_busy_s"]) == {"uav-1", "uav-2"}  # every final map arrived
    assert summary["comm"]["sent"] == 2 * sc.mission.steps  # netem's decisions, counted per receiver
    if any(x.startswith("network.") for x in network):
        assert summary["comm"]["delivered"] < summary["comm"]["sent"]


async def test_a_sigkilled_agent_is_noticed_and_the_mission_goes_on(tmp_path: Path) -> None:
    # 600 steps (over 2 s): the kill lands long before the end even on a loaded machine
    sc = scn.load(None, ["mission.duration_s=180"])
    async with open_swarm(sc, tmp_path, "lockstep") as live:
        await live.wait_until(lambda p: p["step"] >= 40, timeout_s=60)
        live.kill("uav-2")
        await live.wait_finished(120)
        summary = live.summary()
    assert summary["steps"] == 600
    assert [d["id"] for d in summary["died"]] == ["uav-2"]
    assert 40 <= summary["died"][0]["step"] < 600
    rows = _timeline(tmp_path)
    died = summary["died"][0]["step"]
    assert all("uav-2" in r["agents"] for r in rows[:died])
    assert all(list(r["agents"]) == ["uav-1"] for r in rows[died:])
    assert [a["id"] for a in summary["agents"]] == ["uav-1", "uav-2"]


async def test_a_killed_world_fails_the_run_naming_it(tmp_path: Path) -> None:
    sc = scn.load(None, ["mission.duration_s=180"])  # 600 steps: the kill lands long before the end
    with pytest.raises(ProcessFailed) as err:  # noqa: PT012 (the swarm's whole life is what fails)
        async with open_swarm(sc, tmp_path, "lockstep") as live:
            await live.wait_until(lambda p: p["step"] >= 10, timeout_s=60)
            live.procs["world"].send_signal(signal.SIGKILL)
            await live.wait_finished(30)
    assert err.value.name == "world" and err.value.code == -signal.SIGKILL
    assert "world" in str(err.value)


def _swarm_pids(marker: str) -> list[int]:
    """Live processes whose command line mentions ``marker`` (our run folder)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmdline = (entry / "cmdline").read_bytes().decode(errors="replace")
            except OSError:
                continue
            if marker in cmdline and int(entry.name) != os.getpid():
                pids.append(int(entry.name))
    return pids


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_the_whole_swarm_and_writes_the_run(sig: int, tmp_path: Path) -> None:
    """The stop's liveness, with a generous bound (the 2 s the README gives
    is what an idle machine shows; a loaded one may take longer)."""
    out, printed = tmp_path / "run", tmp_path / "printed.txt"
    with open(printed, "wb") as sink:
        proc = subprocess.Popen(  # a mission of 10000 steps: still running when the signal comes, however slow
            [sys.executable, "-m", "swarm.cli", "run", "--runner", "zenoh", "--out", str(out),
             "--set", "mission.duration_s=3000"],
            stdout=sink, stderr=subprocess.STDOUT, start_new_session=True,
        )
    try:
        deadline = time.monotonic() + 60
        while not (out / "logs" / "world.log").exists() or "step" not in _progress_text(out):
            assert time.monotonic() < deadline, "the swarm never started"
            assert proc.poll() is None, printed.read_text(errors="replace")
            time.sleep(0.1)
        time.sleep(0.5)
        proc.send_signal(sig)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True
    assert 0 < summary["steps"] < 10_000
    assert _swarm_pids(str(out)) == []


def _progress_text(out: Path) -> str:
    """The world starts stepping once every agent is there; the world's log says so."""
    return (out / "logs" / "world.log").read_text(errors="replace") if (out / "logs" / "world.log").exists() else ""


async def test_realtime_mode_ticks_on_the_wall_clock(tmp_path: Path) -> None:
    sc = scn.load(None, ["mission.duration_s=6"])  # 20 steps of 0.3 s
    t0 = time.monotonic()
    async with open_swarm(sc, tmp_path, "realtime") as live:
        await live.wait_finished(60)
        summary = live.summary()
    assert summary["mode"] == "realtime" and summary["steps"] == 20
    assert [r["step"] for r in _timeline(tmp_path)] == list(range(20))  # each tick measured once, the last one too
    assert summary["wall_time_s"] >= 5.5  # 20 ticks of 0.3 s of wall time (how much later is the machine's)
    assert time.monotonic() - t0 >= 6.0
    rt = summary["runtime"]  # measured latencies (their size is swarm bench's: radio_latency_p50_ms)
    assert rt["radio_latency_p50_ms"] is not None and 0 < rt["radio_latency_p50_ms"] <= rt["radio_latency_p99_ms"]
    assert rt["radio_wait_p50_ms"] is not None and 0 <= rt["radio_wait_p50_ms"] <= rt["radio_wait_p99_ms"]
    assert rt["radio_bundles_put"] == 2 * 20 and summary["comm"]["sent"] == 2 * 20  # each UAV's 20 reached its peer
