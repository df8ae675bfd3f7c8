"""``replay``'s record store: the records a UAV holds, and what its digest says.

A grow-only set of :class:`ObsRecord`, keyed on (origin, seq), indexed by
step (each step's records sorted by (origin, seq), the fold's order) and by
origin (seqs sorted). Per origin it keeps the watermark, the highest seq n
such that every record 0..n was held (-1 if seq 0 never was), and the seqs
held above it, so a record is recognised as a duplicate even after
compaction dropped it. :meth:`digest` states the watermarks; the array
behind it is updated in place as records arrive, so a digest costs a copy
of one array, not a pass over the origins.

Pure: no I/O, no clock, no random state.
"""

from __future__ import annotations

import bisect
import operator
from collections import OrderedDict
from collections.abc import Sequence

import numpy as np

from swarm.core.memo import keep
from swarm.protocol.records import Digest, ObsRecord, RadioBundle

Key = tuple[str, int]  # (origin, seq)


def order(rec: ObsRecord) -> Key:
    return (rec.origin, rec.seq)


_ORDER = operator.attrgetter("origin", "seq")  # order(), in C: the sort key of a step's records


class RecordStore:
    def __init__(self) -> None:
        self.records: dict[Key, ObsRecord] = {}
        self.by_step: dict[int, list[ObsRecord]] = {}  # each list sorted by (origin, seq)
        self.seeing: dict[int, list[Key]] = {}  # per step, (origin, seq) of its records with detections, sorted
        self.seqs: dict[str, list[int]] = {}  # origin -> seqs stored, sorted
        self.wm: dict[str, int] = {}  # origin -> highest contiguous seq held
        self.above: dict[str, set[int]] = {}  # origin -> seqs held above wm + 1
        self.newest: dict[str, int] = {}  # origin -> newest step held
        self._origins: tuple[str, ...] = ()  # sorted: the digest's origins
        self._wm_arr = np.zeros(0, np.int64)  # the watermarks, aligned with _origins
        self._at: dict[str, int] = {}  # origin -> its place in _origins
        self.adopted: dict[str, list[tuple[int, int]]] = {}  # origin -> seq ranges counted as held, never received
        self.last_dropped: dict[str, tuple[int, int]] = {}  # origin -> (seq, step) of its newest record compacted away

    def holds(self, rec: ObsRecord) -> bool:
        """Whether ``rec`` was ever held (compacted away included)."""
        wm = self.wm.get(rec.origin, -1)
        return rec.seq <= wm or rec.seq in self.above.get(rec.origin, ())

    def put(self, rec: ObsRecord) -> None:
        """Store ``rec``, which :meth:`holds` says is new. (Every record a UAV
        hears comes through here: each lookup is made once.)"""
        origin, seq, step = rec.origin, rec.seq, rec.step
        wm = self.wm.get(origin)
        if wm is None:
            self._new_origin(origin)
            wm = -1
        if seq == wm + 1:
            above = self.above[origin]
            wm = seq
            while above and wm + 1 in above:
                above.remove(wm + 1)
                wm += 1
            self.wm[origin] = wm
            self._wm_arr[self._at[origin]] = wm
        else:
            self.above[origin].add(seq)
        if step > self.newest.get(origin, step - 1):
            self.newest[origin] = step
        key = (origin, seq)
        self.records[key] = rec
        same = self.by_step.get(step)
        if same is None:
            self.by_step[step] = [rec]
        elif _ORDER(same[-1]) < key:
            same.append(rec)  # arrivals in the fold's order
        else:
            bisect.insort(same, rec, key=_ORDER)
        if len(rec.detections):
            bisect.insort(self.seeing.setdefault(step, []), key)
        seqs = self.seqs.get(origin)
        if seqs is None:
            self.seqs[origin] = [seq]
        elif not seqs or seqs[-1] < seq:
            seqs.append(seq)
        else:
            bisect.insort(seqs, seq)

    def fresh_split(self, bundles: Sequence[RadioBundle], step: int, top: Key | None, want: int
                    ) -> tuple[list[ObsRecord], list[ObsRecord]]:
        """Of the leading bundles (senders ascending) that carry only their
        sender's next record (seq just above its watermark, none held above
        it), of ``step``, without detections: the records that sort before
        ``top`` (the step's last key held) with ``want`` records with
        detections after them, then those that sort after it. Stops at the
        first bundle that is not so."""
        before: list[ObsRecord] = []
        after: list[ObsRecord] = []
        wm, above, seeing = self.wm, self.above, self.seeing.get(step, ())
        for bundle in bundles:
            if len(bundle.records) != 1:
                break
            rec = bundle.records[0]
            origin, seq = rec.origin, rec.seq
            if origin != bundle.sender or rec.step != step or len(rec.detections) or seq != wm.get(origin, -2) + 1:
                break
            if above[origin]:
                break
            key = (origin, seq)
            if top is None or key > top:
                after.append(rec)
                continue
            if after or len(seeing) - bisect.bisect_right(seeing, key) != want:
                break
            before.append(rec)
        return before, after

    def put_fresh(self, before: list[ObsRecord], after: list[ObsRecord]) -> None:
        """:meth:`put` of each record :meth:`fresh_split` gave, in turn: next
        in their origins' order, so the watermark steps by one, and the step's
        list takes them in one merge (a put each, with its sorted insertion,
        made hearing 10-25 % slower at 64 UAVs)."""
        if not before and not after:
            return
        step = (before or after)[0].step
        wm, at, newest, records, seqs = self.wm, self._at, self.newest, self.records, self.seqs
        for rec in before + after:
            origin, seq = rec.origin, rec.seq
            wm[origin] = seq
            if step > newest.get(origin, step - 1):
                newest[origin] = step
            records[(origin, seq)] = rec
            got = seqs.get(origin)
            if got is None:
                seqs[origin] = [seq]
            else:
                got.append(seq)
        self._wm_arr[[at[r.origin] for r in before + after]] = [r.seq for r in before + after]
        same = self.by_step.get(step)
        if same is None:
            self.by_step[step] = list(after)
            return
        if before:  # two sorted runs: the sort merges them
            same += before
            same.sort(key=_ORDER)
        same += after

    def adopt(self, digest: Digest) -> None:
        """Count as held (as if compacted away) every record a peer's digest
        says it holds contiguously: a restarted UAV's floor (see
        ``Replay.ingest``). What is stored stays; duplicates of the rest are
        recognised."""
        for origin, n in zip(digest.origins, digest.seqs.tolist()):
            if origin not in self._at:
                self._new_origin(origin)
            if n <= self.wm[origin]:
                continue
            above = self.above[origin]
            self._note_adopted(origin, self.wm[origin] + 1, n, above)
            above -= {s for s in above if s <= n}
            while n + 1 in above:
                above.remove(n + 1)
                n += 1
            self.wm[origin] = n
            self._wm_arr[self._at[origin]] = n

    def _note_adopted(self, origin: str, lo: int, hi: int, above: set[int]) -> None:
        """The seqs lo..hi not held, as ranges, into ``adopted`` (the gaps between
        the held ones: a restart's floor may count thousands at once)."""
        runs = self.adopted.setdefault(origin, [])
        start = lo
        for s in sorted(x for x in above if lo <= x <= hi):
            if s > start:
                runs.append((start, s - 1))
            start = s + 1
        if start <= hi:
            runs.append((start, hi))

    def got(self) -> dict[str, list[tuple[int, int]]]:
        """Per origin, the seq ranges [lo, hi] really held (received or made,
        compacted or not): 0..watermark and those above it, less ``adopted``."""
        out: dict[str, list[tuple[int, int]]] = {}
        for origin in self._origins:
            held = [(0, self.wm[origin])] if self.wm[origin] >= 0 else []
            held += [(s, s) for s in sorted(self.above[origin])]
            for lo, hi in self.adopted.get(origin, ()):
                held = [part for a, b in held for part in _minus(a, b, lo, hi)]
            out[origin] = held
        return out

    def _new_origin(self, origin: str) -> None:
        self.wm[origin] = -1
        self.above[origin] = set()
        self._origins = tuple(sorted((*self._origins, origin)))
        self._at = {o: i for i, o in enumerate(self._origins)}
        self._wm_arr = np.array([self.wm[o] for o in self._origins], dtype=np.int64)

    def digest(self) -> Digest:
        """Sorted (origin, highest contiguous seq held) of every origin held."""
        self._origins = _shared(self._origins)  # one hash a step here saves one per bundle in every receiver
        return Digest(self._origins, self._wm_arr.copy())

    def holdings(self) -> frozenset[Key]:
        """(origin, seq) of every record held, those compacted away included."""
        held = {(o, s) for o, n in self.wm.items() for s in range(n + 1)}
        held |= {(o, s) for o, seqs in self.above.items() for s in seqs}
        return frozenset(held)

    def seeing_after(self, rec: ObsRecord) -> int:
        """How many records of ``rec``'s step with detections sort after it."""
        keys = self.seeing.get(rec.step, ())
        return len(keys) - bisect.bisect_right(keys, (rec.origin, rec.seq)) if keys else 0

    def step_of(self, origin: str, seq: int) -> int | None:
        """The step of ``origin``'s record ``seq``, if stored or the newest compacted away."""
        rec = self.records.get((origin, seq))
        if rec is not None:
            return rec.step
        last = self.last_dropped.get(origin)
        return last[1] if last is not None and last[0] == seq else None

    def newest_before(self, origin: str, step: int) -> ObsRecord | None:
        """The newest record of ``origin`` stored of a step < ``step``."""
        for seq in reversed(self.seqs[origin]):  # seqs in step order (see compaction)
            rec = self.records[(origin, seq)]
            if rec.step < step:
                return rec
        return None

    def drop_through(self, s0: int) -> list[Key]:
        """Drop every record of a step <= ``s0``; their keys."""
        dropped: list[Key] = []
        for step in sorted(s for s in self.by_step if s <= s0):
            self.seeing.pop(step, None)
            for rec in self.by_step.pop(step):
                origin, seq = rec.origin, rec.seq
                dropped.append((origin, seq))
                del self.records[(origin, seq)]
                if seq > self.last_dropped.get(origin, (-1, -1))[0]:
                    self.last_dropped[origin] = (seq, step)
        for origin, seqs in self.seqs.items():
            seqs[:] = [q for q in seqs if (origin, q) in self.records]
        return dropped


_SHARED_ORIGINS: OrderedDict[tuple[str, ...], tuple[str, ...]] = OrderedDict()
SHARED_ORIGINS = 256  # origin tuples kept: a swarm's stores grow through the same few


def _shared(origins: tuple[str, ...]) -> tuple[str, ...]:
    """One object for equal origin tuples (least recently asked for out
    first): the stores of UAVs in one process then hand out digests whose
    origins are the same tuple, and the peer book
    groups a step's digests by identity (:meth:`PeerBook.hear_all`) without
    hashing a long tuple per bundle. A memo: the value is equal to the key."""
    got = _SHARED_ORIGINS.get(origins)
    if got is None:
        return keep(_SHARED_ORIGINS, origins, origins, SHARED_ORIGINS)
    _SHARED_ORIGINS.move_to_end(origins)  # the swarm's current set, asked for every step, is never the one evicted
    return got


def _minus(a: int, b: int, lo: int, hi: int) -> list[tuple[int, int]]:
    """The range [a, b] less [lo, hi]."""
    if hi < a or lo > b:
        return [(a, b)]
    return [r for r in ((a, lo - 1), (hi + 1, b)) if r[0] <= r[1]]
