"""The ``replay`` fusion strategy: the incremental fold (checkpoints and
rollback) is bit-identical to the fold from scratch, whatever the loss,
delay, duplication and reordering; anti-entropy converges every UAV to the
oracle; bundles keep to the byte budget and relay third parties' records;
compaction keeps memory bounded."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import pytest

from agents.belief import Belief, BeliefModel
from agents.fusion.checkpoints import Checkpoints
from agents.fusion.replay import Replay, fold
from agents.fusion.sizes import bundle_size, record_size
from swarm.config import loader as scn
from swarm.protocol import wire
from swarm.protocol.records import Gimbal, ObsRecord, Pose, RadioBundle, own_record

IDS = ["uav-1", "uav-2", "uav-3"]
SC = scn.load(
    None,
    [
        'uavs=[{id="uav-1", position_m=[100.0,100.0], heading_deg=0.0},'
        ' {id="uav-2", position_m=[100.0,700.0], heading_deg=0.0},'
        ' {id="uav-3", position_m=[100.0,1300.0], heading_deg=0.0}]'
    ],
)
MODEL = BeliefModel.from_scenario(SC)
DOWN = Gimbal(0.0, 0.0)
DT = SC.mission.dt_s
SPEED = 20.0  # m/s: 6 m a step
HALF_VIEW_M = 70.0  # inside the half-width of the nadir footprint from 150 m (80 m)
# (x0, y0, vx, vy): near the three straight paths y = 100, 700, 1300
TARGETS = [
    (250.0, 115.0, 1.0, 0.5),
    (600.0, 90.0, -0.5, 1.0),
    (330.0, 690.0, 0.5, -1.0),
    (700.0, 720.0, 1.0, 0.0),
    (450.0, 1310.0, -1.0, 0.5),
    (520.0, 1280.0, 0.0, 1.0),
]
Records = dict[str, list[ObsRecord]]


# ------------------------------------------------------------------ helpers
def _detections(rng: np.random.Generator, x: float, y: float, targets: list[np.ndarray]) -> np.ndarray:
    seen = [t for t in targets if abs(t[0] - x) < HALF_VIEW_M and abs(t[1] - y) < HALF_VIEW_M]
    return np.array([t + rng.normal(0.0, 3.0, 2) for t in seen], dtype=float).reshape(-1, 2)


def straight_records(n_steps: int, seed: int = 7) -> Records:
    """Three UAVs flying +x along y = 100, 700, 1300 m, gimbal down, seeing
    slowly moving synthetic targets with 3 m noise."""
    rng = np.random.default_rng(seed)
    out: Records = {u: [] for u in IDS}
    for k in range(n_steps):
        targets = [np.array([x0 + vx * k * DT, y0 + vy * k * DT]) for x0, y0, vx, vy in TARGETS]
        for i, uid in enumerate(IDS):
            x, y = 100.0 + SPEED * DT * k, 100.0 + 600.0 * i
            pose = Pose(x, y, 150.0, 0.0)
            out[uid].append(own_record(uid, k, pose, DOWN, _detections(rng, x, y, targets)))
    return out


def circling_records(n_steps: int, seed: int = 11, period: int = 60) -> Records:
    """Three UAVs circling forever (poses repeat every ``period`` steps, so
    footprints are cached), each passing over one static target per lap."""
    rng = np.random.default_rng(seed)
    out: Records = {u: [] for u in IDS}
    for k in range(n_steps):
        a = 2.0 * math.pi * (k % period) / period
        for i, uid in enumerate(IDS):
            cx, cy = 500.0 + 700.0 * i, 760.0
            x, y = cx + 300.0 * math.cos(a), cy + 300.0 * math.sin(a)
            targets = [np.array([cx + 300.0, cy + 20.0])]
            pose = Pose(x, y, 150.0, a + math.pi / 2)
            out[uid].append(own_record(uid, k, pose, DOWN, _detections(rng, x, y, targets)))
    return out


def every(records: Records) -> list[ObsRecord]:
    return [r for uid in IDS for r in records[uid]]


def assert_same(a: Belief, b: Belief) -> None:
    assert a.step == b.step
    assert np.array_equal(a.q, b.q)
    ta, tb = a.tracks.tracks, b.tracks.tracks
    assert [t.id for t in ta] == [t.id for t in tb]
    for x, y in zip(ta, tb):
        assert np.array_equal(x.x, y.x) and np.array_equal(x.P, y.P)
        assert (x.step, x.born_step, x.hits, x.confirmed, x.last_hit_step) == (
            y.step, y.born_step, y.hits, y.confirmed, y.last_hit_step)  # fmt: skip


def bundle(sender: str, step: int, records: Sequence[ObsRecord],
           digest: tuple[tuple[str, int], ...] = ()) -> RadioBundle:  # fmt: skip
    return RadioBundle(sender, step, Pose(0.0, 0.0, 150.0, 0.0), "global_search", tuple(records), digest)


class Channel:
    """A seeded fake radio: each bundle reaches each other UAV unless lost
    (``loss``) or cut (``cut(step, a, b)``), after 1 + U{0..max_extra} steps,
    and a second time (independent delay) with probability ``dup``."""

    def __init__(self, seed: int, loss: float = 0.0, max_extra: int = 0, dup: float = 0.0,
                 cut: Callable[[int, str, str], bool] = lambda k, a, b: False,
                 ids: Sequence[str] = IDS) -> None:  # fmt: skip
        self.rng = np.random.default_rng(seed)
        self.loss, self.max_extra, self.dup, self.cut, self.ids = loss, max_extra, dup, cut, ids
        self.queue: dict[tuple[int, str], list[RadioBundle]] = {}

    def send(self, b: RadioBundle) -> None:
        for r in self.ids:
            if r == b.sender or self.cut(b.step, b.sender, r) or self.rng.random() < self.loss:
                continue
            for _ in range(2 if self.rng.random() < self.dup else 1):
                at = b.step + 1 + int(self.rng.integers(0, self.max_extra + 1))
                self.queue.setdefault((at, r), []).append(b)

    def deliver(self, step: int, uid: str) -> list[RadioBundle]:
        """The bundles due at ``step``, in the canonical order (sender, step)."""
        return sorted(self.queue.pop((step, uid), []), key=lambda b: (b.sender, b.step))


def run(records: Records, n_steps: int, channel: Channel, fusions: dict[str, Replay],
        sent: list[RadioBundle] | None = None, inboxes: dict[int, list[RadioBundle]] | None = None,
        until: Callable[[int], bool] | None = None) -> int:  # fmt: skip
    """Lockstep: each step each UAV ingests what is due, observes its record
    (while it has one; after that its belief stays put) and sends one
    bundle. Returns the last step run."""
    k = 0
    for k in range(n_steps):
        for uid in IDS:
            f = fusions[uid]
            inbox = channel.deliver(k, uid)
            if inboxes is not None and uid == "uav-2":
                inboxes[k] = inbox
            for b in inbox:
                f.ingest(b)
            own = records[uid][k] if k < len(records[uid]) else None
            if own is not None:
                f.observe(k, own)
            pose = own.pose if own is not None else records[uid][-1].pose
            out = f.outgoing(k, pose, "global_search")
            if sent is not None:
                sent.append(out)
            channel.send(out)
        if until is not None and until(k):
            break
    return k


# ------------------------------------------------------------------ the fold
def test_fold_is_the_canonical_definition() -> None:
    recs = straight_records(40)
    shuffled = every(recs)[::-1] + every(recs)[:10]  # any order, duplicates
    b = Belief.initial(MODEL)
    for s in range(31):
        b.advance(MODEL, s)
        for rec in sorted((r for r in every(recs) if r.step == s), key=lambda r: (r.origin, r.seq)):
            b.apply(MODEL, rec)
    assert_same(fold(MODEL, shuffled, 30), b)
    assert len(b.tracks.tracks) > 0 and np.any(b.q < 0.5)


@pytest.mark.parametrize("me", ["uav-1", "uav-3"])  # own record first, last in canonical order
def test_one_step_late_peer_records_equal_the_oracle_at_every_step(me: str) -> None:
    """The common case: the peers' records of k - 1 arrive at k. The oracle
    runs beside: the canonical fold of every record through k - 1 (all held
    by then), advanced to k, plus the own record of k."""
    n = 140
    recs = straight_records(n)
    f = Replay(MODEL, me, IDS)
    complete = Belief.initial(MODEL)  # every record of the steps < k folded
    lost_ids: list[str] = []
    replays: list[int] = []  # uav-3: steps redone, at the steps whose peer records carry detections
    for k in range(n):
        for peer in IDS:
            if k > 0 and peer != me:
                f.ingest(bundle(peer, k - 1, [recs[peer][k - 1]]))
        before = f.stats["replayed_steps"]
        lost = f.observe(k, recs[me][k])
        oracle = complete.copy()
        assert lost == oracle.advance(MODEL, k)  # the tracks lost from k - 1 to k
        oracle.apply(MODEL, recs[me][k])
        assert_same(f.belief, oracle)
        if k % 20 == 0:
            held = [r for u in IDS for r in recs[u][:k]] + [recs[me][k]]
            assert_same(f.belief, fold(MODEL, held, k))
        if k >= 2 and me == "uav-1":  # the peers' records sort after the own one: applied, nothing redone
            assert f.stats["replayed_steps"] == 0 and f.stats["appended"] == 2 * (k - 1) + 2
        elif k >= 2:
            # peers' records of k - 1 without detections are applied before the
            # own one without a rollback (their Bayes updates commute, the own
            # record's imprints are written again); any other takes the cheap
            # path: back to the settled copy at k - 2, k - 1 redone
            seen = any(len(recs[p][k - 1].detections) for p in IDS if p != me)
            assert f.stats["replayed_steps"] - before == int(seen)
            replays.append(int(seen))
        lost_ids += lost
        complete.advance(MODEL, k)
        for u in IDS:
            complete.apply(MODEL, recs[u][k])
    assert len(f.belief.tracks.tracks) > 0 and lost_ids
    if me == "uav-3":  # both paths were taken
        assert 0 < sum(replays) < len(replays)


def test_a_record_sixty_steps_late_equals_the_oracle() -> None:
    recs = straight_records(101)
    f = Replay(MODEL, "uav-1", IDS)
    late = recs["uav-2"][40]
    held: list[ObsRecord] = []
    for k in range(101):
        if k == 100:
            f.ingest(bundle("uav-3", 99, [late]))
            held.append(late)
        for peer in ("uav-2", "uav-3"):
            if k > 0 and recs[peer][k - 1] is not late:
                f.ingest(bundle(peer, k - 1, [recs[peer][k - 1]]))
                held.append(recs[peer][k - 1])
        before = f.stats["replayed_steps"]
        f.observe(k, recs["uav-1"][k])
        held.append(recs["uav-1"][k])
        if k in (99, 100):
            assert_same(f.belief, fold(MODEL, held, k))
    assert f.stats["replayed_steps"] - before <= 60 + f.checkpoint_every
    assert ("uav-2", 40) in f.holdings() and f.digest() == (("uav-1", 100), ("uav-2", 99), ("uav-3", 99))


def test_prepare_ahead_gives_the_bits_and_stats_of_observe_alone() -> None:
    """The runtime's agents fold the bundles delivered at k while the world
    settles k (``prepare``): the beliefs, checkpoints, views and stats are
    then those of a UAV that only observes, at every step."""
    n = 160
    recs = straight_records(n, seed=3)
    ahead, plain = Channel(5, loss=0.3, max_extra=12, dup=0.1), Channel(5, loss=0.3, max_extra=12, dup=0.1)
    a = {u: Replay(MODEL, u, IDS) for u in IDS}
    b = {u: Replay(MODEL, u, IDS) for u in IDS}
    early = 0  # rollbacks done by prepare
    for k in range(n):
        for uid in IDS:
            for f, ch in ((a[uid], ahead), (b[uid], plain)):
                for got in ch.deliver(k, uid):
                    f.ingest(got)
            before = a[uid].stats["rollbacks"]
            a[uid].prepare(k)
            early += a[uid].stats["rollbacks"] - before
            lost = a[uid].observe(k, recs[uid][k]), b[uid].observe(k, recs[uid][k])
            assert lost[0] == lost[1]
            assert_same(a[uid].belief, b[uid].belief)
            assert a[uid].stats == b[uid].stats
            assert sorted(a[uid]._kept.ring) == sorted(b[uid]._kept.ring)
            assert (a[uid]._kept.settled or (None,))[0] == (b[uid]._kept.settled or (None,))[0]
            assert [t.id for t in a[uid]._view[1]] == [t.id for t in b[uid]._view[1]]
            pose = recs[uid][k].pose
            ahead.send(a[uid].outgoing(k, pose, "global_search"))
            plain.send(b[uid].outgoing(k, pose, "global_search"))
    assert early > 20  # prepare did the rollbacks, not observe
    assert sum(f.stats["rollbacks"] for f in b.values()) >= early


def test_a_replay_longer_than_the_dense_window_keeps_the_ring_of_an_on_time_fold(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A record 150 steps late replays 159 steps, copying only the steps its
    ring keeps: the checkpoints are then those of a UAV that had the record
    on time, bit for bit."""
    recs = straight_records(171)
    late = recs["uav-2"][20]
    slow, prompt = Replay(MODEL, "uav-1", IDS), Replay(MODEL, "uav-1", IDS)
    for k in range(170):
        for f in (slow, prompt):
            if k > 0:
                f.ingest(bundle("uav-2", k - 1, [r for r in [recs["uav-2"][k - 1]] if f is prompt or r is not late]))
                f.ingest(bundle("uav-3", k - 1, [recs["uav-3"][k - 1]]))
            f.observe(k, recs["uav-1"][k])
    copies: list[int] = []
    real = Checkpoints.put

    def counted(self: Checkpoints, s: int, copy: Belief | None, settle: int | None) -> None:
        if copy is not None and self is slow._kept:
            copies.append(s)
        real(self, s, copy, settle)

    monkeypatch.setattr(Checkpoints, "put", counted)
    assert slow.stats["replayed_steps"] == 0
    for f in (slow, prompt):
        f.ingest(bundle("uav-2", 169, [recs["uav-2"][169]]))
        f.ingest(bundle("uav-3", 169, [recs["uav-3"][169]] + ([late] if f is slow else [])))
        f.observe(170, recs["uav-1"][170])
    assert slow.stats["replayed_steps"] == 159  # 11..169, from the sparse checkpoint at 10
    assert sorted(slow._kept.ring) == sorted(prompt._kept.ring) and len(slow._kept.ring) < 100
    for s in slow._kept.ring:
        assert_same(slow._kept.ring[s], prompt._kept.ring[s])
    assert_same(slow.belief, prompt.belief)
    assert slow._kept.settled is not None
    assert set(copies) <= set(slow._kept.ring) | {slow._kept.settled[0]}  # the steps the ring keeps, not all 160
    assert len(copies) < 160 - 60


