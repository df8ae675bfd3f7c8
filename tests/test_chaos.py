"""The chaos test: 8 UAVs over Zenoh in realtime under 30 % loss, with
random crashes (SIGKILL), restarts (new processes) and freezes (SIGSTOP)
for 45 s, then 30 s without faults. Nothing hangs, every process exits,
every UAV is back and sends its final map, and once the faults stop and
the records settle every UAV's map is, bit for bit, the fold of the
records it got (the world rebuilds it from what the agents really made,
``swarm/drivers/runtime/confirmed.py``); those that never crashed (uav-1
and uav-2 only freeze) lack no more than a few of the records another UAV
got (those still in relay), so their maps are the oracle's of what the
swarm holds. A restarted UAV lacks the
records before its floor (``agents/fusion/replay.py``): what its map
misses of them fades as the refill forgets. Run it five times in a row
with ``SWARM_CHAOS_RUNS=5 pytest tests/test_chaos.py`` (the suite runs one)."""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import Any

import pytest

from swarm.config import loader as scn
from swarm.config.faults import FaultPlan
from swarm.drivers.runtime.launcher import open_swarm

UAVS = [f"uav-{i}" for i in range(1, 9)]
FAULTS_UNTIL_S = 45.0
MISSION_S = 75.0
RUNS = int(os.environ.get("SWARM_CHAOS_RUNS", "1"))
STEADY = ("uav-1", "uav-2")  # they only freeze: never restarted, they must hold what the swarm holds
LACKS_AT_MOST = 5  # of about 1700 records: without anti-entropy a UAV lacks hundreds


def chaos_schedule(seed: int) -> list[dict[str, Any]]:
    """Per UAV, from a few seconds in until FAULTS_UNTIL_S: a crash and its
    restart 2-6 s later, or a freeze of 1-4 s, every 8-20 s."""
    rng = random.Random(seed)
    out: list[dict[str, Any]] = []
    for uav in UAVS:
        t = rng.uniform(3.0, 12.0)
        while t < FAULTS_UNTIL_S - 6.0:
            if uav not in STEADY and rng.random() < 0.5:
                down = rng.uniform(2.0, 6.0)
                out += [{"at_s": round(t, 1), "kind": "crash", "uav": uav},
                        {"at_s": round(t + down, 1), "kind": "restart", "uav": uav}]
                t += down
            else:
                for_s = rng.uniform(1.0, 4.0)
                out.append({"at_s": round(t, 1), "kind": "freeze", "uav": uav, "for_s": round(for_s, 1)})
                t += for_s
            t += rng.uniform(8.0, 20.0)
    return out


def _toml(entries: list[dict[str, Any]]) -> str:
    items = ", ".join("{" + ", ".join(f"{k} = {v!r}".replace("'", '"') for k, v in e.items()) + "}" for e in entries)
    return f"faults = [{items}]"


@pytest.mark.timeout(600)
@pytest.mark.parametrize("seed", range(1, RUNS + 1))
async def test_chaos_nothing_hangs_and_the_maps_settle_on_the_oracle(seed: int, tmp_path: Path) -> None:
    faults = chaos_schedule(seed)
    sc = scn.load(None, ["fleet.count=8", 'fleet.layout="line"', f"mission.duration_s={MISSION_S}",
                         "network.loss=0.3", f"seed={seed}", _toml(faults)])
    plan = FaultPlan(sc)
    assert {e.event for e in plan.events} >= {"crash", "restart", "freeze", "thaw"}
    async with open_swarm(sc, tmp_path, "realtime") as live:
        await live.wait_finished(MISSION_S + 120)
        summary = live.summary()
        procs = [*live.procs.values(), *live.ended]
    assert all(p.returncode is not None for p in procs)  # every process ended
    assert summary["steps"] == sc.mission.steps and not summary["interrupted"]
    kinds = {f["event"] for f in summary["faults"]}
    assert {"crash", "restart", "freeze", "thaw"} <= kinds
    check = summary["held_check"]
    assert sorted(check) == UAVS, check  # every UAV is back and sent its final map
    for uid, entry in check.items():
        assert entry["step"] == sc.mission.steps - 1 or entry["step"] > plan.events[-1].step, (uid, entry)
        assert entry["equals_fold_of_held"] is True, (uid, entry)
    for uid in STEADY:  # records another got that it lacks: a few may still be in relay (2 in 1 of 10 runs seen)
        assert check[uid]["lacks"] <= LACKS_AT_MOST, (uid, check[uid])
