"""A 30-minute mission holds no more at its end than in its middle: the
swarm's memory does not grow with the steps. Per UAV under ``replay`` and
a lossy radio: the records stored (compaction drops what everyone holds),
the belief copies kept (a bounded ring), and netem's latency tallies
(bounded buckets, netem/latency.py) stay flat from the first third of the
mission to its end. What an agent process keeps besides its brain is
bounded by construction: its own poses (``POSE_MEMORY`` steps), the newest
step heard per peer, its radio latency tally."""

from __future__ import annotations

from collections.abc import Mapping

from agents.brain import AgentBrain
from agents.fusion.replay import Replay
from netem.profiles import netem_config
from swarm.config import loader as scn
from swarm.drivers.lockstep import run_inproc
from swarm.drivers.radio import NetemRadio

STEPS = 6000  # 30 minutes at 0.3 s
EVERY = 250
SPARSE = 32  # replay's sparse checkpoints (its ``checkpoints``)
HELD_AT_MOST = 250  # records stored at once (they wander between 20 and 120 over an hour; with no compaction: 12,000)
GROWTH = 2.0  # the last third's mean at most this times the first third's (a leak of a record a step fails it)


def test_a_half_hour_mission_holds_no_more_at_its_end() -> None:
    sc = scn.load(None, ["mission.duration_s=1800", "network.profile=lossy"])
    assert sc.mission.steps == STEPS
    radio = NetemRadio(netem_config(sc), sc.mission.dt_s)
    samples: dict[int, dict[str, tuple[int, int]]] = {}
    buckets: dict[int, int] = {}

    def watch(k: int, brains: Mapping[str, AgentBrain]) -> None:
        if (k + 1) % EVERY == 0:
            samples[k + 1] = {u: b.fusion.store_size() for u, b in brains.items() if isinstance(b.fusion, Replay)}
            buckets[k + 1] = sum(len(t.latency.counts) for t in radio.counters.links.values())

    result = run_inproc(sc, radio=radio, timeline=False, watch=watch)
    assert result.recorder.steps == STEPS and sorted(samples[STEPS]) == ["uav-1", "uav-2"]
    first = [k for k in samples if k <= STEPS // 3]
    last = [k for k in samples if k > 2 * STEPS // 3]
    for uid in ("uav-1", "uav-2"):
        records = {k: samples[k][uid][0] for k in samples}
        copies = {k: samples[k][uid][1] for k in samples}
        assert 50 < max(records.values()) <= HELD_AT_MOST, records  # the lossy radio leaves records to hold
        mean = {part: sum(records[k] for k in ks) / len(ks) for part, ks in (("first", first), ("last", last))}
        assert mean["last"] <= GROWTH * mean["first"], (mean, records)
        fusion = result.brains[uid].fusion
        assert isinstance(fusion, Replay)
        ring = fusion.dense_steps + SPARSE + 2  # the dense window, the sparse steps, the settled and the base copies
        assert max(copies.values()) <= ring, copies
    delivered = radio.counters.totals()["delivered"]
    assert delivered > 5000 and buckets[STEPS] < 2000, buckets  # one latency a delivery would be > 5000
    assert buckets[STEPS] <= buckets[STEPS // 3] + 20, buckets  # the buckets fill early, then hardly grow
