"""The checkpoints of ``replay``'s fold: copies of the belief to roll back to.

Theory of operation. A checkpoint is a copy of the belief at the END of a
step (every record of the step applied), never mutated after. There are
three kinds:

- the ring: every one of the newest ``dense_steps`` steps, and the steps
  that are multiples of ``every``, the newest ``sparse`` of them;
- one "settled" copy, at a step the fold names (``replay`` chooses the
  step its peers' next records will most likely land after, so that their
  rollback is short);
- one "base", at or before a step whose records everyone holds: nothing
  older can change, so everything older is dropped (compaction).

Steps are put one after the other (a rollback only drops the newest), so
at each put the one step leaving the dense window is known. A fold to step
``end`` copies only what will still be kept at ``end`` (:meth:`keeps`): a
long replay does not copy the steps that would leave the window before it
ends. Pure: no I/O, no clock.
"""

from __future__ import annotations

from collections.abc import Callable

from agents.belief import Belief

Kept = tuple[int, Belief]  # (step, the belief at its end)


class Checkpoints:
    def __init__(self, every: int, sparse: int, dense_steps: int) -> None:
        self.every, self.sparse, self.dense_steps = every, sparse, dense_steps
        self.ring: dict[int, Belief] = {}
        self.settled: Kept | None = None
        self.base: Kept | None = None
        self.pending: int | None = None  # a step whose checkpoints are to be taken again

    def keeps(self, s: int, settle: int | None, end: int) -> bool:
        """Whether a fold to step ``end`` copies its belief at the end of
        step ``s``: a sparse step, the settled one, or one still in the
        dense window at ``end``."""
        return s % self.every == 0 or s == settle or (self.dense_steps > 0 and s > end - self.dense_steps)

    def put(self, s: int, copy: Belief | None, settle: int | None) -> None:
        """Keep ``copy``, the belief at the end of step ``s`` (None if
        :meth:`keeps` said no), in the ring, and as the settled copy if
        ``s == settle``; let the step leaving the ring go."""
        if s % self.every == 0 or self.dense_steps:
            if copy is not None:
                self.ring[s] = copy
            out = s - self.dense_steps  # the one step leaving the dense window
            if out % self.every:
                self.ring.pop(out, None)
            else:
                old = sorted(t for t in self.ring if t % self.every == 0 and t <= out)
                for t in old[: max(0, len(old) - self.sparse)]:
                    del self.ring[t]
        if s == settle and copy is not None:  # (keeps(settle) is True: there is a copy)
            self.settled = (s, copy)

    def retake_later(self, s: int) -> None:
        """The belief took one more record at step ``s`` (without a
        rollback): its checkpoints of s are to be taken again, once, by
        :meth:`settle_pending` (records arrive one by one: a step's dozens
        of appends cost one copy)."""
        self.pending = s

    def settle_pending(self, belief: Belief) -> None:
        """Take the checkpoints :meth:`retake_later` asked for, of ``belief``
        as it is now (the caller settles before the belief moves on)."""
        if self.pending is not None:
            self.retake(self.pending, belief)
            self.pending = None

    def retake(self, s: int, belief: Belief) -> None:
        """``belief`` took one more record at step ``s`` (without a
        rollback): the checkpoints of s are taken again."""
        if s in self.ring:
            self.ring[s] = belief.copy()
        if self.settled is not None and self.settled[0] == s:
            self.settled = (s, self.ring.get(s) or belief.copy())

    def restore(self, dirty: int, initial: Callable[[], Belief]) -> tuple[Belief, int]:
        """Drop the checkpoints at or after ``dirty``; a working copy of the
        newest one before it and its step (``initial()`` and -1 if there is
        none)."""
        self.ring = {s: b for s, b in self.ring.items() if s < dirty}
        if self.settled is not None and self.settled[0] >= dirty:
            self.settled = None
        if self.base is not None and self.base[0] >= dirty:  # the store never lets this happen
            raise AssertionError("a record older than the base was folded")
        best: Kept | None = self.base
        if self.ring:
            s = max(self.ring)
            if best is None or s > best[0]:
                best = (s, self.ring[s])
        if self.settled is not None and (best is None or self.settled[0] > best[0]):
            best = self.settled
        if best is None:
            return initial(), -1
        shared = best is self.base or self.ring.get(best[0]) is best[1]
        if best is self.settled and not shared:
            self.settled = None  # the copy is only the settled one: work on it directly
            return best[1], best[0]
        return best[1].copy(), best[0]

    def rebase(self, b: int) -> int | None:
        """Every record of a step <= ``b`` is held by everyone: the newest
        checkpoint at a step <= b becomes the base and every older one goes.
        Returns the base's step if it moved (None otherwise)."""
        if self.base is not None and b <= self.base[0]:
            return None
        cands = [(s, c) for s, c in self.ring.items() if s <= b]
        if self.settled is not None and self.settled[0] <= b:
            cands.append(self.settled)
        if not cands:
            return None
        base = max(cands, key=lambda c: c[0])
        if self.base is not None and base[0] <= self.base[0]:
            return None
        self.base = base
        s0 = base[0]
        self.ring = {s: c for s, c in self.ring.items() if s >= s0}
        if self.settled is not None and self.settled[0] < s0:
            self.settled = None
        return s0

    def copies(self) -> int:
        """How many belief copies are kept (one shared by two kinds counts once)."""
        ids = {id(b) for b in self.ring.values()}
        ids |= {id(c[1]) for c in (self.settled, self.base) if c is not None}
        return len(ids)
