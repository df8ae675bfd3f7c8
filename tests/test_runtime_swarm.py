"""A swarm of 16 over a real Zenoh router: the processes give the in-process
bits, under 30 % loss and a 600 m range, whether each UAV has its own
process or four share one (``--agents-per-process``)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_runtime import _comparable, _timeline

from swarm.config import loader as scn
from swarm.drivers.lockstep import run_inproc
from swarm.drivers.runtime.launcher import agent_hosts, open_swarm

FLEET = ["fleet.count=16", 'fleet.layout="line"', "fleet.altitudes_m=[239, 234]", "mission.duration_s=30",
         "network.loss=0.3", "network.range_m=600"]


def test_agent_hosts_split_the_fleet_in_natural_order() -> None:
    ids = [f"uav-{i}" for i in range(1, 11)]
    assert agent_hosts(ids, 1) == {u: [u] for u in ids}
    assert agent_hosts(ids, 4) == {"agents-uav-1..uav-4": ids[:4], "agents-uav-5..uav-8": ids[4:8],
                                   "agents-uav-9..uav-10": ids[8:]}
    assert agent_hosts(ids, 3)["uav-10"] == ["uav-10"]  # a run of one is named by its UAV


@pytest.mark.parametrize(("per_process", "steps"), [(1, 100), (4, 50)])  # hosted: half the mission, the same checks
async def test_16_uavs_over_zenoh_give_the_inproc_bits(per_process: int, steps: int, tmp_path: Path) -> None:
    sc = scn.load(None, [*FLEET, f"mission.duration_s={steps * 0.3:g}"])
    ref = run_inproc(sc)
    async with open_swarm(sc, tmp_path, "lockstep", agents_per_process=per_process) as live:
        assert len(live.procs) == 1 + 16 // per_process
        await live.wait_finished(300)
        summary = live.summary()
    assert summary["steps"] == sc.mission.steps == steps
    assert _comparable(summary) == _comparable(json.loads(json.dumps(ref.summary())))
    got = _timeline(tmp_path)
    assert len(got) == len(ref.recorder.rows)
    for mine, theirs in zip(got, json.loads(json.dumps(ref.recorder.rows))):
        assert mine == theirs, f"step {mine['step']} differs"
    assert summary["bad_input"] == {}
    assert len(summary["runtime"]["agent_busy_s"]) == 16  # every final map arrived
    # nobody restarted, so nobody greets once stepping and nobody answers (answering answers kept a swarm greeting)
    assert summary["runtime"]["radio_greetings_answered"] <= 16
    assert 0 < summary["comm"]["delivered"] < summary["comm"]["sent"]  # loss and range did drop bundles