def test_records_of_future_steps_are_held_not_folded() -> None:
    recs = straight_records(12)
    f = Replay(MODEL, "uav-1", IDS)
    f.ingest(bundle("uav-2", 0, [recs["uav-2"][10], recs["uav-2"][0]]))
    f.observe(0, recs["uav-1"][0])
    assert_same(f.belief, fold(MODEL, [recs["uav-2"][0], recs["uav-1"][0]], 0))
    assert f.digest() == (("uav-1", 0), ("uav-2", 0))  # seq 10 is above a gap
    assert ("uav-2", 10) in f.holdings()
    for k in range(1, 12):
        f.observe(k, recs["uav-1"][k])
    held = [recs["uav-1"][k] for k in range(12)] + [recs["uav-2"][0], recs["uav-2"][10]]
    assert_same(f.belief, fold(MODEL, held, 11))


# ------------------------------------------------------------------ determinism
def test_same_records_give_the_same_bits_whatever_the_arrival() -> None:
    """Two copies of uav-2 fed the same bundles, one as delivered, the other
    shuffled, duplicated and partly deferred (with other checkpoint
    settings): wherever they hold the same records, the same bits."""
    n = 120
    recs = straight_records(n)
    ch = Channel(3, loss=0.3, max_extra=20, dup=0.1)
    inboxes: dict[int, list[RadioBundle]] = {}
    run(recs, n, ch, {u: Replay(MODEL, u, IDS) for u in IDS}, inboxes=inboxes)
    a = Replay(MODEL, "uav-2", IDS)
    b = Replay(MODEL, "uav-2", IDS, checkpoint_every=3, checkpoints=4)
    rng = np.random.default_rng(5)
    deferred: dict[int, list[RadioBundle]] = {}
    equal_steps = 0
    for k in range(n + 6):
        inbox = inboxes.get(k, [])
        for x in inbox:
            a.ingest(x)
        mine = list(inbox) + [inbox[i] for i in range(len(inbox)) if rng.random() < 0.3]
        rng.shuffle(mine)
        for x in mine:
            if rng.random() < 0.1:
                deferred.setdefault(k + int(rng.integers(1, 6)), []).append(x)
            else:
                b.ingest(x)
        for x in deferred.pop(k, []):
            b.ingest(x)
        if k < n:
            a.observe(k, recs["uav-2"][k])
            b.observe(k, recs["uav-2"][k])
        else:
            a.fold_to(k)
            b.fold_to(k)
        if a.holdings() == b.holdings():
            equal_steps += 1
            assert a.digest() == b.digest()
            assert_same(a.belief, b.belief)
            if k % 20 == 0:
                holds = a.holdings()
                held = [r for u in IDS for r in recs[u] if (u, r.seq) in holds]
                assert_same(a.belief, fold(MODEL, held, k))
    assert equal_steps >= 30
    assert a.holdings() == b.holdings() and b.stats["duplicates"] > 0 and b.stats["rollbacks"] > 0


