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

  - a ring: steps that are multiples of ``checkpoint_every``, the newest
    ``checkpoints`` of them;
  - one "settled" copy, at the step S = min(k - 1, newest step held of every
    live peer), where a peer is live while its newest record held is at most
    ``checkpoint_every`` steps old. A peer's next record is normally its
    record of S + 1, so the rollback it causes is to S: a record one step
    late costs two steps of replay (its step and the current one), a record
    d steps late d + 1 steps, instead of up to d + ``checkpoint_every``;
  - one "base" (see compaction).

  A record whose step is at or before the last step folded (a late record)
  marks the fold dirty from its step. The next :meth:`Replay.observe` (or
  :meth:`Replay.fold_to`) drops every checkpoint at or after the earliest
  dirty step, restores the newest one strictly before it (or starts from
  scratch if there is none), and replays forward step by step exactly as
  :func:`fold` does, re-taking checkpoints on the way. The restored copy is
  bit-equal to what the fold from scratch held at that step, and the replay
  does the same operations in the same order, so the result is bit-identical
  to ``fold(model, held, k)``.
* **Anti-entropy (Scuttlebutt style).** The digest is, per origin, the
  highest seq n such that all of 0..n are held (-1 if seq 0 is missing).
  Every bundle carries the sender's digest; a receiver keeps, per peer, the
  max of the digests heard (holding only grows). :meth:`Replay.outgoing`
  sends: the UAV's own record of the step first (always, even if it alone
  exceeds the budget), then, oldest first by (step, origin, seq), every
  record some peer lacks by its digest (a peer never heard from holds
  nothing; a peer always holds its own records), relaying third parties',
  while the bundle's estimated size (:func:`bundle_size`) stays within
  ``budget_bytes``; a record that does not fit is skipped for smaller later
  ones. Rate limits: a record is not sent again within ``resend_after``
  steps of its last sending (its receipt shows in the digests after a round
  trip); a third party's record is relayed only from ``relay_grace`` steps
  after it was heard, because its origin broadcast it to the peers too and
  their digests need a step to show it (0 relays at once). A digest cannot
  say that a peer holds a record above a gap: such records may be sent
  again (the receiver drops the duplicate).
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

``observe`` returns the ids of the confirmed tracks that the fold deleted
on its advance from k - 1 to k. The fold is replayed step by step, so this
holds after a rebuild too; a track lost at an earlier step of a rebuilt
fold (or held only by a superseded fold) is not reported.

Pure: no I/O, no clock, no random state; every iteration whose order could
reach a result goes over sorted keys.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterable, Sequence

from agents.belief import Belief, BeliefModel
from agents.records import ObsRecord, Pose, RadioBundle

# Size estimate of the msgpack encoding of swarm.wire.encode_radio, an upper
# bound for ids and modes under 32 bytes and seqs and steps under 2**32
# (measured: a record with 1-byte integers, origin "uav-1" and no detection
# is 78 bytes, each detection 19 more; an empty bundle from "uav-1" in mode
# "target_tracking" is 98 bytes; a digest entry ("uav-1", 69999) 10 bytes).
RECORD_BYTES = 82  # + len(origin) + DETECTION_BYTES per detection
DETECTION_BYTES = 19  # [x, y] as two float64
BUNDLE_BYTES = 82  # + len(sender) + len(mode): version, kind, step, pose, wall time, list headers
DIGEST_BYTES = 4  # the digest's key and list header
DIGEST_ENTRY_BYTES = 8  # + len(origin): [origin, seq]

Key = tuple[str, int]  # (origin, seq)
import os
MODE_GH = int(os.environ.get('GH', '0'))


def record_size(rec: ObsRecord) -> int:
    """Estimated bytes of one record on the wire (deterministic, an upper bound)."""
    return RECORD_BYTES + len(rec.origin.encode()) + DETECTION_BYTES * len(rec.detections)


def header_size(sender: str, mode: str, digest: Sequence[tuple[str, int]]) -> int:
    """Estimated bytes of a bundle without its records."""
    size = BUNDLE_BYTES + len(sender.encode()) + len(mode.encode())
    if digest:
        size += DIGEST_BYTES + sum(DIGEST_ENTRY_BYTES + len(o.encode()) for o, _ in digest)
    return size


