"""``replay`` over whole missions: maps and tracks converge to the oracle's
bits once the records stop, two UAVs holding the same records hold the same
bits, and the UAVs agree on who chases which group of targets."""

from __future__ import annotations

from collections.abc import Mapping

import pytest

from agents.brain import AgentBrain
from agents.fusion.replay import Replay, fold
from netem.profiles import netem_config
from swarm.config import loader as scn
from swarm.drivers.lockstep import run_inproc
from swarm.drivers.radio import NetemRadio
from swarm.protocol.records import ObsRecord

# loss 0.3, delays of 1 to 20 steps (uniform jitter of 6 s at 0.3 s a step:
# reordering), duplicates, and the two UAVs cut off from each other for 30 s;
# seed 2: a target is detected at 44 s, so the tracks have something to converge
HOSTILE = [
    "fusion.strategy=replay", "mission.duration_s=120", "seed=2",
    "network.loss=0.3", "network.jitter_s=6.0", "network.duplicate=0.1",
    'network.partitions=[{start_s = 30.0, end_s = 60.0, a = ["uav-1"], b = ["uav-2"]}]',
]
DRAIN_STEPS = 200


def fusions(brains: Mapping[str, AgentBrain]) -> dict[str, Replay]:
    out = {uid: b.fusion for uid, b in brains.items()}
    assert all(isinstance(f, Replay) for f in out.values())
    return out  # type: ignore[return-value]


def same_belief(a, b) -> bool:  # noqa: ANN001
    ta, tb = a.tracks.tracks, b.tracks.tracks
    return (a.step == b.step and a.q.tobytes() == b.q.tobytes() and [t.id for t in ta] == [t.id for t in tb]
            and all(x.x.tobytes() == y.x.tobytes() and x.P.tobytes() == y.P.tobytes() for x, y in zip(ta, tb)))


@pytest.fixture(scope="module")
def hostile_run():
    """The mission, every record made, per-UAV checks at some steps, and the radio."""
    sc = scn.load(None, HOSTILE)
    radio = NetemRadio(netem_config(sc), sc.mission.dt_s)
    records: dict[tuple[str, int], ObsRecord] = {}
    checks: list[tuple[int, str, bool, int]] = []  # step, uav, belief == fold, records of earlier steps missing

    def watch(k: int, brains: Mapping[str, AgentBrain]) -> None:
        for f in fusions(brains).values():
            own = f._own
            assert own is not None and own.step == k
            records[(own.origin, own.seq)] = own
        if k % 80 == 40:  # the belief is the fold of exactly the records held
            for uid, f in fusions(brains).items():
                keys = f.holdings()
                held = [records[key] for key in sorted(keys)]
                missing = sum(r.step < k and key not in keys for key, r in records.items())
                checks.append((k, uid, same_belief(f.belief, fold(f.model, held, k)), missing))

    result = run_inproc(sc, radio=radio, watch=watch)
    return sc, result, radio, records, checks


def test_every_belief_is_the_fold_of_the_records_it_holds(hostile_run) -> None:  # noqa: ANN001
    _, result, _, records, checks = hostile_run
    assert len(checks) == 2 * 5 and all(ok for _, _, ok, _ in checks), checks
    # the UAVs lacked records at those steps (the partition's most): the check had something to tell apart
    assert sum(missing > 0 for *_, missing in checks) >= 4 and max(missing for *_, missing in checks) > 50, checks


def test_maps_and_tracks_become_the_oracles_after_the_last_record(hostile_run) -> None:  # noqa: ANN001
    """After the mission's last step K no new record is made; the radio and
    anti-entropy go on (bundles without records of their own). Every UAV's
    fold at K becomes bit-identical to the oracle's within DRAIN_STEPS."""
    sc, result, radio, records, _ = hostile_run
    last = result.recorder.rows[-1]["step"]
    model = next(iter(result.brains.values())).model
    oracle = fold(model, records.values(), last)
    assert oracle.q.tobytes() == result.oracle_q.tobytes()  # the driver's oracle is the fold of every record
    assert len(oracle.tracks.tracks) >= 1 and len(records) == 2 * (last + 1)
    brains = result.brains
    positions = {uid: (o.pose.x_m, o.pose.y_m) for uid, o in result.world.observe().items()}
    converged: dict[str, int] = {}
    for j in range(last + 1, last + 1 + DRAIN_STEPS):
        for uid in sorted(brains):
            f = brains[uid].fusion
            for bundle in sorted(radio.deliver(j, uid), key=lambda b: (b.sender, b.step)):
                f.ingest(bundle)
        for uid in sorted(brains):
            f = brains[uid].fusion
            radio.send(j, f.outgoing(j, f.poses()[uid][1], brains[uid].mode), positions)
            if uid not in converged and len(f.holdings()) == len(records):
                f.fold_to(last)
                assert same_belief(f.belief, oracle), uid
                converged[uid] = j - last
        if len(converged) == len(brains):
            break
    assert sorted(converged) == sorted(brains), f"not all converged in {DRAIN_STEPS} steps: {converged}"
    # before the drain, the lossy links had left every UAV short of records
    assert max(converged.values()) <= DRAIN_STEPS and max(converged.values()) >= 1


def _assignments(strategy: str, extra: list[str]) -> list[tuple[dict[str, dict[str, tuple[str, ...]]], bool]]:
    """Per step: each UAV's assignment (UAV -> track ids of its group), and
    whether the UAVs held the same records of the steps before (replay only)."""
    sc = scn.load(None, [f"fusion.strategy={strategy}", *extra])
    seen: list[tuple[dict[str, dict[str, tuple[str, ...]]], bool]] = []

    def watch(k: int, brains: Mapping[str, AgentBrain]) -> None:
        held = {frozenset(x for x in b.fusion.holdings() if x[1] < k) for b in brains.values()
                if isinstance(b.fusion, Replay)}
        seen.append(({u: dict(b.assignment) for u, b in brains.items()}, len(held) == 1))

    run_inproc(sc, watch=watch)
    return seen


def _active(seen: list) -> list:  # noqa: ANN001
    return [(a, same) for a, same in seen if any(a.values())]


def _disagree(assignments: dict[str, dict[str, tuple[str, ...]]]) -> bool:
    return len({tuple(sorted(a.items())) for a in assignments.values()}) > 1


def test_with_one_step_links_every_uav_computes_the_same_assignment() -> None:
    active = _active(_assignments("replay", []))
    assert len(active) > 300  # targets were tracked for a good part of the mission
    for step, same_records in active:
        assert same_records
        first, *rest = step.values()
        assert all(a == first for a in rest), step
        # no two UAVs chase one group
        ids = [tid for g in first.values() for tid in g]
        assert len(ids) == len(set(ids))
    assert max(len(next(iter(step.values()))) for step, _ in active) == 2  # both UAVs had a group at times


def test_replay_agrees_on_the_assignment_where_broadcast_cannot() -> None:
    """Loss 0.3 and delays of 1 to 10 steps: broadcast's UAVs build different
    tracks (different ids) and never agree on who chases what; replay's
    agree on most steps (they differ only while their records of the steps
    before differ)."""
    lossy = ["network.loss=0.3", "network.jitter_s=3.0"]
    replay = _active(_assignments("replay", lossy))
    broadcast = _active(_assignments("broadcast", lossy))
    assert len(replay) > 300 and len(broadcast) > 300
    replay_rate = sum(_disagree(a) for a, _ in replay) / len(replay)
    broadcast_rate = sum(_disagree(a) for a, _ in broadcast) / len(broadcast)
    assert replay_rate < 0.15 and broadcast_rate > 0.5, (replay_rate, broadcast_rate)
