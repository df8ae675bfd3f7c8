"""A link's delivered latencies, tallied in bounded memory.

A mission of an hour delivers tens of thousands of messages on each of a
swarm's links; keeping every latency would grow each tally, and an agent's
final message, with every step. :class:`LatencyTally` keeps counts per
bucket instead: zero (the chapter's perfect links) in a bucket of its own,
and above a microsecond geometric buckets ``RATIO`` apart, each standing for
its geometric centre. So a tally holds at most a few thousand buckets
(1 us to a day: about 4,500) whatever the mission's length, and a quantile
read from it is within ``(RATIO - 1) / 2`` (0.25 %) of the exact one.
Quantiles interpolate linearly between order statistics, as numpy's default
does, over the buckets' values. Pure, and the same counts in any order.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from itertools import accumulate

RATIO = 1.005
FLOOR_S = 1e-6  # below this a latency counts as zero
_LOG_RATIO = math.log(RATIO)
ZERO = -1  # the bucket of zero latency


def bucket(latency_s: float) -> int:
    """The bucket of a latency (seconds, >= 0)."""
    if latency_s < FLOOR_S:
        return ZERO
    return int(round(math.log(latency_s / FLOOR_S) / _LOG_RATIO))


def value_s(b: int) -> float:
    """The latency a bucket stands for."""
    return 0.0 if b == ZERO else FLOOR_S * math.exp(b * _LOG_RATIO)


class LatencyTally:
    __slots__ = ("counts",)

    def __init__(self, counts: dict[int, int] | None = None) -> None:
        self.counts: dict[int, int] = counts if counts is not None else {}

    def __eq__(self, other: object) -> bool:
        return isinstance(other, LatencyTally) and self.counts == other.counts

    __hash__ = None  # type: ignore[assignment]  # mutable

    def __repr__(self) -> str:
        return f"LatencyTally({len(self)} latencies in {len(self.counts)} buckets)"

    def add(self, latency_s: float) -> None:
        self.add_bucket(bucket(latency_s))

    def add_bucket(self, b: int, count: int = 1) -> None:
        """:meth:`add` of ``count`` latencies whose bucket is known (a fixed link's, once for all)."""
        self.counts[b] = self.counts.get(b, 0) + count

    def merge(self, other: LatencyTally) -> None:
        for b, n in other.counts.items():
            self.counts[b] = self.counts.get(b, 0) + n

    def __len__(self) -> int:
        return sum(self.counts.values())

    def quantiles(self, qs: dict[str, float]) -> dict[str, float | None]:
        """Each named quantile (0..1) in seconds; None when nothing was delivered."""
        n = len(self)
        if n == 0:
            return dict.fromkeys(qs)
        keys = sorted(self.counts)
        ends = list(accumulate(self.counts[b] for b in keys))  # order statistics 0 .. ends[i] - 1 are in keys[i]

        def order(i: int) -> float:
            return value_s(keys[bisect_right(ends, i)])

        out: dict[str, float | None] = {}
        for name, q in qs.items():
            pos = q * (n - 1)
            lo, hi = int(pos), min(int(pos) + 1, n - 1)
            a, b = order(lo), order(hi)
            out[name] = a + (b - a) * (pos - lo)
        return out
