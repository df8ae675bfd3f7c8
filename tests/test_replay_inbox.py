"""``replay`` takes a step's usual inbox (each bundle its sender's next
record of the step last folded, no detection) at once (``_take_fresh``);
the state after it is the state after taking each bundle in turn, bit for
bit: the map, the imprints to re-write, the store's every index, the poses,
the peer book and the stats. Checked on a swarm whose receivers sit before,
between and after their peers in the fold's order, with detections (which
end a run of fresh bundles) and relays (bundles of several records)."""

from __future__ import annotations

import numpy as np
import pytest

from agents.belief import BeliefModel
from agents.fusion.replay import Replay
from swarm.config import loader as scn
from swarm.protocol.records import Gimbal, Pose, RadioBundle, own_record

SC = scn.load(None, ["fleet.count=8", 'fleet.layout="line"'])
IDS = [u.id for u in SC.uavs]
MODEL = BeliefModel.from_scenario(SC)
STEPS = 90


def _record(uid: str, k: int, rng: np.random.Generator):
    """Each UAV flies along its lane beside a target of its own, halfway to
    the lane below (whose footprint covers it), seen (3 m noise) on 4 steps
    of 10: tracks confirmed and updated, so records carry imprints to
    re-write after a Bayes update over their cells."""
    i = IDS.index(uid)
    x, y = 200.0 + 6.0 * k, 150.0 + 160.0 * i  # neighbours' footprints overlap
    seen = (k + i) % 10 < 4
    det = np.array([[x + 20.0 + rng.normal(0, 3), y - 80.0 + rng.normal(0, 3)]]) if seen else np.zeros((0, 2))
    return own_record(uid, k, Pose(x, y, 239.0, 0.0), Gimbal(0.0, 0.0), det)


def _state(f: Replay) -> tuple:
    s = f.store
    return (
        f.belief.q.tobytes(), f.belief.imprints, f.belief.step, f._done, f._dirty,
        {k: [(r.origin, r.seq) for r in v] for k, v in s.by_step.items()}, dict(s.wm), s._wm_arr.tolist(),
        {o: list(v) for o, v in s.seqs.items()}, dict(s.newest), sorted(s.records), {o: set(v) for o, v in s.above.items()},
        f._poses, dict(f.stats), {p: set(v) for p, v in f.book.has.items()}, {k: set(v) for k, v in f.book.holders.items()},
        dict(f.book.sent_at), f.book.W.tobytes(), f._kept.pending,
    )


def _wire(b: RadioBundle) -> tuple:
    return b.sender, b.step, [(r.origin, r.seq) for r in b.records], b.digest.origins, b.digest.seqs.tolist()


@pytest.mark.parametrize(("loss", "budget_bytes"), [(0.0, 600), (0.0, 160), (0.1, 600)])
def test_a_steps_inbox_taken_at_once_is_each_bundle_taken_in_turn(loss: float, budget_bytes: int) -> None:
    """Without loss most bundles are fresh; with a tenth lost, relays and
    late records come between them (and a late record's rollback)."""
    rng = np.random.default_rng(5)
    fast = {u: Replay(MODEL, u, IDS, budget_bytes=budget_bytes) for u in IDS}
    slow = {u: Replay(MODEL, u, IDS, budget_bytes=budget_bytes) for u in IDS}
    for f in slow.values():
        f._take_fresh = lambda bundles: 0  # type: ignore[method-assign]  # every bundle by _take
    taken = {"fresh": 0, "all": 0}
    imprinted = 0
    original = Replay._take_fresh

    def counted(self: Replay, bundles) -> int:
        nonlocal imprinted
        imprinted += bool(self.belief.imprints)
        n = original(self, bundles)
        taken["fresh"] += n
        return n

    Replay._take_fresh = counted  # type: ignore[method-assign]
    try:
        inbox: list[RadioBundle] = []
        relays = 0
        for k in range(STEPS):
            recs = {u: _record(u, k, rng) for u in IDS}
            out = []
            for u in IDS:
                heard = [b for b in inbox if b.sender != u and rng.random() >= loss]
                for f in (fast[u], slow[u]):
                    f.ingest_all(heard)
                assert _state(fast[u]) == _state(slow[u]), (u, k, "heard")
                for f in (fast[u], slow[u]):
                    f.observe(k, recs[u])
                a, b = fast[u].outgoing(k, recs[u].pose, "global_search"), slow[u].outgoing(k, recs[u].pose, "global_search")
                assert _wire(a) == _wire(b)
                out.append(a)
                assert _state(fast[u]) == _state(slow[u]), (u, k)
                taken["all"] += len(heard)
                relays += sum(len(b.records) > 1 for b in heard)
            inbox = out
    finally:
        Replay._take_fresh = original  # type: ignore[method-assign]
    assert imprinted > 0  # some fresh runs came before a last record with imprints to re-write
    if loss == 0:
        assert taken["fresh"] >= 0.3 * taken["all"], taken  # the at-once path really ran (a detection ends a run)
    else:
        assert relays > 100 and 0 < taken["fresh"], (relays, taken)
