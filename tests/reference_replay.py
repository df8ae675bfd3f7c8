"""The oracle of tests/test_anti_entropy_scale.py: ``replay`` as it was before
the record store and peer book (agents.fusion.store, agents.fusion.peers),
whose outgoing bundles evaluate every record for every peer. Only its
``header_size`` call changed (it takes a Digest now).

``replay``: the convergent scheme (DESIGN.md section 4).

Theory of operation.

* **Records and the fold.** Every observation is a small
  :class:`ObsRecord` (origin, seq, step, pose, gimbal, detections). A UAV's
  store is a grow-only set of records, merged by union (deduplicated on
  ``(origin, seq)``). The belief at step k is a pure function of the store,
  :func:`fold`: from :meth:`Belief.initial`, for s = 0..k, ``advance(s)``
  then ``apply`` every record of step s in (origin, seq) order. Records of
  steps > k are held, not folded yet. So two UAVs holding the same records
  hold bit-identical maps and tracks, whatever the order, delays and
  duplicates on the way.
* **Checkpoints and rollback.** The fold keeps copies of the belief at the
  END of some steps (all records of the step applied):

  - a ring: every one of the newest ``DENSE_STEPS`` steps (fewer for maps
    over ``DENSE_BYTES / DENSE_STEPS`` bytes), and the steps that are
    multiples of ``checkpoint_every``, the newest ``checkpoints`` of them;
  - one "settled" copy, at the step S = min(k - 1, newest step held of every
    live peer), where a peer is live while its newest record held is at most
    ``checkpoint_every`` steps old. A peer's next record is normally its
    record of S + 1, so the rollback it causes is to S: a record one step
    late costs two steps of replay (its step and the current one), a record
    d steps late d + 1 steps, instead of up to d + ``checkpoint_every``;
  - one "base" (see compaction).

  A record of the last step folded that sorts after every record folded
  there (the usual case for a peer's record of the step before, one time in
  two with two UAVs) is simply applied: the fold would apply it last. So is
  one that sorts earlier, when neither it nor any record after it but the
  last carries a detection: then its only effect, and theirs, is the Bayes
  no-detection update, the same per-cell function for every record, so the
  order changes no bit; the last record's track imprints, which overwrite
  their cells, are written again after it (:meth:`Belief.apply_before_last`). Any
  other record whose step is at or before the last step folded (a late
  record) marks the fold dirty from its step. The next :meth:`Replay.observe` (or
  :meth:`Replay.fold_to`) drops every checkpoint at or after the earliest
  dirty step, restores the newest one strictly before it (or starts from
  scratch if there is none), and replays forward step by step exactly as
  :func:`fold` does, re-taking checkpoints on the way. The restored copy is
  bit-equal to what the fold from scratch held at that step, and the replay
  does the same operations in the same order, so the result is bit-identical
  to ``fold(model, held, k)``.
* **Anti-entropy (Scuttlebutt style).** The digest is, per origin, the
  highest seq n such that all of 0..n are held (-1 if seq 0 is missing).
  Every bundle carries the sender's digest. Of each peer, a receiver keeps
  the max of the digests heard (holding only grows), the step of the newest
  bundle heard, and the records above its watermark that it sent (it holds
  what it sends). :meth:`Replay.outgoing` sends the UAV's own record of the
  step first (always, even if it alone exceeds the budget), then the
  records that some peer p (not their origin: a UAV holds its own records)
  lacks by its digest, relaying third parties', as long as the bundle's
  estimated size (:func:`bundle_size`, header and digest included) stays
  within ``budget_bytes``; a record that does not fit is skipped for
  smaller ones. The bundle lists them oldest first by (step, origin, seq).
  Rate limits and priorities (CHOICES), by what p needs:

  1. the record just above p's watermark: p surely lacks it. Sent if p's
     newest bundle heard was sent ``head_resend_after``
     (``resend_after // 2``) steps or more after the record's last
     broadcast, so its digest had time to show the record arrived;
  2. a record above a gap: p may hold it (the digest cannot say). Sent if
     p's newest bundle heard was sent ``resend_after`` steps or more after
     the record's last broadcast, and that broadcast is ``resend_after * 2
     ** min(tries - 1, MAX_DOUBLINGS)`` steps old or more, ``tries`` being
     how often this UAV sent it (backoff: once p's watermark reaches it, it
     is need 1 again);
  3. p was never heard from: it is assumed to hold nothing, and owed every
     record, with the same backoff.

  A peer not heard from for ``gone_after`` (8 x ``resend_after``) steps
  (since this UAV's first bundle, if never) is left out until it is heard
  again: by then the rules above owe a silent peer nothing new anyway, and
  a dead peer, which blocks compaction, would otherwise cost a scan of the
  growing store every step.

  The last broadcast of a record is this UAV's last sending of it, or a
  relay of it overheard from another peer; failing both, its origin's own
  broadcast at the record's step, after which a peer's digest lacking it
  relays it from ``relay_grace`` steps on. Candidates are taken by need,
  then own records before relays (the origin is the surest holder, and two
  relayers would otherwise both send the same oldest records), then oldest
  first. On the test's channel (loss 0.3, delay 1-21 steps, duplication
  0.1, uav-3 cut off for 70 steps, 600 bytes) plain oldest-first with a
  fixed 10-step resend interval converged 97-125 steps after the last
  record (8 seeds, mean 114), these rules in 71-103 (mean 83).
* **Compaction.** Let b = min over every origin o (the swarm's ids and every
  origin held) of min over every UAV u (this one, from its store, and each
  peer, from its digests; a UAV never heard from blocks compaction) of the
  step of the record at u's watermark for o. Assuming that each origin
  numbers its records in step order (the brain's own records have
  seq == step), every record of a step <= b is held by everyone, so a new
  record of such a step can only be a duplicate. The newest checkpoint at a
  step <= b becomes the base; every record and checkpoint older than it is
  dropped (records of the base's step too: they are folded in it). The
  digest still covers the dropped records, so duplicates of them are still
  recognised. Memory is then bounded by the ring and by the records newer
  than b (about ``checkpoint_every`` steps of records plus the radio's lag).
  A non-duplicate record at or before the base (it can only come from an
  origin outside the swarm's ids, or one numbering out of step order)
  cannot be folded and is dropped, counted in ``stats["stale"]``.
  Compaction is tried at the steps that are multiples of
  ``checkpoint_every`` (a pass scans the store).

``observe(k)`` returns the ids of the confirmed tracks that the fold deleted
on its advance over the steps new to the belief (k - 1 to k when observe is
called every step). The fold is replayed step by step, so this holds after
a rebuild too; a track lost at an earlier step of a rebuilt fold (or held
only by the superseded fold) is not reported.

``belief`` may be a new object after each ``observe`` (a rollback restores a
copy): read it from the strategy, do not keep it.

Pure: no I/O, no clock, no random state; every iteration whose order could
reach a result goes over sorted keys.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterable, Sequence

from agents.belief import (
    Belief,
    BeliefModel,
    ImprintKey,
    advance_map,
    advance_tracks,
    map_record,
    track_record,
)
from agents.fusion.base import SharedView
from agents.fusion.checkpoints import Checkpoints
from agents.fusion.sizes import RECORD_BYTES, header_size, record_size
from swarm.config.vocab import UavMode
from swarm.core.tracker import Track, TrackerState
from swarm.protocol.records import Digest, ObsRecord, Pose, RadioBundle

# checkpoints at every one of the newest DENSE_STEPS steps (fewer if the map is
# large: at most DENSE_BYTES of them), so that a record d steps late replays
# d + 1 steps, not up to d + checkpoint_every
DENSE_STEPS = 64
DENSE_BYTES = 8 << 20
MAX_DOUBLINGS = 2  # of the resend interval of a record a peer may hold above a gap

Key = tuple[str, int]  # (origin, seq)
ImprintKey_s = tuple[ImprintKey, ...]  # a record's imprints


def _order(rec: ObsRecord) -> Key:
    return (rec.origin, rec.seq)


def fold(model: BeliefModel, records: Iterable[ObsRecord], step: int) -> Belief:
    """The canonical fold from scratch: the belief at ``step`` of ``records``
    (deduplicated on (origin, seq), the first copy kept); records of later
    steps are ignored. Given every record, this is the oracle."""
    by_step: dict[int, dict[Key, ObsRecord]] = {}
    for rec in records:
        if rec.step <= step:
            by_step.setdefault(rec.step, {}).setdefault(_order(rec), rec)
    belief = Belief.initial(model)
    for s in range(step + 1):
        belief.advance(model, s)
        for key in sorted(by_step.get(s, {})):
            belief.apply(model, by_step[s][key])
    return belief


class Replay:
    """The ``replay`` strategy for one UAV (see the module's docstring)."""

    name = "replay"

    def __init__(
        self,
        model: BeliefModel,
        uav_id: str,
        uav_ids: Sequence[str],
        budget_bytes: int = 600,
        checkpoint_every: int = 10,
        checkpoints: int = 32,
        *,
        resend_after: int = 10,
        relay_grace: int = 2,
        dense_steps: int | None = None,
    ) -> None:
        if checkpoint_every < 1 or checkpoints < 1 or resend_after < 1 or relay_grace < 0:
            raise ValueError("checkpoint_every, checkpoints and resend_after must be >= 1, relay_grace >= 0")
        self.model, self.id = model, uav_id
        self.uav_ids = tuple(sorted(set(uav_ids) | {uav_id}))
        self.budget_bytes = budget_bytes
        self.checkpoint_every = checkpoint_every
        if dense_steps is None:  # as many as fit in DENSE_BYTES, at most DENSE_STEPS
            dense_steps = min(DENSE_STEPS, DENSE_BYTES // max(1, Belief.initial(model).q.nbytes))
        self.resend_after, self.relay_grace = resend_after, relay_grace
        self.head_resend_after = max(1, resend_after // 2)
        self.gone_after = resend_after << (MAX_DOUBLINGS + 1)
        self.live_window = checkpoint_every
        self.belief = Belief.initial(model)
        self._done = -1  # the last step whose records are all folded into belief
        self._dirty: int | None = None  # earliest step of a record added at or before _done
        # the store
        self._records: dict[Key, ObsRecord] = {}
        self._by_step: dict[int, list[ObsRecord]] = {}  # each list sorted by (origin, seq)
        self._keys: list[tuple[int, str, int]] = []  # (step, origin, seq) of every record stored, sorted
        self._seqs: dict[str, list[int]] = {}  # origin -> seqs stored, sorted
        self._sent_at: dict[Key, int] = {}  # step of the last broadcast sent or overheard (relays)
        self._tries: dict[Key, int] = {}  # how many times this UAV sent it
        self._wm: dict[str, int] = {}  # origin -> highest contiguous seq held
        self._above: dict[str, set[int]] = {}  # origin -> seqs held above wm + 1
        self._newest: dict[str, int] = {}  # origin -> newest step held
        # what the peers hold: peer -> origin -> watermark (max over the digests heard)
        self._peer_wm: dict[str, dict[str, int]] = {}
        self._peer_step: dict[str, int] = {}  # peer -> step of its newest bundle heard
        self._peer_has: dict[str, set[Key]] = {}  # peer -> records above its watermark it sent
        self._poses: dict[str, tuple[int, Pose]] = {}
        self._own: ObsRecord | None = None
        self._start: int | None = None  # the step of this UAV's first bundle
        # checkpoints: copies of the belief at the end of a step, never mutated
        self._kept = Checkpoints(checkpoint_every, checkpoints, dense_steps)
        self._view: tuple[int, list[Track]] = (-1, [])  # the confirmed tracks at the end of step k - 1
        self.stats = {"appended": 0, "rollbacks": 0, "replayed_steps": 0, "duplicates": 0, "stale": 0, "compactions": 0}

    @property
    def dense_steps(self) -> int:
        """Steps of the newest checkpoints kept every step (see the module)."""
        return self._kept.dense_steps

    # -- the Fusion contract ----------------------------------------------
    def ingest(self, bundle: RadioBundle) -> None:
        if bundle.sender == self.id:
            return
        self._note_pose(bundle.sender, bundle.step, bundle.pose)
        if bundle.step > self._peer_step.get(bundle.sender, -1):
            self._peer_step[bundle.sender] = bundle.step
        known = self._peer_wm.setdefault(bundle.sender, {})
        for origin, n in bundle.digest:
            if n > known.get(origin, -1):
                known[origin] = n
        has = self._peer_has.setdefault(bundle.sender, set())
        if has:
            has -= {k for k in has if k[1] <= known.get(k[0], -1)}
        for rec in bundle.records:
            self._add(rec)
            key = _order(rec)
            if rec.seq > known.get(rec.origin, -1):
                has.add(key)  # the sender holds what it sends
            if rec.origin != bundle.sender and key in self._records:  # an overheard relay
                self._sent_at[key] = max(self._sent_at.get(key, -1), bundle.step)

    def observe(self, step: int, own: ObsRecord) -> list[str]:
        if own.origin != self.id or own.step != step:
            raise ValueError(f"own record ({own.origin!r}, step {own.step}) is not {self.id!r}'s of step {step}")
        if step < self._done:
            raise ValueError(f"the belief is at step {self._done}: cannot observe step {step}")
        self._add(own)
        self._own = own
        return self.fold_to(step)

    def outgoing(self, step: int, pose: Pose, mode: UavMode) -> RadioBundle:
        digest = self.digest()
        own = self._own if self._own is not None and self._own.step == step else None
        size = header_size(self.id, mode, Digest.of(digest), pose=own is None)
        records: list[ObsRecord] = []
        if own is not None:
            records.append(own)
            size += record_size(own)
            self._sent_at[_order(own)] = step
            self._tries[_order(own)] = self._tries.get(_order(own), 0) + 1
        if self._start is None:
            self._start = step
        peers = [p for p in sorted((set(self.uav_ids) | set(self._peer_wm)) - {self.id}) if not self._gone(p, step)]
        candidates: list[tuple[int, tuple[int, str, int], ObsRecord]] = []
        for origin in sorted(self._seqs):
            others = [p for p in peers if p != origin]
            if not others:
                continue
            seqs = self._seqs[origin]
            lo = min(self._peer_wm.get(p, {}).get(origin, -1) for p in others)
            for seq in seqs[bisect.bisect_right(seqs, lo):]:  # every peer holds those below
                rec = self._records[(origin, seq)]
                if rec is own:
                    continue
                last = self._sent_at.get((origin, seq))
                kinds = [n for n in (self._need(p, rec, last, step) for p in others) if n]
                if kinds:  # by need, own records before relays (the origin is their surest holder), oldest first
                    candidates.append((2 * min(kinds) + (origin != self.id), (rec.step, origin, seq), rec))
        picked: list[ObsRecord] = []
        for _need_rank, _age, rec in sorted(candidates, key=lambda c: (c[0], c[1])):
            if self.budget_bytes - size < RECORD_BYTES + 2:
                break
            n = record_size(rec)
            if size + n <= self.budget_bytes:
                picked.append(rec)
                size += n
        for rec in picked:
            key = _order(rec)
            self._sent_at[key] = step
            self._tries[key] = self._tries.get(key, 0) + 1
        records += sorted(picked, key=lambda r: (r.step, r.origin, r.seq))
        return RadioBundle(self.id, step, pose, mode, tuple(records), digest)

    def poses(self) -> dict[str, tuple[int, Pose]]:
        return dict(sorted(self._poses.items()))

    def _need(self, peer: str, rec: ObsRecord, last: int | None, step: int) -> int:
        """Whether to send ``rec`` (last broadcast at ``last``) for ``peer``:
        0 no (it holds it, or may still be receiving it); 1 it surely lacks
        it (the record just above its watermark); 2 it may lack it (above a
        gap); 3 it was never heard from (so it is owed everything)."""
        key = _order(rec)
        wm = self._peer_wm.get(peer, {}).get(rec.origin, -1)
        if peer == rec.origin or rec.seq <= wm or key in self._peer_has.get(peer, ()):
            return 0
        heard = self._peer_step.get(peer)
        if heard is None:
            return 3 if last is None or step - last >= self._backoff(key) else 0
        kind = 1 if rec.seq == wm + 1 else 2
        if last is None:  # only its origin broadcast it (at its step)
            return kind if heard >= rec.step + self.relay_grace else 0
        if kind == 1:
            return kind if heard >= last + self.head_resend_after else 0
        return kind if heard >= last + self.resend_after and step - last >= self._backoff(key) else 0

    def _gone(self, peer: str, step: int) -> bool:
        """Not heard from for ``gone_after`` steps (since this UAV's first
        bundle if never): left out of the bundles until heard again. By then
        the timing rules owe it nothing new anyway; this keeps a dead peer
        (which also blocks compaction) from costing a scan of the store."""
        heard = self._peer_step.get(peer, self._start if self._start is not None else step)
        return step - heard > self.gone_after

    def _backoff(self, key: Key) -> int:
        """Steps between sendings of a record no peer surely lacks:
        ``resend_after``, doubling with each sending, up to
        ``2 ** MAX_DOUBLINGS`` times that."""
        return self.resend_after << min(self._tries.get(key, 1) - 1, MAX_DOUBLINGS)

    # -- beyond the contract ----------------------------------------------
    def fold_to(self, step: int) -> list[str]:
        """Make ``belief`` the fold of every held record of a step <= ``step``
        (:meth:`observe` without a new own record). Returns the ids of the
        confirmed tracks the fold lost on the steps new to the belief."""
        if step < self._done:
            raise ValueError(f"the belief is at step {self._done}: cannot fold to {step}")
        lost = self._fold(step, self._settle_target(step))
        if step % self.checkpoint_every == 0:  # often enough for memory; each pass scans the store
            self._compact()
        return lost

    def prepare(self, step: int) -> None:
        """Ahead of ``observe(step)``, once the bundles delivered at ``step``
        are ingested: fold in now the records they brought of steps already
        folded (the rollback that observe would start with), with the
        settled copy observe would choose. The same operations in the same
        order, so observe then gives the same bits, and the same stats; the
        runtime's agents call this while the world settles the step."""
        if step == self._done + 1 and self._dirty is not None and self._dirty <= self._done:
            self._fold(self._done, self._settle_target(step))

    def _fold(self, step: int, settle: int | None) -> list[str]:
        """:meth:`fold_to` without compaction, keeping the settled copy at the
        end of step ``settle`` if it replays it."""
        belief, start, new_from = self.belief, self._done, self._done + 1
        lost: list[str] = []
        if self._dirty is not None and self._dirty <= self._done:
            belief, start = self._kept.restore(self._dirty, lambda: Belief.initial(self.model))
            self.stats["rollbacks"] += 1
        self._dirty = None
        model, tracks = self.model, belief.tracks
        plan: list[tuple[int, list[ImprintKey_s], TrackerState | None]] = []
        for s in range(start + 1, step + 1):  # the tracker halves first (see agents.belief) ...
            if s == step:
                self._view = (s - 1, [t.copy() for t in model.tracker.confirmed(tracks)])
            gone = advance_tracks(model, tracks, s)
            if s >= new_from:
                lost += gone
            keys = [track_record(model, tracks, s, rec) for rec in self._by_step.get(s, ())]
            plan.append((s, keys, tracks.copy() if self._kept.keeps(s, settle, step) else None))
        at, last = belief.step, belief.imprints
        for s, keys, kept in plan:  # ... then the map halves, each pass's working set hot in cache
            while at < s:  # as Belief.advance (the initial belief is at step 0, not -1)
                advance_map(model, belief.q)
                at += 1
            for rec, ks in zip(self._by_step.get(s, ()), keys):
                map_record(model, belief.q, rec, ks)
            last = keys[-1] if keys else ()
            self._kept.put(s, None if kept is None else Belief(s, belief.q.copy(), kept, last), settle)
        if plan:
            belief.step, belief.imprints = step, last
        self.stats["replayed_steps"] += max(0, min(self._done, step) - start)
        self.belief, self._done = belief, max(start, step)
        return lost

    def shared_view(self, step: int, timeout_steps: int) -> SharedView | None:
        """What target groups are assigned to UAVs from, at ``step``: the
        confirmed tracks of the fold at step - 1, and the UAVs with a record
        held of a step in [step - 1 - timeout_steps, step - 1], each at the
        pose of its newest such record, sorted by id. A pure function of the
        records held of steps < ``step``: UAVs holding the same ones compute
        the same assignment (with one-step links, every UAV holds them all)."""
        at, tracks = self._view
        if at != step - 1:
            return [], []
        uavs = []
        for origin in sorted(self._seqs):
            rec = self._newest_before(origin, step)
            if rec is not None and rec.step >= step - 1 - timeout_steps:
                uavs.append((origin, rec.pose))
        return tracks, uavs

    def _newest_before(self, origin: str, step: int) -> ObsRecord | None:
        for seq in reversed(self._seqs[origin]):  # seqs in step order (see compaction)
            rec = self._records[(origin, seq)]
            if rec.step < step:
                return rec
        return None

    def digest(self) -> tuple[tuple[str, int], ...]:
        """Sorted (origin, highest contiguous seq held) of every origin held."""
        return tuple(sorted(self._wm.items()))

    def holdings(self) -> frozenset[Key]:
        """(origin, seq) of every record held, those compacted away included."""
        held = {(o, s) for o, n in self._wm.items() for s in range(n + 1)}
        held |= {(o, s) for o, seqs in self._above.items() for s in seqs}
        return frozenset(held)

    def store_size(self) -> tuple[int, int]:
        """(records stored, belief copies kept): what compaction bounds."""
        return len(self._records), self._kept.copies()

    # -- the store ----------------------------------------------------------
    def _add(self, rec: ObsRecord) -> None:
        key = _order(rec)
        wm = self._wm.get(rec.origin, -1)
        above = self._above.setdefault(rec.origin, set())
        if rec.seq <= wm or rec.seq in above:
            self.stats["duplicates"] += 1
            return
        self._note_pose(rec.origin, rec.step, rec.pose)
        if self._kept.base is not None and rec.step <= self._kept.base[0]:
            self.stats["stale"] += 1  # cannot be folded any more (see compaction)
            return
        if rec.seq == wm + 1:
            wm += 1
            while wm + 1 in above:
                above.remove(wm + 1)
                wm += 1
        else:
            above.add(rec.seq)
        self._wm[rec.origin] = wm
        self._newest[rec.origin] = max(self._newest.get(rec.origin, rec.step), rec.step)
        self._records[key] = rec
        bisect.insort(self._by_step.setdefault(rec.step, []), rec, key=_order)
        bisect.insort(self._keys, (rec.step, rec.origin, rec.seq))
        bisect.insort(self._seqs.setdefault(rec.origin, []), rec.seq)
        if rec.step == self._done and self._dirty is None and self._commutes(rec):
            self._append(rec)
        elif rec.step <= self._done and (self._dirty is None or rec.step < self._dirty):
            self._dirty = rec.step

    def _commutes(self, rec: ObsRecord) -> bool:
        """Whether ``rec``, of the last step folded, can be applied now, after
        the records of its step that sort after it, with the fold's bits: it
        sorts last, or neither it nor any of those but the last carries a
        detection (:meth:`Belief.apply_before_last`)."""
        same = self._by_step[rec.step]
        if same[-1] is rec:
            return True
        if len(rec.detections):
            return False
        at = next(i for i, r in enumerate(same) if r is rec)
        return all(len(r.detections) == 0 for r in same[at + 1 : -1])

    def _append(self, rec: ObsRecord) -> None:
        """A record of the last step folded that the fold may apply now
        (:meth:`_commutes`): applied without a rollback; a checkpoint of that
        step is re-taken."""
        if self._by_step[rec.step][-1] is rec:
            self.belief.apply(self.model, rec)
        else:
            self.belief.apply_before_last(self.model, rec)
        self.stats["appended"] += 1
        self._kept.retake(self._done, self.belief)

    def _note_pose(self, uav: str, step: int, pose: Pose) -> None:
        if step >= self._poses.get(uav, (-1, pose))[0]:
            self._poses[uav] = (step, pose)

    # -- checkpoints --------------------------------------------------------
    def _settle_target(self, step: int) -> int | None:
        """The step at whose end to keep the settled copy (None: keep the old one)."""
        live = [n for o, n in self._newest.items() if o != self.id and n >= step - self.live_window]
        return min([step - 1] + live) if live else None

    # -- compaction ----------------------------------------------------------
    def _compact(self) -> None:
        b = self._held_by_everyone()
        s0 = None if b is None else self._kept.rebase(b)
        if s0 is None:
            return
        cut = bisect.bisect_right(self._keys, (s0, "\U0010ffff", 1 << 62))
        for step, origin, seq in self._keys[:cut]:
            key = (origin, seq)
            del self._records[key]
            self._sent_at.pop(key, None)
            self._tries.pop(key, None)
            self._by_step.pop(step, None)
        del self._keys[:cut]
        for origin, seqs in self._seqs.items():
            seqs[:] = [q for q in seqs if (origin, q) in self._records]
        for has in self._peer_has.values():
            has.intersection_update(self._records.keys())
        self.stats["compactions"] += 1

    def _held_by_everyone(self) -> int | None:
        """b: every record of a step <= b is held by every UAV (None: unknown)."""
        peers = sorted(set(self.uav_ids) - {self.id})
        if any(p not in self._peer_wm for p in peers):
            return None  # a UAV never heard from blocks compaction
        b: int | None = None
        for origin in sorted(set(self._wm) | set(self.uav_ids)):
            n = min([self._wm.get(origin, -1)] + [self._peer_wm[p].get(origin, -1) for p in peers])
            rec = self._records.get((origin, n))
            if n < 0 or rec is None:
                return None  # nothing of this origin held by everyone, or at most the base
            b = rec.step if b is None else min(b, rec.step)
        return b