# ------------------------------------------------------------------ the network
def test_anti_entropy_converges_to_the_oracle_within_budget() -> None:
    n_rec, partition = 150, (50, 120)

    def cut(k: int, a: str, b: str) -> bool:
        return partition[0] <= k < partition[1] and "uav-3" in (a, b)

    recs = straight_records(n_rec)
    everything = frozenset((r.origin, r.seq) for r in every(recs))
    ch = Channel(1, loss=0.3, max_extra=20, dup=0.1, cut=cut)
    fusions = {u: Replay(MODEL, u, IDS) for u in IDS}
    sent: list[RadioBundle] = []
    last = run(recs, n_rec + 200, ch, fusions, sent=sent,
               until=lambda k: k >= n_rec and all(f.holdings() == everything for f in fusions.values()))  # fmt: skip
    took = last - (n_rec - 1)
    assert all(f.holdings() == everything for f in fusions.values()), "no convergence"
    assert took <= 120, took
    # the beliefs stayed at the last record's step while the late records
    # came in: folded there, then advanced to the final step
    oracle, final = fold(MODEL, every(recs), n_rec - 1), fold(MODEL, every(recs), last)
    assert len(oracle.tracks.tracks) >= 2 and np.any(oracle.q < 0.1)
    for f in fusions.values():
        assert f.digest() == (("uav-1", n_rec - 1), ("uav-2", n_rec - 1), ("uav-3", n_rec - 1))
        f.fold_to(n_rec - 1)
        assert_same(f.belief, oracle)
        f.fold_to(last)
        assert_same(f.belief, final)

    # budget, order, estimate
    own_counts = 0
    for b in sent:
        recs_out = list(b.records)
        own = recs_out[:1] if recs_out and recs_out[0].origin == b.sender and recs_out[0].step == b.step else []
        own_counts += len(own)
        rest = recs_out[len(own):]
        assert bundle_size(b) <= 600 or not rest
        keys = [(r.step, r.origin, r.seq) for r in rest]
        assert keys == sorted(keys) and len(set(keys)) == len(keys)
    assert own_counts == 3 * n_rec  # the own record always goes first
    assert sum(len(b.records) for b in sent) > 3 * n_rec  # and gaps were refilled
    for b in sent[::7]:
        real = len(wire.encode_radio(b))
        assert real <= bundle_size(b) <= real + 8 + 9 * len(b.records) + 4 * len(b.digest)


