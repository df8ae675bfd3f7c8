"""``replay``'s anti-entropy at swarm size: the record store and peer book
(agents.fusion.store, agents.fusion.peers) choose, bundle by bundle, exactly
what the per-record x per-peer rules of the earlier implementation chose
(kept in tests/reference_replay.py as the oracle), under loss, delay,
duplication, a UAV cut off past ``gone_after``, a UAV never heard and
records of an origin outside the swarm; and the beliefs stay bit-equal."""

from __future__ import annotations

import dataclasses
from collections import OrderedDict

import numpy as np
import pytest
import reference_replay
from test_fusion_replay import MODEL as MODEL_3
from test_fusion_replay import Channel, assert_same

from agents.fusion.replay import Replay
from swarm.protocol.records import Gimbal, ObsRecord, Pose, RadioBundle, own_record

DOWN = Gimbal(0.0, 0.0)
CAMERA = MODEL_3.cameras["uav-1"]


def model_for(ids: list[str]):  # type: ignore[no-untyped-def]
    """The test model with a camera for each of ``ids`` and the outsider."""
    cameras = {u: CAMERA for u in [*ids, "zz-out"]}
    return dataclasses.replace(MODEL_3, cameras=cameras, _footprints=OrderedDict(), _by_record=OrderedDict(), _imprints={})


def swarm_records(ids: list[str], n_steps: int, seed: int) -> dict[str, list[ObsRecord]]:
    """UAVs flying +x on parallel lines 120 m apart, seeing a few synthetic targets."""
    rng = np.random.default_rng(seed)
    targets = rng.uniform([100.0, 60.0], [1500.0, 60.0 + 120.0 * len(ids)], size=(2 * len(ids), 2))
    out: dict[str, list[ObsRecord]] = {u: [] for u in ids}
    for k in range(n_steps):
        for i, uid in enumerate(ids):
            x, y = 100.0 + 6.0 * k, 60.0 + 120.0 * i
            near = targets[(np.abs(targets[:, 0] - x) < 60.0) & (np.abs(targets[:, 1] - y) < 60.0)]
            dets = near + rng.normal(0.0, 3.0, near.shape)
            out[uid].append(own_record(uid, k, Pose(x, y, 150.0, 0.0), DOWN, dets))
    return out


def outsider_bundle(step: int) -> RadioBundle:
    """A sender outside the swarm with its own records (kept, relayed) and a digest."""
    rec = own_record("zz-out", step, Pose(400.0, 300.0, 150.0, 0.0), DOWN, np.zeros((0, 2)))
    return RadioBundle("zz-out", step, rec.pose, "global_search", (rec,), (("zz-out", step),))


def run(cls: type, ids: list[str], flying: list[str], n_steps: int, seed: int, budget: int, cut) -> tuple[list, dict]:  # type: ignore[no-untyped-def]
    """Every bundle sent (sender, step, record keys, digest) and the fusions.
    UAVs in ``ids`` but not in ``flying`` never send (a dead UAV)."""
    recs = swarm_records(flying, n_steps, seed)
    model = model_for(ids)
    fusions = {u: cls(model, u, ids, budget) for u in flying}
    channel = Channel(seed, loss=0.3, max_extra=4, dup=0.1, cut=cut, ids=flying)
    sent = []
    for k in range(n_steps):
        for uid in flying:
            f = fusions[uid]
            inbox = channel.deliver(k, uid)
            if hasattr(f, "ingest_all"):  # the step's inbox at once (duplicates in it: one by one)
                f.ingest_all(inbox)
            else:  # the reference: bundle by bundle
                for b in inbox:
                    f.ingest(b)
            if k % 7 == 3 and uid == flying[0]:
                f.ingest(outsider_bundle(k - 1))
            f.observe(k, recs[uid][k])
            out = f.outgoing(k, recs[uid][k].pose, "global_search")
            sent.append((out.sender, out.step, [(r.origin, r.seq) for r in out.records], tuple(out.digest)))
            channel.send(out)
    return sent, fusions


@pytest.mark.parametrize(
    ("n", "budget", "seed"),
    [(8, 700, 1), (12, 900, 2), (12, 2000, 3), (3, 700, 4), (4, 900, 5)],  # 3, 4: peers.EXACT_PEERS' per-peer path
)
def test_the_bundles_are_those_of_the_per_peer_rules(n: int, budget: int, seed: int) -> None:
    ids = [f"u{i:02d}" for i in range(1, n + 1)]
    flying = ids[:-1]  # the last never sends: owed everything (need 3) until it is gone
    cut_off = ids[2]

    def cut(k: int, a: str, b: str) -> bool:  # past gone_after (80 steps), then back
        return 20 <= k < 110 and cut_off in (a, b)

    new_sent, new = run(Replay, ids, flying, 160, seed, budget, cut)
    old_sent, old = run(reference_replay.Replay, ids, flying, 160, seed, budget, cut)
    relays = sum(len(keys) - 1 for _s, _k, keys, _d in new_sent)
    assert relays > 100  # the budget leaves room: the rules were exercised, not skipped
    assert any(o == "zz-out" for _s, _k, keys, _d in new_sent for o, _q in keys)
    for a, b in zip(new_sent, old_sent, strict=True):
        assert a == b
    for uid in flying:
        assert_same(new[uid].belief, old[uid].belief)
        assert new[uid].holdings() == old[uid].holdings()
        assert {k: v for k, v in new[uid].stats.items() if k != "lost"} == old[uid].stats
        assert new[uid].stats["lost"] == 0  # nobody sat out: nothing given up


def test_a_digest_that_fills_the_budget_sends_the_own_record_alone() -> None:
    """64 UAVs' digest is over 600 bytes: nothing but the own record fits,
    and the peer book is not consulted (the earlier rules picked the same)."""
    ids = [f"uav-{i:02d}" for i in range(1, 65)]
    model = model_for(ids)
    f = Replay(model, "uav-01", ids, 600)
    g = reference_replay.Replay(model, "uav-01", ids, 600)
    recs = swarm_records(ids, 3, 5)
    for k in range(3):
        for x in (f, g):
            for uid in ids[1:]:
                if k:
                    x.ingest(RadioBundle(uid, k - 1, recs[uid][k - 1].pose, "global_search", (recs[uid][k - 1],),
                                         tuple((u, k - 1) for u in ids if u != "uav-01")))
            x.observe(k, recs["uav-01"][k])
        a, b = f.outgoing(k, recs["uav-01"][k].pose, "global_search"), g.outgoing(k, recs["uav-01"][k].pose, "global_search")
        assert [r.seq for r in a.records] == [r.seq for r in b.records] == [k]
        assert a.digest == b.digest and len(a.digest) == (64 if k else 1)
    assert f.book.start == 0