def bundle_size(bundle: RadioBundle) -> int:
    """Estimated bytes of a radio bundle on the wire (no map cells)."""
    return header_size(bundle.sender, bundle.mode, bundle.digest) + sum(record_size(r) for r in bundle.records)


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
    ) -> None:
        if checkpoint_every < 1 or checkpoints < 1 or resend_after < 1 or relay_grace < 0:
            raise ValueError("checkpoint_every, checkpoints and resend_after must be >= 1, relay_grace >= 0")
        self.model, self.id = model, uav_id
        self.uav_ids = tuple(sorted(set(uav_ids) | {uav_id}))
        self.budget_bytes = budget_bytes
        self.checkpoint_every, self.checkpoints = checkpoint_every, checkpoints
        self.resend_after, self.relay_grace = resend_after, relay_grace
        self.live_window = checkpoint_every
        self.belief = Belief.initial(model)
        self._done = -1  # the last step whose records are all folded into belief
        self._lost: list[str] = []
        self._dirty: int | None = None  # earliest step of a record added at or before _done
        # the store
        self._records: dict[Key, ObsRecord] = {}
        self._by_step: dict[int, list[ObsRecord]] = {}  # each list sorted by (origin, seq)
        self._keys: list[tuple[int, str, int]] = []  # (step, origin, seq) of every record stored, sorted
        self._heard_at: dict[Key, int] = {}
        self._sent_at: dict[Key, int] = {}
        self._tries: dict[Key, int] = {}
        self._wm: dict[str, int] = {}  # origin -> highest contiguous seq held
        self._above: dict[str, set[int]] = {}  # origin -> seqs held above wm + 1
        self._newest: dict[str, int] = {}  # origin -> newest step held
        # what the peers hold: peer -> origin -> watermark (max over the digests heard)
        self._peer_wm: dict[str, dict[str, int]] = {}
        self._peer_step: dict[str, int] = {}  # peer -> step of its newest bundle heard
        self._poses: dict[str, tuple[int, Pose]] = {}
        self._own: ObsRecord | None = None
        self._clock = -1  # the newest step this UAV has worked at
        # checkpoints: copies of the belief at the end of a step, never mutated
        self._ring: dict[int, Belief] = {}
        self._settled: tuple[int, Belief] | None = None
        self._base: tuple[int, Belief] | None = None
        self.stats = {"rollbacks": 0, "replayed_steps": 0, "duplicates": 0, "stale": 0, "compactions": 0}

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
        for rec in bundle.records:
            self._add(rec, self._clock + 1)
            key = _order(rec)
            if rec.origin != bundle.sender and key in self._records:  # an overheard relay
                self._sent_at[key] = max(self._sent_at.get(key, -1), bundle.step)

    def observe(self, step: int, own: ObsRecord) -> list[str]:
        if own.origin != self.id or own.step != step:
            raise ValueError(f"own record ({own.origin!r}, step {own.step}) is not {self.id!r}'s of step {step}")
        self._add(own, step)
        self._own = own
        return self.fold_to(step)

    def outgoing(self, step: int, pose: Pose, mode: str) -> RadioBundle:
        self._clock = max(self._clock, step)
        digest = self.digest()
        size = header_size(self.id, mode, digest)
        records: list[ObsRecord] = []
        own = self._own if self._own is not None and self._own.step == step else None
        if own is not None:
            records.append(own)
            size += record_size(own)
            self._sent_at[_order(own)] = step
        peers = sorted((set(self.uav_ids) | set(self._peer_wm)) - {self.id})
        for _, origin, seq in self._keys if peers else ():
            if self.budget_bytes - size < RECORD_BYTES:
                break
            key = (origin, seq)
            rec = self._records[key]
            if rec is own:
                continue
            last = self._sent_at.get(key)
            if last is not None and step - last < self.resend_after:
                continue
            if not any(self._still_lacks(p, rec, last) for p in peers):
                continue
            if MODE_GH and last is not None and not any(self._peer_wm.get(p, {}).get(origin, -1) + 1 == seq for p in peers if p != origin):
                tries = self._tries.get(key, 1)
                if step - last < self.resend_after * (2 ** min(tries - 1, MODE_GH)):
                    continue
            n = record_size(rec)
            if size + n > self.budget_bytes:
                continue
            records.append(rec)
            size += n
            self._sent_at[key] = step
            self._tries[key] = self._tries.get(key, 0) + 1
        return RadioBundle(self.id, step, pose, mode, tuple(records), digest)

    def poses(self) -> dict[str, tuple[int, Pose]]:
        return dict(sorted(self._poses.items()))

    def _still_lacks(self, peer: str, rec: ObsRecord, last_sent: int | None) -> bool:
        """Whether ``peer`` lacks ``rec`` by a digest that had time to show it."""
        if peer == rec.origin or rec.seq <= self._peer_wm.get(peer, {}).get(rec.origin, -1):
            return False
        heard = self._peer_step.get(peer)
        if heard is None:
            return True  # never heard from: holds nothing
        if last_sent is None:  # only its origin broadcast it (at its step)
            return heard >= rec.step + self.relay_grace
        return heard >= last_sent + self.resend_after

    # -- beyond the contract ----------------------------------------------
    def fold_to(self, step: int) -> list[str]:
        """Make ``belief`` the fold of every held record of a step <= ``step``
        (:meth:`observe` without a new own record). Returns the ids of the
        confirmed tracks lost on the fold's advance from ``step - 1``."""
        if step < self._done:
            raise ValueError(f"the belief is at step {self._done}: cannot fold to {step}")
        self._clock = max(self._clock, step)
        belief, start = self.belief, self._done
        if self._dirty is not None and self._dirty <= self._done:
            belief, start = self._restore(self._dirty)
            self.stats["rollbacks"] += 1
        self._dirty = None
        settle = self._settle_target(step)
        for s in range(start + 1, step + 1):
            self._lost = belief.advance(self.model, s)
            for rec in self._by_step.get(s, ()):
                belief.apply(self.model, rec)
            self._checkpoint(s, belief, settle)
        self.stats["replayed_steps"] += max(0, min(self._done, step) - start)
        self.belief, self._done = belief, max(start, step)
        self._compact()
        return list(self._lost)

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
        copies = {id(b) for b in self._ring.values()}
        copies |= {id(c[1]) for c in (self._settled, self._base) if c is not None}
        return len(self._records), len(copies)

    # -- the store ----------------------------------------------------------
    def _add(self, rec: ObsRecord, heard_at: int) -> None:
        key = _order(rec)
        wm = self._wm.get(rec.origin, -1)
        above = self._above.setdefault(rec.origin, set())
        if rec.seq <= wm or rec.seq in above:
            self.stats["duplicates"] += 1
            return
        self._note_pose(rec.origin, rec.step, rec.pose)
        if self._base is not None and rec.step <= self._base[0]:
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
        self._heard_at[key] = heard_at
        bisect.insort(self._by_step.setdefault(rec.step, []), rec, key=_order)
        bisect.insort(self._keys, (rec.step, rec.origin, rec.seq))
        if rec.step <= self._done and (self._dirty is None or rec.step < self._dirty):
            self._dirty = rec.step

    def _note_pose(self, uav: str, step: int, pose: Pose) -> None:
        if step >= self._poses.get(uav, (-1, pose))[0]:
            self._poses[uav] = (step, pose)

    # -- checkpoints --------------------------------------------------------
    def _restore(self, dirty: int) -> tuple[Belief, int]:
        """Drop the checkpoints at or after ``dirty``; a working copy of the
        newest one before it and its step ((initial, -1) if there is none)."""
        self._ring = {s: b for s, b in self._ring.items() if s < dirty}
        if self._settled is not None and self._settled[0] >= dirty:
            self._settled = None
        if self._base is not None and self._base[0] >= dirty:  # cannot happen: see _add
            raise AssertionError("a record older than the base was folded")
        best: tuple[int, Belief] | None = self._base
        if self._ring:
            s = max(self._ring)
            if best is None or s > best[0]:
                best = (s, self._ring[s])
        if self._settled is not None and (best is None or self._settled[0] > best[0]):
            best = self._settled
        if best is None:
            return Belief.initial(self.model), -1
        shared = best is self._base or self._ring.get(best[0]) is best[1]
        if best is self._settled and not shared:
            self._settled = None  # the copy is only the settled one: work on it directly
            return best[1], best[0]
        return best[1].copy(), best[0]

    def _settle_target(self, step: int) -> int | None:
        """The step at whose end to keep the settled copy (None: keep the old one)."""
        live = [n for o, n in self._newest.items() if o != self.id and n >= step - self.live_window]
        return min([step - 1] + live) if live else None

    def _checkpoint(self, s: int, belief: Belief, settle: int | None) -> None:
        copy = None
        if s % self.checkpoint_every == 0:
            copy = self._ring[s] = belief.copy()
            while len(self._ring) > self.checkpoints:
                del self._ring[min(self._ring)]
        if s == settle:
            self._settled = (s, copy if copy is not None else belief.copy())

    # -- compaction ----------------------------------------------------------
    def _compact(self) -> None:
        b = self._held_by_everyone()
        if b is None or (self._base is not None and b <= self._base[0]):
            return
        cands = [(s, c) for s, c in self._ring.items() if s <= b]
        if self._settled is not None and self._settled[0] <= b:
            cands.append(self._settled)
        if not cands:
            return
        base = max(cands, key=lambda c: c[0])
        if self._base is not None and base[0] <= self._base[0]:
            return
        self._base = base
        s0 = base[0]
        self._ring = {s: c for s, c in self._ring.items() if s >= s0}
        if self._settled is not None and self._settled[0] < s0:
            self._settled = None
        cut = bisect.bisect_right(self._keys, (s0, "\U0010ffff", 1 << 62))
        for step, origin, seq in self._keys[:cut]:
            key = (origin, seq)
            del self._records[key]
            self._heard_at.pop(key, None)
            self._sent_at.pop(key, None)
            self._by_step.pop(step, None)
        del self._keys[:cut]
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