def test_records_are_relayed_around_a_cut_link() -> None:
    """uav-1 and uav-3 cannot hear each other; uav-2 hears both and relays."""
    n = 60
    recs = straight_records(n)
    ch = Channel(2, cut=lambda k, a, b: {a, b} == {"uav-1", "uav-3"})
    fusions = {u: Replay(MODEL, u, IDS) for u in IDS}
    via: list[tuple[int, str, int]] = []  # (step, sender, seq) of uav-3's records reaching uav-1
    ingest = fusions["uav-1"].ingest

    def spy(b: RadioBundle) -> None:
        via.extend((b.step + 1, b.sender, r.seq) for r in b.records if r.origin == "uav-3")
        ingest(b)

    fusions["uav-1"].ingest = spy  # type: ignore[method-assign]
    run(recs, n, ch, fusions)
    assert via and {s for _, s, _ in via} == {"uav-2"}
    held = {s for o, s in fusions["uav-1"].holdings() if o == "uav-3"}
    assert held >= set(range(n - 4))  # relayed with a lag of a few steps
    assert max(at - seq for at, _, seq in via) <= 4
    holds = fusions["uav-1"].holdings()
    held_all = [r for u in IDS for r in recs[u] if (u, r.seq) in holds]
    assert_same(fusions["uav-1"].belief, fold(MODEL, held_all, n - 1))


