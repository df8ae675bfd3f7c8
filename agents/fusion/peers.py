"""``replay``'s anti-entropy: what a UAV knows its peers hold, and what it sends them.

The rules are those of :mod:`agents.fusion.replay` (need 1, 2, 3, the
resend intervals and backoff, the gone peers); this module keeps the
knowledge they need and evaluates them at a cost that grows with the peers
and the records some peer lacks, not with records x peers.

* **Knowledge.** Every name seen (a peer, or an origin of a record) gets an
  index. ``W[p, o]`` is the max of the watermarks of origin o in the
  digests heard from p (-1: none); merging a digest is one array operation.
  Of each peer: the step of its newest bundle heard, and the records above
  its watermark that it sent (it holds what it sends), with the reverse
  index (record -> peers) that tells when a record needs the exact rule.
* **What to send.** A record of origin o and seq s is owed to a peer p if
  p lacks it by its digest (s > W[p, o]) and p did not send it; its need is
  1 if s = W[p, o] + 1, else 2, or 3 for a peer never heard, each gated by
  the timing rules. A record's rank is its least need over the peers.
  Sorting each origin's column of ``W`` over the peers heard (ties by the
  newest heard first) and taking the running max of their heard steps
  answers, for each record, "is there a peer at watermark s - 1 heard late
  enough" (need 1) and "a peer at or below s - 2 heard late enough" (need
  2) by two bisections; "a never-heard peer below s" (need 3) by a column
  minimum. A record some peer sent above its watermark takes the exact
  per-peer rule instead, and so does every record while at most
  ``EXACT_PEERS`` peers are live (asking one or two peers costs less than
  sorting their columns: ``outgoing`` took 0.44 s of a default mission,
  0.25 s so). Only records above the least watermark of their origin's
  peers are looked at, and none at all when the bundle has no room
  left for a record (a big swarm's digest can fill the budget on its own).

Pure: no I/O, no clock, no random state; every iteration whose order could
reach a result goes over sorted keys.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence

import numpy as np

from agents.fusion.store import Key, RecordStore, order
from swarm.core.memo import keep
from swarm.protocol.records import Digest, ObsRecord

MAX_DOUBLINGS = 2  # of the resend interval of a record a peer may hold above a gap
# a peer silent for FORGET_FACTOR x gone_after steps (4 min at 0.3 s) no longer blocks compaction: a UAV that
# died costs that much memory; one cut off for longer comes back from a floor (Replay's restart), not caught up
FORGET_FACTOR = 10
BIG = 1 << 62  # a watermark no record reaches: "holds everything" (a UAV of its own records)
COLUMN_CACHE = 64  # digests' origin tuples whose column indices are kept
EXACT_PEERS = 2  # live peers up to which candidates() asks each peer (_exact) instead of building _Queries

Candidate = tuple[int, tuple[int, str, int], ObsRecord]  # (rank, (step, origin, seq), record)


class PeerBook:
    def __init__(self, uav_id: str, uav_ids: Sequence[str], resend_after: int, relay_grace: int) -> None:
        self.id = uav_id
        self.uav_ids = tuple(sorted(set(uav_ids) | {uav_id}))
        self.resend_after, self.relay_grace = resend_after, relay_grace
        self.head_resend_after = max(1, resend_after // 2)
        self.gone_after = resend_after << (MAX_DOUBLINGS + 1)
        self.forget_after = FORGET_FACTOR * self.gone_after  # silent this long: dead, for compaction
        self.names: list[str] = []
        self.ix: dict[str, int] = {}
        self.W = np.full((0, 0), -1, np.int64)  # peer x origin -> watermark heard (max)
        self.heard = np.zeros(0, np.int64)  # peer -> step of its newest bundle heard (if is_heard)
        self.is_heard = np.zeros(0, bool)
        self.known = np.zeros(0, bool)  # a digest was heard from it (a bundle, whatever its step)
        self.member = np.zeros(0, bool)  # one of the swarm's ids, or known
        self.has: dict[str, set[Key]] = {}  # peer -> records above its watermark it sent
        self.holders: dict[Key, set[str]] = {}  # the reverse of has
        self.sent_at: dict[Key, int] = {}  # step of the last broadcast sent or overheard (relays)
        self.tries: dict[Key, int] = {}  # how many times this UAV sent it
        self.start: int | None = None  # the step of this UAV's first bundle
        self._cols: dict[tuple[str, ...], np.ndarray] = {}
        self._spans: dict[tuple[str, ...], slice | np.ndarray] = {}
        for name in self.uav_ids:
            i = self.index(name)  # (before the array: index may grow it)
            self.member[i] = True

    # -- names ----------------------------------------------------------------
    def index(self, name: str) -> int:
        i = self.ix.get(name)
        if i is None:
            i = self.ix[name] = len(self.names)
            self.names.append(name)
            if i >= len(self.heard):
                self._grow(max(8, 2 * len(self.heard)))
        return i

    def _grow(self, cap: int) -> None:
        n = len(self.heard)
        w = np.full((cap, cap), -1, np.int64)
        w[:n, :n] = self.W
        self.W = w
        for name in ("heard", "is_heard", "known", "member"):
            old = getattr(self, name)
            new = np.zeros(cap, old.dtype)
            new[:n] = old
            setattr(self, name, new)

    def columns(self, origins: tuple[str, ...]) -> np.ndarray:
        cols = self._cols.get(origins)
        if cols is None:
            cols = keep(self._cols, origins, np.array([self.index(o) for o in origins], dtype=np.intp), COLUMN_CACHE)
        return cols

    def span(self, origins: tuple[str, ...]) -> slice | np.ndarray:
        """:meth:`columns`, as a slice when they are the first ones in order (the
        swarm's ids, indexed first: the usual digest), which indexes without a copy."""
        got = self._spans.get(origins)
        if got is None:
            cols = self.columns(origins)
            in_order = bool((cols == np.arange(len(cols))).all())
            got = keep(self._spans, origins, slice(0, len(cols)) if in_order else cols, COLUMN_CACHE)
        return got

    # -- hearing ----------------------------------------------------------------
    def hear(self, sender: str, step: int, digest: Digest) -> None:
        """A bundle of ``sender`` sent at ``step`` with ``digest``."""
        self.hear_all([(sender, step, digest)])

    def hear_all(self, heard: Sequence[tuple[str, int, Digest]]) -> None:
        """:meth:`hear` of each (sender, step, digest), the senders distinct:
        the same state, with one array operation per digest layout (a swarm's
        bundles mostly share one) instead of one per bundle."""
        ix = self.ix
        got = [ix.get(sender) for sender, _, _ in heard]
        rows = np.array(got if None not in got else [self.index(sender) for sender, _, _ in heard], dtype=np.intp)
        steps = np.array([step for _, step, _ in heard], dtype=np.int64)
        newer = steps > np.where(self.is_heard[rows], self.heard[rows], -1)
        self.heard[rows[newer]], self.is_heard[rows[newer]] = steps[newer], True
        self.known[rows] = self.member[rows] = True
        first = heard[0][2].origins if heard else ()
        if first and all(h[2].origins is first for h in heard):  # one layout: a swarm's usual step
            self._merge(first, rows, [h[2].seqs for h in heard])
        else:
            self._merge_layouts(heard, rows)
        if self.has:
            for sender, _, _ in heard:
                if self.has.get(sender):
                    self._covered(sender)

    def _merge(self, origins: tuple[str, ...], rows: np.ndarray, seqs: list[np.ndarray]) -> None:
        """W of ``rows`` raised to the digests' ``seqs``, all of the layout ``origins``."""
        cols = self.span(origins)
        block = (rows, cols) if isinstance(cols, slice) else np.ix_(rows, cols)
        got = np.concatenate(seqs).reshape(len(seqs), len(origins))  # (np.stack: 4x slower)
        self.W[block] = np.maximum(self.W[block], got)

    def _merge_layouts(self, heard: Sequence[tuple[str, int, Digest]], rows: np.ndarray) -> None:
        """:meth:`_merge` of each digest layout in turn."""
        # grouped by the origins tuple's identity first (hashing a 64-name tuple per bundle cost more
        # than the merge), then equal tuples that are distinct objects are merged: the same W either way
        by_id: dict[int, tuple[tuple[str, ...], list[int]]] = {}
        for i, (_, _, digest) in enumerate(heard):
            origins = digest.origins
            if origins:
                group = by_id.get(id(origins))
                if group is None:
                    by_id[id(origins)] = (origins, [i])
                else:
                    group[1].append(i)
        layouts: dict[tuple[str, ...], list[int]] = {}
        for origins, at in by_id.values():
            layouts.setdefault(origins, []).extend(at)
        for origins, at in layouts.items():
            self._merge(origins, rows[at], [heard[i][2].seqs for i in at])

    def _covered(self, sender: str) -> None:
        """Forget the records ``sender`` sent that its watermarks now cover."""
        has, row = self.has[sender], self.W[self.ix[sender]]
        covered = {k for k in has if k[1] <= row[self.ix[k[0]]]}
        if covered:
            has -= covered
            for k in covered:
                self._unhold(k, sender)

    def sent_by(self, sender: str, rec: ObsRecord, stored: bool, step: int) -> None:
        """``sender``'s bundle of ``step`` carried ``rec`` (``stored``: this UAV holds it now)."""
        key, o = order(rec), self.index(rec.origin)  # (before the array: index may grow it)
        if rec.seq > self.W.item(self.ix[sender], o):
            self.has.setdefault(sender, set()).add(key)  # the sender holds what it sends
            self.holders.setdefault(key, set()).add(sender)
        if rec.origin != sender and stored:  # an overheard relay
            self.sent_at[key] = max(self.sent_at.get(key, -1), step)

    def _unhold(self, key: Key, peer: str) -> None:
        peers = self.holders.get(key)
        if peers is not None:
            peers.discard(peer)
            if not peers:
                del self.holders[key]

    def note_sent(self, key: Key, step: int) -> None:
        self.sent_at[key] = step
        self.tries[key] = self.tries.get(key, 0) + 1

    # -- choosing -----------------------------------------------------------------
    def candidates(self, step: int, store: RecordStore, own: ObsRecord | None) -> list[Candidate]:
        """(rank, (step, origin, seq), record) of every stored record (``own``
        left out) that some live peer is owed: rank 2 x need, + 1 for a relay."""
        if self.start is None:
            self.start = step
        origins = sorted(store.seqs)
        cols = np.array([self.index(o) for o in origins], dtype=np.intp)
        n = len(self.names)
        live = self.member[:n] & (step - np.where(self.is_heard[:n], self.heard[:n], self.start) <= self.gone_after)
        live[self.ix[self.id]] = False
        peers = np.flatnonzero(live)
        if not len(peers) or not origins:
            return []
        w = self.W[np.ix_(peers, cols)]
        itself = peers[:, None] == cols[None, :]  # a UAV holds its own records
        w[itself] = BIG
        lows = w.min(axis=0).tolist()
        todo = []
        for j, origin in enumerate(origins):
            seqs = store.seqs[origin]
            if lows[j] < BIG and seqs and seqs[-1] > lows[j]:
                todo.append(j)
        if not todo:
            return []
        # with a peer or two, the exact per-peer rule is cheaper than sorting the columns (the same needs)
        queries = _Queries(w, itself, self.is_heard[peers], self.heard[peers], todo) if len(peers) > EXACT_PEERS else None
        out = []
        for j in todo:
            origin = origins[j]
            seqs = store.seqs[origin]
            relay = origin != self.id
            for seq in seqs[bisect.bisect_right(seqs, lows[j]) :]:
                rec = store.records[(origin, seq)]
                if rec is own:
                    continue
                key = (origin, seq)
                last = self.sent_at.get(key)
                if queries is None or key in self.holders:
                    need = self._exact(peers, origin, rec, last, step)
                else:
                    need = queries.need(j, rec, last, step, self._backoff(key), self)
                if need:  # by need, own records before relays (the origin is their surest holder), oldest first
                    out.append((2 * need + relay, (rec.step, origin, seq), rec))
        return out

    def _exact(self, peers: np.ndarray, origin: str, rec: ObsRecord, last: int | None, step: int) -> int:
        """The least need of ``rec`` over ``peers`` by the per-peer rule."""
        needs = [self._need(int(p), rec, last, step) for p in peers if self.names[p] != origin]
        return min((k for k in needs if k), default=0)

    def _need(self, p: int, rec: ObsRecord, last: int | None, step: int) -> int:
        """Whether to send ``rec`` (last broadcast at ``last``) for peer ``p``:
        0 no (it holds it, or may still be receiving it); 1 it surely lacks
        it (the record just above its watermark); 2 it may lack it (above a
        gap); 3 it was never heard from (so it is owed everything)."""
        key = order(rec)
        wm = int(self.W[p, self.ix[rec.origin]])
        if rec.seq <= wm or key in self.has.get(self.names[p], ()):
            return 0
        if not self.is_heard[p]:
            return 3 if last is None or step - last >= self._backoff(key) else 0
        heard = int(self.heard[p])
        kind = 1 if rec.seq == wm + 1 else 2
        if last is None:  # only its origin broadcast it (at its step)
            return kind if heard >= rec.step + self.relay_grace else 0
        if kind == 1:
            return kind if heard >= last + self.head_resend_after else 0
        return kind if heard >= last + self.resend_after and step - last >= self._backoff(key) else 0

    def _backoff(self, key: Key) -> int:
        """Steps between sendings of a record no peer surely lacks:
        ``resend_after``, doubling with each sending, up to
        ``2 ** MAX_DOUBLINGS`` times that."""
        return self.resend_after << min(self.tries.get(key, 1) - 1, MAX_DOUBLINGS)

    # -- compaction -------------------------------------------------------------
    def held_by_everyone(self, store: RecordStore, step: int) -> int | None:
        """b: every record of a step <= b is held by every UAV (None: unknown).
        An origin that has been silent for ``forget_after`` steps bounds b only
        to ``step - gone_after`` (a restart of it sends
        records of later steps); and a peer silent for that long is left
        out (if it comes back, it starts from a floor: ``Replay``'s restart).
        A UAV that died blocks compaction for ``forget_after`` steps; one
        cut off for less catches up on everything when heard again."""
        peers = np.array([self.ix[p] for p in self.uav_ids if p != self.id], dtype=np.intp)
        if not all(self.known[p] for p in peers):
            return None  # a UAV never heard from blocks compaction
        peers = peers[step - self.heard[peers] <= self.forget_after]
        origins = sorted(set(store.wm) | set(self.uav_ids))
        cols = np.array([self.index(o) for o in origins], dtype=np.intp)
        theirs = self.W[np.ix_(peers, cols)].min(axis=0).tolist() if len(peers) else [BIG] * len(origins)
        b: int | None = None
        for origin, n_peers in zip(origins, theirs):
            n = min(store.wm.get(origin, -1), n_peers)
            if n >= 0 and self._silent(origin, step):
                # what of it nobody got by now is lost; if it comes back (a restart), its records are of
                # steps after now, and reach this UAV within gone_after steps: keep those foldable
                b = step - self.gone_after if b is None else min(b, step - self.gone_after)
                continue
            rec = store.records.get((origin, n))
            if n < 0 or rec is None:
                return None  # nothing of this origin held by everyone, or at most the base
            b = rec.step if b is None else min(b, rec.step)
        return b

    def _silent(self, origin: str, step: int) -> bool:
        """Whether ``origin`` (not this UAV) has been silent for ``forget_after`` steps."""
        o = self.index(origin)
        return origin != self.id and not (self.is_heard[o] and step - int(self.heard[o]) <= self.forget_after)

    def forget(self, dropped: list[Key], store: RecordStore) -> None:
        """Compaction dropped these records from ``store``."""
        for key in dropped:
            self.sent_at.pop(key, None)
            self.tries.pop(key, None)
        for peer, has in self.has.items():
            gone = {k for k in has if k not in store.records}
            if gone:
                has -= gone
                for k in gone:
                    self._unhold(k, peer)


class _Queries:
    """Per origin with records to look at, the live peers' column sorted by
    watermark (ties: newest heard first), their heard steps in that order
    and its running max, and the least watermark of a never-heard peer."""

    def __init__(self, w: np.ndarray, itself: np.ndarray, is_heard: np.ndarray, heard: np.ndarray, todo: list[int]) -> None:
        sub = w[:, todo]
        heard_w = np.where(is_heard[:, None] & ~itself[:, todo], sub, BIG)
        never = np.where(~is_heard[:, None] & ~itself[:, todo], sub, BIG).min(axis=0)
        hv = np.where(is_heard, heard, -BIG)
        orders = np.lexsort((np.broadcast_to(-hv[:, None], heard_w.shape), heard_w), axis=0)
        ws = np.take_along_axis(heard_w, orders, axis=0)
        hs = hv[orders]
        self.at = {j: i for i, j in enumerate(todo)}
        self.ws, self.hs = ws.T.tolist(), hs.T.tolist()
        self.pm = np.maximum.accumulate(hs, axis=0).T.tolist()
        self.never = never.tolist()

    def need(self, j: int, rec: ObsRecord, last: int | None, step: int, backoff: int, book: PeerBook) -> int:
        """The least need of ``rec`` (of the j-th origin) over the live peers
        but its origin, none of which sent it: :meth:`PeerBook._need`'s rules."""
        i = self.at[j]
        ws, s = self.ws[i], rec.seq
        gate = last is None or step - last >= backoff
        if last is None:
            t1 = t2 = rec.step + book.relay_grace
        else:
            t1, t2 = last + book.head_resend_after, last + book.resend_after
        at = bisect.bisect_left(ws, s - 1)
        if at < len(ws) and ws[at] == s - 1 and self.hs[i][at] >= t1:
            return 1  # a peer heard from late enough whose watermark is just below
        below = bisect.bisect_right(ws, s - 2)
        if below and self.pm[i][below - 1] >= t2 and gate:
            return 2  # a peer heard from late enough that lacks it above a gap
        return 3 if self.never[i] < s and gate else 0

