"""``replay``: the convergent scheme (DESIGN.md section 4).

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
The record store is :mod:`agents.fusion.store`, the peer knowledge and the
resend schedule :mod:`agents.fusion.peers` (which evaluates the rules
below without a pass over records x peers), the checkpoints
:mod:`agents.fusion.checkpoints`; this module is the fold and the contract.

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

* **Restart.** A brain whose first step is not step 0 was restarted (the
  schedule's ``restart``, or an agent started again by hand): its store is
  empty. (So is, for the records of the steps it sat out, one that was
  frozen for longer than ``forget_after`` steps: its peers left it out of
  their compaction meanwhile; it is treated the same.) CHOICE: it does not
  ask for the history before it (its peers have compacted most of it away,
  and the chapter's refill forgets a seen cell in seconds): the digests of
  the bundles it hears in its first ``resend_after`` steps raise its floor
  (:meth:`RecordStore.adopt`: every record they count is held, as if
  compacted), so its digest does not block anyone's compaction, and it
  folds every record it holds above it. Its own records go on without a
  gap (the world gives a (re)started UAV the number of its first record,
  ``WorldSide.seq_of``). Its map is the fold of what it holds; the records
  before its floor fade out of the oracle's map as the refill forgets them
  (100 steps in ``tests/test_faults.py``), but what the tracker made of
  them may differ for longer, so a restarted UAV's map is close to the
  oracle's, not always equal to it bit for bit.
* **Lost records.** What every receiver lost of a UAV that died right after
  sending it (its restart does not hold it either) is given up after
  ``forget_after`` steps (:meth:`Replay._give_up_lost`).
  A UAV that died and is not back blocks nobody's compaction once it has
  been silent for ``forget_after`` steps (:meth:`PeerBook.held_by_everyone`).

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

from collections.abc import Iterable, Sequence

import numpy as np

from agents.belief import (
    Belief,
    BeliefModel,
    ImprintKey,
    advance_map,
    advance_tracks,
    imprint_keys,
    map_record,
    track_record,
)
from agents.fusion.base import SharedView
from agents.fusion.checkpoints import Checkpoints
from agents.fusion.peers import PeerBook
from agents.fusion.sizes import RECORD_BYTES, header_size, record_size
from agents.fusion.store import Key, RecordStore, order
from swarm.config.vocab import UavMode
from swarm.core.tracker import Track, TrackerState
from swarm.protocol.records import Digest, ObsRecord, Pose, RadioBundle

# checkpoints at every one of the newest DENSE_STEPS steps (fewer if the map is
# large: at most DENSE_BYTES of them), so that a record d steps late replays
# d + 1 steps, not up to d + checkpoint_every
DENSE_STEPS = 64
DENSE_BYTES = 8 << 20
ImprintKey_s = tuple[ImprintKey, ...]  # a record's imprints


def fold(model: BeliefModel, records: Iterable[ObsRecord], step: int) -> Belief:
    """The canonical fold from scratch: the belief at ``step`` of ``records``
    (deduplicated on (origin, seq), the first copy kept); records of later
    steps are ignored. Given every record, this is the oracle."""
    by_step: dict[int, dict[Key, ObsRecord]] = {}
    for rec in records:
        if rec.step <= step:
            by_step.setdefault(rec.step, {}).setdefault(order(rec), rec)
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
        self.book = PeerBook(uav_id, uav_ids, resend_after, relay_grace)
        self.uav_ids = self.book.uav_ids
        self.store = RecordStore()
        self.budget_bytes = budget_bytes
        self.checkpoint_every = checkpoint_every
        if dense_steps is None:  # as many as fit in DENSE_BYTES, at most DENSE_STEPS
            dense_steps = min(DENSE_STEPS, DENSE_BYTES // max(1, Belief.initial(model).q.nbytes))
        self.live_window = checkpoint_every
        self.belief = Belief.initial(model)
        self._done = -1  # the last step whose records are all folded into belief
        self._dirty: int | None = None  # earliest step of a record added at or before _done
        self._poses: dict[str, tuple[int, Pose]] = {}
        self._own: ObsRecord | None = None
        # checkpoints: copies of the belief at the end of a step, never mutated
        self._kept = Checkpoints(checkpoint_every, checkpoints, dense_steps)
        self._view: tuple[int, list[Track]] = (-1, [])  # the confirmed tracks at the end of step k - 1
        self._floor_until = -1  # restarted: the bundles heard until this step raise the floor (ingest)
        self.stats = {"appended": 0, "rollbacks": 0, "replayed_steps": 0, "duplicates": 0, "stale": 0, "compactions": 0,
                      "lost": 0}
        self._stuck: dict[str, tuple[int, int]] = {}  # origin -> (watermark, since step): the tail of a dead life?

    @property
    def dense_steps(self) -> int:
        """Steps of the newest checkpoints kept every step (see the module)."""
        return self._kept.dense_steps

    # -- the Fusion contract ----------------------------------------------
    def ingest(self, bundle: RadioBundle) -> None:
        self.ingest_all([bundle])

    def ingest_all(self, bundles: Sequence[RadioBundle]) -> None:
        """:meth:`ingest` of each bundle in turn, with the same result; the
        digests merged at once when the senders are distinct (a step's inbox):
        a sender's digest is read only by its own records' bookkeeping."""
        mine = [b for b in bundles if b.sender != self.id]
        if self._floor_until >= self._done or len({b.sender for b in mine}) < len(mine):
            for bundle in mine:
                if self._floor_until >= self._done:  # a restarted UAV's floor: what its peers hold (the module's docstring)
                    self.store.adopt(bundle.digest)
                self.book.hear(bundle.sender, bundle.step, bundle.digest)
                self._take(bundle)
            return
        self.book.hear_all([(b.sender, b.step, b.digest) for b in mine])
        i = 0
        while i < len(mine):
            i += self._take_fresh(mine[i:] if i else mine)
            if i < len(mine):
                self._take(mine[i])
                i += 1

    def _take_fresh(self, bundles: Sequence[RadioBundle]) -> int:
        """:meth:`_take` of the leading bundles that carry only their
        sender's next record, of the step last folded, without detections
        (a step's usual inbox), at once; how many. The same state: each is
        appended (:meth:`_append`), those sorting before the step's last
        record first (their Bayes updates, then the last's imprints once:
        an imprint overwrites its cells, so writing it after each is writing
        it after all), then those sorting after it (which clear the
        imprints to re-write, as :meth:`Belief.apply` of the first does)."""
        done, store, base = self._done, self.store, self._kept.base
        if self._dirty is not None or (base is not None and done <= base[0]):
            return 0
        same = store.by_step.get(done)
        top = order(same[-1]) if same else None
        want = 1 if same and len(same[-1].detections) else 0  # records with detections after a before-last one
        before, after = store.fresh_split(bundles, done, top, want)
        if not before and not after:
            return 0
        taken = bundles[: len(before) + len(after)]
        for bundle in taken:  # its pose, then its record's, as _take notes them (the first only counts if sent later)
            if bundle.step > done:
                self._note_pose(bundle.sender, bundle.step, bundle.pose)
            self._note_pose(bundle.sender, done, bundle.records[0].pose)
        store.put_fresh(before, after)
        model, belief = self.model, self.belief
        for rec in before:
            map_record(model, belief.q, rec, ())
        if before and belief.imprints:
            imprint_keys(model, belief.q, belief.imprints)
        for rec in after:
            map_record(model, belief.q, rec, ())
        if after:
            belief.imprints = ()
        self.stats["appended"] += len(taken)
        self._kept.retake_later(done)
        W, ix = self.book.W, self.book.ix
        for bundle in taken:  # (a sender's digest covers its own record: normally nothing to note)
            rec = bundle.records[0]
            if rec.seq > W.item(ix[rec.origin], ix[rec.origin]):
                self.book.sent_by(bundle.sender, rec, True, bundle.step)
        return len(taken)

    def _take(self, bundle: RadioBundle) -> None:
        """A heard bundle's pose and records, its digest already heard. (Once
        per record heard and peer, 4032 times a step at 64 UAVs: the duplicate
        test is :meth:`RecordStore.holds` inlined, and a sender's own record
        that its digest covers, the usual one, has nothing for the peer book
        to note, as :meth:`PeerBook.sent_by` would find.)"""
        sender, sent = bundle.sender, bundle.step
        self._note_pose(sender, sent, bundle.pose)
        store, book = self.store, self.book
        held, wm, above, sent_by, ix = store.records, store.wm, store.above, book.sent_by, book.ix
        row = ix[sender]  # (the digest heard indexed it)
        for rec in bundle.records:
            origin, seq = rec.origin, rec.seq
            if seq <= wm.get(origin, -1) or seq in above.get(origin, ()):
                self.stats["duplicates"] += 1
            else:
                self._add_new(rec)
            if origin == sender and seq <= book.W.item(row, ix[origin]):  # (ix: _add_new indexed a new origin)
                continue
            sent_by(sender, rec, (origin, seq) in held, sent)

    def observe(self, step: int, own: ObsRecord) -> list[str]:
        if own.origin != self.id or own.step != step:
            raise ValueError(f"own record ({own.origin!r}, step {own.step}) is not {self.id!r}'s of step {step}")
        if step < self._done:
            raise ValueError(f"the belief is at step {self._done}: cannot observe step {step}")
        if (self._done < 0 and step > 0) or step - self._done > self.book.forget_after:  # a restart, a long freeze
            self._floor_until = step + self.book.resend_after  # every peer heard from by then, a few times
            if own.seq > 0:  # its own records before: lost with its store (peers never send a UAV its own)
                self.store.adopt(Digest((self.id,), np.array([own.seq - 1], dtype=np.int64)))
        self._add(own)
        self._own = own
        return self.fold_to(step)

    def outgoing(self, step: int, pose: Pose, mode: UavMode) -> RadioBundle:
        digest = self.digest()
        own = self._own if self._own is not None and self._own.step == step else None
        size = header_size(self.id, mode, digest, pose=own is None)
        records: list[ObsRecord] = []
        if own is not None:
            records.append(own)
            size += record_size(own)
            self.book.note_sent(order(own), step)
        if self.budget_bytes - size < RECORD_BYTES + 2:  # no room for any other record: nothing to choose
            if self.book.start is None:
                self.book.start = step
            return RadioBundle(self.id, step, pose, mode, tuple(records), digest)
        picked: list[ObsRecord] = []
        for _rank, _age, rec in sorted(self.book.candidates(step, self.store, own), key=lambda c: (c[0], c[1])):
            if self.budget_bytes - size < RECORD_BYTES + 2:
                break
            n = record_size(rec)
            if size + n <= self.budget_bytes:
                picked.append(rec)
                size += n
        for rec in picked:
            self.book.note_sent(order(rec), step)
        records += sorted(picked, key=lambda r: (r.step, r.origin, r.seq))
        return RadioBundle(self.id, step, pose, mode, tuple(records), digest)

    def poses(self) -> dict[str, tuple[int, Pose]]:
        return dict(self._poses)  # (kept in id order: _note_pose)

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
        self._kept.settle_pending(self.belief)
        belief, start, new_from = self.belief, self._done, self._done + 1
        lost: list[str] = []
        if self._dirty is not None and self._dirty <= self._done:
            belief, start = self._kept.restore(self._dirty, lambda: Belief.initial(self.model))
            self.stats["rollbacks"] += 1
        self._dirty = None
        model, tracks, by_step = self.model, belief.tracks, self.store.by_step
        plan: list[tuple[int, list[ImprintKey_s], TrackerState | None]] = []
        for s in range(start + 1, step + 1):  # the tracker halves first (see agents.belief) ...
            if s == step:
                self._view = (s - 1, [t.copy() for t in model.tracker.confirmed(tracks)])
            gone = advance_tracks(model, tracks, s)
            if s >= new_from:
                lost += gone
            keys = [track_record(model, tracks, s, rec) for rec in by_step.get(s, ())]
            plan.append((s, keys, tracks.copy() if self._kept.keeps(s, settle, step) else None))
        at, last = belief.step, belief.imprints
        for s, keys, kept in plan:  # ... then the map halves, each pass's working set hot in cache
            while at < s:  # as Belief.advance (the initial belief is at step 0, not -1)
                advance_map(model, belief.q)
                at += 1
            for rec, ks in zip(by_step.get(s, ()), keys):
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
        the same assignment (with one-step links, every UAV holds them all).
        With no confirmed track, no UAV either: nothing is assigned (a swarm's
        usual search step, spared a pass over every origin)."""
        at, tracks = self._view
        if at != step - 1 or not tracks:
            return [], []
        uavs = []
        for origin in sorted(self.store.seqs):
            rec = self.store.newest_before(origin, step)
            if rec is not None and rec.step >= step - 1 - timeout_steps:
                uavs.append((origin, rec.pose))
        return tracks, uavs

    def hold(self, rec: ObsRecord) -> None:
        """Take a record without observing: a fold of others' records (the
        realtime world's oracle of what the agents made)."""
        self._add(rec)

    def got(self) -> dict[str, list[tuple[int, int]]]:
        """The records really received or made, as seq ranges [lo, hi] per
        origin: those held, less those a floor counts as held (compacted
        ones included: they were received)."""
        return self.store.got()

    def digest(self) -> Digest:
        """Sorted (origin, highest contiguous seq held) of every origin held."""
        return self.store.digest()

    def holdings(self) -> frozenset[Key]:
        """(origin, seq) of every record held, those compacted away included."""
        return self.store.holdings()

    def store_size(self) -> tuple[int, int]:
        """(records stored, belief copies kept): what compaction bounds."""
        self._kept.settle_pending(self.belief)
        return len(self.store.records), self._kept.copies()

    # -- adding a record ------------------------------------------------------
    def _add(self, rec: ObsRecord) -> None:
        if self.store.holds(rec):
            self.stats["duplicates"] += 1
            return
        self._add_new(rec)

    def _add_new(self, rec: ObsRecord) -> None:
        """:meth:`_add` of a record :meth:`RecordStore.holds` says is new."""
        store, origin, step = self.store, rec.origin, rec.step
        self._note_pose(origin, step, rec.pose)
        base = self._kept.base
        if base is not None and step <= base[0]:
            self.stats["stale"] += 1  # cannot be folded any more (see compaction)
            return
        store.put(rec)
        if origin not in self.book.ix:
            self.book.index(origin)
        done, dirty = self._done, self._dirty
        if step == done and dirty is None and self._append(rec, store.by_step[step][-1]):
            return
        if step <= done and (dirty is None or step < dirty):
            self._dirty = step

    def _append(self, rec: ObsRecord, last: ObsRecord) -> bool:
        """Apply ``rec``, of the last step folded, now if the fold would give
        the same bits: it sorts ``last`` of its step, or neither it nor any
        record after it but the last carries a detection
        (:meth:`Belief.apply_before_last`). Applied without a rollback; the
        checkpoints of that step are taken again (lazily: once, before the
        belief moves on). Whether it was."""
        if last is rec:
            self.belief.apply(self.model, rec)
        elif not len(rec.detections) and self.store.seeing_after(rec) == (1 if len(last.detections) else 0):
            self.belief.apply_before_last(self.model, rec)  # no detection after it but the last's
        else:
            return False
        self.stats["appended"] += 1
        self._kept.retake_later(self._done)
        return True

    def _note_pose(self, uav: str, step: int, pose: Pose) -> None:
        known = self._poses.get(uav)
        if known is None:  # a UAV new here (rare): the poses kept in id order, not sorted at each look
            self._poses[uav] = (step, pose)
            self._poses = dict(sorted(self._poses.items()))
        elif step >= known[0]:
            self._poses[uav] = (step, pose)

    # -- checkpoints --------------------------------------------------------
    def _settle_target(self, step: int) -> int | None:
        """The step at whose end to keep the settled copy (None: keep the old one)."""
        live = [n for o, n in self.store.newest.items() if o != self.id and n >= step - self.live_window]
        return min([step - 1] + live) if live else None

    # -- compaction ----------------------------------------------------------
    def _give_up_lost(self) -> None:
        """The tail of a dead life: an origin's records missing here above its
        watermark, below the first record held of a later life of it (one
        whose step runs ahead of its number by more than the watermark's: the
        origin sat steps out between, a crash and restart or a freeze), for
        ``forget_after`` steps while the origin is heard: an origin that holds
        them sends them again every few steps while a peer lacks them, and
        the other peers relay them (a record only one peer got, slowly: its
        relays back off), so these were lost with the process that made
        them. They are given up (counted as held, ``stats["lost"]``), or
        their gap would block compaction for good. An origin that never sat
        out numbers its records by step: nothing of it is ever given up."""
        book, now, store = self.book, self._done, self.store
        for origin, n in sorted(store.wm.items()):
            o, below = book.ix.get(origin), store.step_of(origin, n)
            later = self._later_life(origin, n, below - n) if below is not None else None
            heard = o is not None and bool(book.is_heard[o]) and now - int(book.heard[o]) <= book.gone_after
            if origin == self.id or later is None or not heard:
                self._stuck.pop(origin, None)
                continue
            since = self._stuck.get(origin)
            if since is None or since[0] != n:
                self._stuck[origin] = (n, now)
            elif now - since[1] >= book.forget_after:
                self.stats["lost"] += sum(1 for s in range(n + 1, later) if s not in store.above[origin])
                store.adopt(Digest((origin,), np.array([later - 1], dtype=np.int64)))
                del self._stuck[origin]

    def _later_life(self, origin: str, n: int, offset: int) -> int | None:
        """The first seq held above ``n`` whose record's step exceeds its seq by
        more than ``offset`` (the watermark record's step - seq), if any."""
        for s in sorted(self.store.above.get(origin, ())):
            rec = self.store.records.get((origin, s))
            if rec is not None and rec.step - s > offset:
                return s
        return None

    def _compact(self) -> None:
        self._give_up_lost()
        self._kept.settle_pending(self.belief)
        b = self.book.held_by_everyone(self.store, self._done)
        s0 = None if b is None else self._kept.rebase(b)
        if s0 is None:
            return
        self.book.forget(self.store.drop_through(s0), self.store)
        self.stats["compactions"] += 1