def test_a_peer_silent_past_gone_after_catches_up_when_heard_again() -> None:
    n_rec = 140
    recs = straight_records(n_rec)
    everything = frozenset((r.origin, r.seq) for r in every(recs))
    ch = Channel(6, cut=lambda k, a, b: 10 <= k < 130 and "uav-3" in (a, b))  # 120 steps > gone_after
    fusions = {u: Replay(MODEL, u, IDS) for u in IDS}
    assert fusions["uav-1"].book.gone_after < 120
    last = run(recs, n_rec + 150, ch, fusions,
               until=lambda k: k >= n_rec and all(f.holdings() == everything for f in fusions.values()))  # fmt: skip
    assert all(f.holdings() == everything for f in fusions.values())
    assert last - (n_rec - 1) <= 100, last
    oracle = fold(MODEL, every(recs), n_rec - 1)
    for f in fusions.values():
        f.fold_to(n_rec - 1)
        assert_same(f.belief, oracle)


def test_the_budget_holds_and_the_own_record_always_goes() -> None:
    recs = straight_records(120)
    f = Replay(MODEL, "uav-1", IDS, budget_bytes=400)
    sends: dict[int, list[int]] = {}
    for k in range(120):
        f.observe(k, recs["uav-1"][k])
        out = f.outgoing(k, recs["uav-1"][k].pose, "global_search")
        assert out.records[0] is recs["uav-1"][k]
        assert bundle_size(out) <= 400 or len(out.records) == 1
        steps = [r.step for r in out.records[1:]]
        assert steps == sorted(steps)
        for r in out.records:
            sends.setdefault(r.step, []).append(k)
        if k > f.book.gone_after:  # nobody heard from for that long: only the own record goes
            assert len(out.records) == 1
    # nobody heard from, so owed everything: resent after 10, 20, then 40 steps
    assert sends[0] == [0, 10, 30, 70]
    assert sum(len(t) > 1 for t in sends.values()) > 30
    for times in sends.values():
        gaps = [b - a for a, b in zip(times, times[1:])]
        assert all(g >= 10 for g in gaps) and gaps == sorted(gaps)
    f = Replay(MODEL, "uav-1", IDS, budget_bytes=400)
    for k in range(30):
        f.observe(k, recs["uav-1"][k])
    big = ObsRecord("uav-1", 30, 30, recs["uav-1"][0].pose, DOWN, np.zeros((60, 2)) + 500.0)
    f.observe(30, big)
    out = f.outgoing(30, big.pose, "global_search")
    assert out.records == (big,) and bundle_size(out) > 400 and record_size(big) > 400
    # a peer whose digest shows the records gets nothing more but the own record
    g = Replay(MODEL, "uav-1", ["uav-1", "uav-2"])
    for k in range(5):
        g.observe(k, recs["uav-1"][k])
    g.ingest(bundle("uav-2", 4, [], (("uav-1", 4),)))
    g.observe(5, recs["uav-1"][5])
    assert g.outgoing(5, recs["uav-1"][5].pose, "global_search").records == (recs["uav-1"][5],)


def test_poses_are_the_newest_known() -> None:
    recs = straight_records(10)
    f = Replay(MODEL, "uav-1", IDS)
    f.ingest(bundle("uav-2", 3, [recs["uav-3"][5]]))
    f.ingest(bundle("uav-3", 2, []))  # an older bundle pose does not win
    f.observe(0, recs["uav-1"][0])
    p = f.poses()
    assert sorted(p) == IDS
    assert p["uav-1"] == (0, recs["uav-1"][0].pose) and p["uav-3"] == (5, recs["uav-3"][5].pose)
    assert p["uav-2"][0] == 3


def test_observe_rejects_a_foreign_record() -> None:
    recs = straight_records(2)
    f = Replay(MODEL, "uav-1", IDS)
    with pytest.raises(ValueError, match=r"own record \('uav-2', step 0\) is not 'uav-1''s of step 0"):
        f.observe(0, recs["uav-2"][0])
    with pytest.raises(ValueError, match=r"own record \('uav-1', step 0\) is not 'uav-1''s of step 1"):
        f.observe(1, recs["uav-1"][0])


# ------------------------------------------------------------------ memory
def test_compaction_keeps_the_store_bounded_on_a_long_mission() -> None:
    n = 3000
    recs = circling_records(n)
    fusions = {u: Replay(MODEL, u, IDS) for u in IDS}
    ch = Channel(4)
    peak = [0, 0]
    sizes: list[tuple[int, int]] = []

    def watch(k: int) -> bool:
        for f in fusions.values():
            r, c = f.store_size()
            if k >= 50:
                peak[0], peak[1] = max(peak[0], r), max(peak[1], c)
            if k % 500 == 499:
                sizes.append((r, c))
        return False

    run(recs, n, ch, fusions, until=watch)
    f = fusions["uav-1"]
    assert f.stats["compactions"] > 100 and f.stats["stale"] == 0
    assert peak[0] <= 3 * (f.checkpoint_every + 8), peak  # records: about 10 steps' worth
    # copies: the base, the settled one, and the dense window's since the last compaction (every 10 steps)
    assert peak[1] <= f.checkpoint_every + 4, peak
    everything = {(r.origin, r.seq) for r in every(recs)}
    for g in fusions.values():  # all but the peers' records of the last step, still in flight
        held = g.holdings()
        assert held == everything - {(u, n - 1) for u in IDS if u != g.id}
        assert_same(g.belief, fold(MODEL, [r for r in every(recs) if (r.origin, r.seq) in held], n - 1))
    assert len(f.book.sent_at) <= peak[0] and len(f.book.holders) <= peak[0]
    # with the peers' last records in, all three hold the oracle
    oracle = fold(MODEL, every(recs), n - 1)
    assert np.any(oracle.q < 0.1)
    for g in fusions.values():
        for b in ch.deliver(n, g.id):
            g.ingest(b)
        g.fold_to(n - 1)
        assert_same(g.belief, oracle)
    # a late duplicate of a compacted record is recognised and dropped
    f.ingest(bundle("uav-2", n, [recs["uav-3"][5]]))
    assert f.stats["duplicates"] > 0 and f.stats["stale"] == 0


def test_the_ring_is_bounded_and_older_records_replay_from_scratch() -> None:
    recs = straight_records(61)
    f = Replay(MODEL, "uav-1", IDS, checkpoint_every=5, checkpoints=3, dense_steps=8)
    held = []
    for k in range(61):
        if k == 60:  # older than the ring's oldest checkpoint (40)
            f.ingest(bundle("uav-2", 59, [recs["uav-2"][3]]))
            held.append(recs["uav-2"][3])
        f.observe(k, recs["uav-1"][k])
        held.append(recs["uav-1"][k])
        assert f.store_size()[1] <= 3 + f.dense_steps + 1  # the sparse ring, the dense window, the settled copy
    assert f.store_size()[1] == 3 + 8  # 40, 45, 50 and the dense 53..60 (one of them the settled copy)
    assert Replay(MODEL, "uav-1", IDS).dense_steps == 64  # the chapter's 78 kB map: the full DENSE_STEPS
    assert f.stats["replayed_steps"] == 60
    assert_same(f.belief, fold(MODEL, held, 60))


def test_a_record_within_the_dense_window_replays_from_the_step_before_it() -> None:
    recs = straight_records(40)
    f = Replay(MODEL, "uav-1", IDS)
    held = []
    for k in range(40):
        if k == 39:  # the peer's record of step 23, 16 steps late: back to the checkpoint of step 22
            f.ingest(bundle("uav-2", 38, [recs["uav-2"][23]]))
            held.append(recs["uav-2"][23])
        before = f.stats["replayed_steps"]
        f.observe(k, recs["uav-1"][k])
        held.append(recs["uav-1"][k])
    assert f.stats["replayed_steps"] - before == 38 - 22
    assert_same(f.belief, fold(MODEL, held, 39))


def test_an_unheard_uav_blocks_compaction() -> None:
    recs = straight_records(40)
    f = Replay(MODEL, "uav-1", IDS)
    for k in range(40):
        if k > 0:
            f.ingest(bundle("uav-2", k - 1, [recs["uav-2"][k - 1]], (("uav-1", k - 2), ("uav-2", k - 1))))
        f.observe(k, recs["uav-1"][k])
    assert f.stats["compactions"] == 0 and f.store_size()[0] == 40 + 39


def test_the_shared_view_is_the_fold_of_the_step_before_and_the_recent_record_holders() -> None:
    recs = straight_records(60)
    f = Replay(MODEL, "uav-1", IDS)
    for k in range(60):
        if 0 < k <= 20:  # uav-3 falls silent after its record of step 19; uav-2 keeps coming
            f.ingest(bundle("uav-3", k - 1, [recs["uav-3"][k - 1]]))
        if k > 0:
            f.ingest(bundle("uav-2", k - 1, [recs["uav-2"][k - 1]]))
        f.observe(k, recs["uav-1"][k])
    # at step 59, the view is the fold of step 58 (which holds no uav-3 record after 19)
    held = [r for u in IDS for r in recs[u][: 59 if u != "uav-3" else 20]]
    expected = MODEL.tracker.confirmed(fold(MODEL, held, 58).tracks)
    tracks, uavs = f.shared_view(59, timeout_steps=50)
    assert tracks and [t.id for t in tracks] == [t.id for t in expected]
    assert all(a.x.tobytes() == b.x.tobytes() and a.P.tobytes() == b.P.tobytes() for a, b in zip(tracks, expected))
    # each UAV at the pose of its newest record before step 59; uav-3's (of step 19) is 39 steps old
    assert uavs == [("uav-1", recs["uav-1"][58].pose), ("uav-2", recs["uav-2"][58].pose),
                    ("uav-3", recs["uav-3"][19].pose)]
    assert [u for u, _ in f.shared_view(59, timeout_steps=30)[1]] == ["uav-1", "uav-2"]  # too old: left out
    assert f.shared_view(58, timeout_steps=50) == ([], [])  # only the view of the step folded to
    quiet = Replay(MODEL, "uav-1", IDS)  # nothing seen, nothing confirmed: nothing to assign, no UAV listed
    for k in range(3):
        if k > 0:
            quiet.ingest(bundle("uav-2", k - 1, [_unseen(recs["uav-2"][k - 1])]))
        quiet.observe(k, _unseen(recs["uav-1"][k]))
    assert quiet.shared_view(2, timeout_steps=50) == ([], [])


def _unseen(rec: ObsRecord) -> ObsRecord:
    return own_record(rec.origin, rec.step, rec.pose, rec.gimbal, np.zeros((0, 2)))


def test_a_senders_own_record_above_its_watermark_is_booked_as_held_by_it() -> None:
    """The peer book learns what a sender holds above its digest's watermark
    from what it sends (``PeerBook.sent_by``); ``_take`` skips the book only
    for a sender's own record its digest covers. uav-2 sends its records 2
    and 3 with a digest that stops at 0 (a gap at 1): the book keeps both as
    uav-2's; its covered record 0, sent again, adds nothing."""
    recs = straight_records(4)
    f = Replay(MODEL, "uav-1", IDS)
    f.ingest(bundle("uav-2", 3, [recs["uav-2"][0], recs["uav-2"][2], recs["uav-2"][3]], (("uav-2", 0),)))
    assert f.book.has["uav-2"] == {("uav-2", 2), ("uav-2", 3)}
    assert f.book.holders == {("uav-2", 2): {"uav-2"}, ("uav-2", 3): {"uav-2"}}
