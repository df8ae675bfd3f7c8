"""The pure radio-link model: for each message and receiver, deliver (after what latency) or drop (why).

Theory of operation. ``LinkModel.decide(sender, receiver, seq, t_s, size_bytes, distance_m)``
evaluates, in this order, and stops at the first drop:

1. **partition / outage** at the send time ``t_s`` (windows are ``[start_s, end_s)``): a
   partition separating the pair, or either radio down, drops with cause ``"partition"``.
2. **range**: with ``range_m > 0`` a distance above ``range_m`` drops (exactly ``range_m``
   delivers); with ``0 < range_soft_m < range_m`` a distance ``d`` past ``range_soft_m`` drops
   with probability ``(d - soft) / (range - soft)``.
3. **burst** (Gilbert-Elliott): the directed link's good/bad state steps once per message
   offered to the link, *whatever its fate* (the fading belongs to the channel), then the
   message is lost with the state's loss probability.
4. **loss**: independent loss with probability ``loss``.
5. **bandwidth**: the sender's token bucket tail-dropped the message.
6. **delivered** after ``delay_s + jitter + queueing``; with probability ``duplicate`` a
   second copy follows (same queueing, its own jitter draw).

Randomness. A decision hashes ``(seed, sender, receiver, seq)`` once with BLAKE2b (64-byte
digest) into eight 64-bit words, each a uniform in [0, 1) from its top 53 bits; a draw's
*purpose* is its word index (range, burst state, burst loss, loss, jitter, duplicate,
duplicate jitter). So a message meets the same fate in any process and any evaluation
order, with two inherently sequential exceptions:

a. the Gilbert-Elliott state of a directed link evolves message by message: one link's
   decisions come in increasing ``seq``; a smaller ``seq`` than the link's last raises
   ``ValueError``, an equal one returns the cached decision uncounted (idempotent).
b. the token bucket belongs to the sender (one transmission serves every receiver), keyed
   by ``(sender, bandwidth_Bps, queue_bytes)``: links sharing those share it, a link
   overriding them has its own. A message enters the queue at ``t_s`` and departs at
   ``max(t_s, last departure) + size / bandwidth_Bps``; if the backlog at arrival plus its
   size exceeds ``queue_bytes`` it is tail-dropped and does not enter. The bucket is charged
   once per ``(sender, seq)`` (cached for ``BUCKET_WINDOW`` messages), whatever the receivers'
   fates, except while the sender's radio is down. Models in separate processes (say, one
   per receiver) agree as long as each sees every message of the sender, in seq order.
"""

from __future__ import annotations

import hashlib
import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from statistics import NormalDist

from netem.latency import LatencyTally
from netem.latency import bucket as latency_bucket
from swarm.config.links import LinkParams, Outage, Partition
from swarm.config.vocab import CAUSES, Cause

BUCKET_WINDOW = 4096  # messages per sender bucket kept for late receivers of the same message
_WORDS = struct.Struct("<8Q").unpack
_TO_UNIT = 2.0**-53
_ZEROS = (0,) * 8
_NORMAL_INV = NormalDist().inv_cdf
_COUNTS = ("sent", "delivered", "duplicated", "bytes_sent")
_R_RANGE, _R_STATE, _R_BURST, _R_LOSS, _R_JITTER, _R_DUP, _R_DUP_JITTER = range(7)


@dataclass(frozen=True)
class NetemConfig:
    seed: int
    default: LinkParams = LinkParams()
    links: Mapping[tuple[str, str], LinkParams] = field(default_factory=dict)  # key: sorted pair
    partitions: tuple[Partition, ...] = ()
    outages: tuple[Outage, ...] = ()

    def __post_init__(self) -> None:
        for pair in self.links:
            if len(pair) != 2 or pair[0] >= pair[1]:
                raise ValueError(f"link keys are sorted pairs of distinct names, not {pair!r}")

    def params(self, sender: str, receiver: str) -> LinkParams:
        """The pair's override (either direction), else the default."""
        pair = (sender, receiver) if sender < receiver else (receiver, sender)
        return self.links.get(pair, self.default)

    @property
    def ideal(self) -> bool:
        """Every impairment off everywhere: the chapter's perfect links."""
        links_ideal = self.default.ideal and all(p.ideal for p in self.links.values())
        return links_ideal and not self.partitions and not self.outages


@dataclass(frozen=True)
class Decision:
    """One message's fate at one receiver; it arrives at ``t_s + latency_s`` (and the copy's)."""

    delivered: bool
    cause: Cause | None  # None when delivered, else one of CAUSES
    latency_s: float  # delay + jitter + queueing (0 when dropped)
    copies: int  # 0 when dropped, 1, or 2 when duplicated
    duplicate_latency_s: float = 0.0  # the second copy's latency when copies == 2


_DROPS = {c: Decision(False, c, 0.0, 0) for c in CAUSES}


def steps_for(latency_s: float, dt_s: float) -> int:
    """Lockstep delivery offset in whole steps, at least 1."""
    if not dt_s > 0:
        raise ValueError(f"dt_s must be > 0, not {dt_s}")
    return max(1, math.ceil(latency_s / dt_s - 1e-9))


LATENCY_QUANTILES = {"p50": 0.5, "p90": 0.9, "p99": 0.99, "max": 1.0}


def _latency_summary(latency: LatencyTally) -> dict[str, float | None]:
    """p50, p90, p99 and max in seconds (within 0.25 %: netem.latency); all None when nothing was delivered."""
    return latency.quantiles(LATENCY_QUANTILES)


@dataclass(slots=True)
class LinkTally:
    """Counts of one directed link."""

    sent: int = 0
    delivered: int = 0
    duplicated: int = 0
    bytes_sent: int = 0
    dropped: dict[str, int] = field(default_factory=lambda: dict.fromkeys(CAUSES, 0))
    latency: LatencyTally = field(default_factory=LatencyTally)  # of first copies, in bounded memory

    def record(self, decision: Decision, size_bytes: int) -> None:
        if decision.delivered:
            self.record_delivery(size_bytes, latency_bucket(decision.latency_s), decision.copies == 2)
        else:
            self.sent += 1
            self.bytes_sent += size_bytes
            self.dropped[decision.cause] += 1  # type: ignore[index]

    def record_delivery(self, size_bytes: int, bucket_index: int, duplicated: bool = False, count: int = 1) -> None:
        """:meth:`record` of ``count`` delivered messages of ``size_bytes`` in
        all whose latencies' bucket is known."""
        self.sent += count
        self.bytes_sent += size_bytes
        self.delivered += count
        self.duplicated += duplicated * count
        self.latency.add_bucket(bucket_index, count)

    def add(self, other: LinkTally) -> None:
        for key in _COUNTS:
            setattr(self, key, getattr(self, key) + getattr(other, key))
        for cause, n in other.dropped.items():
            self.dropped[cause] += n
        self.latency.merge(other.latency)

    def counts(self) -> dict[str, object]:
        return {**{k: getattr(self, k) for k in _COUNTS}, "dropped": dict(self.dropped)}


@dataclass
class LinkCounters:
    """Per directed link ``"sender->receiver"`` tallies."""

    links: dict[str, LinkTally] = field(default_factory=dict)

    def tally(self, sender: str, receiver: str) -> LinkTally:
        return self.links.setdefault(f"{sender}->{receiver}", LinkTally())

    def _total(self) -> LinkTally:
        total = LinkTally()
        for name in sorted(self.links):
            total.add(self.links[name])
        return total

    def totals(self) -> dict[str, object]:
        return self._total().counts()

    def as_dict(self) -> dict[str, object]:
        links = {n: {**t.counts(), "latency_s": _latency_summary(t.latency)} for n, t in sorted(self.links.items())}
        return {**self.totals(), "links": links, "latency_s": _latency_summary(self._total().latency)}

    @classmethod
    def merge(cls, *many: LinkCounters) -> LinkCounters:
        """What one model seeing every link would count (a link in several is summed)."""
        merged = cls()
        for counters in many:
            for name, t in counters.links.items():
                merged.links.setdefault(name, LinkTally()).add(t)
        return merged


@dataclass(slots=True)
class _Bucket:
    rate_Bps: float
    queue_bytes: float
    last_departure_s: float = -math.inf
    last_seq: int | None = None
    departures_s: dict[int, float | None] = field(default_factory=dict)  # seq -> departure, None = tail drop

    def charge(self, seq: int, t_s: float, size_bytes: int) -> float | None:
        if seq in self.departures_s:
            return self.departures_s[seq]
        if self.last_seq is not None and seq < self.last_seq:
            raise ValueError(f"bucket at seq {self.last_seq}: seq {seq} missed or older than {BUCKET_WINDOW}")
        backlog_B = max(0.0, (self.last_departure_s - t_s) * self.rate_Bps)
        departure_s: float | None = None
        if backlog_B + size_bytes <= self.queue_bytes:
            departure_s = max(t_s, self.last_departure_s) + size_bytes / self.rate_Bps
            self.last_departure_s = departure_s
        self.last_seq = seq
        self.departures_s[seq] = departure_s
        if len(self.departures_s) > 2 * BUCKET_WINDOW:  # keep the last BUCKET_WINDOW
            self.departures_s = {k: v for k, v in self.departures_s.items() if k > seq - BUCKET_WINDOW}
        return departure_s


@dataclass(slots=True)
class _Link:
    """A directed link's precomputed parameters and sequential state."""

    p: LinkParams
    key: bytes  # hash prefix (seed, sender, receiver)
    random: bool
    cuts: tuple[tuple[float, float], ...]  # partitions of the pair and the receiver's outages
    sender_down: tuple[tuple[float, float], ...]
    bucket: _Bucket | None
    tally: LinkTally
    fixed: Decision | None = None  # the delivery of a link without draws or bucket
    fixed_bucket: int = 0  # its latency's bucket (netem.latency), when fixed
    bad: bool = False
    last_seq: int | None = None
    last: Decision | None = None
    pending: int = 0  # fixed deliveries not yet in the tally (LinkModel.counters adds them)
    pending_bytes: int = 0

    def settle(self) -> None:
        """The pending fixed deliveries into the tally: what ``record_delivery``
        of each would have counted (counts add up in any order)."""
        if self.pending:
            self.tally.record_delivery(self.pending_bytes, self.fixed_bucket, count=self.pending)
            self.pending = self.pending_bytes = 0

    def words(self, seq: int) -> tuple[int, ...]:
        """Eight 64-bit words of BLAKE2b(seed, sender, receiver, seq): one per purpose."""
        return _WORDS(hashlib.blake2b(self.key + seq.to_bytes(8, "little", signed=True), digest_size=64).digest())

    def jitter_s(self, u: float) -> float:
        s, kind = self.p.jitter_s, self.p.jitter
        if kind == "uniform":
            return s * u
        if kind == "exponential":
            return -s * math.log1p(-u)
        return -s * _NORMAL_INV(0.5 * (1.0 - u))  # (1 - u) / 2 in (0, 0.5]: |N(0, s)|

    def step_burst(self, u: float) -> bool:
        self.bad = (u >= self.p.burst_leave) if self.bad else (u < self.p.burst_enter)
        return self.bad


def _u(word: int) -> float:
    """A uniform in [0, 1) from a word's top 53 bits."""
    return (word >> 11) * _TO_UNIT


def _down(config: NetemConfig, uav: str) -> tuple[tuple[float, float], ...]:
    return tuple((o.start_s, o.end_s) for o in config.outages if o.uav == uav)


def _within(windows: tuple[tuple[float, float], ...], t_s: float) -> bool:
    return any(start <= t_s < end for start, end in windows)


class LinkModel:
    """Decides every (message, receiver); counts every decision in ``counters``."""

    def __init__(self, config: NetemConfig) -> None:
        self.config = config
        self._counters = LinkCounters()
        self._links: dict[tuple[str, str], _Link] = {}
        self._buckets: dict[tuple[str, float, float], _Bucket] = {}

    def _link(self, sender: str, receiver: str) -> _Link:
        if "\x1f" in sender + receiver:
            raise ValueError("UAV names must not contain \\x1f")
        cfg, p = self.config, self.config.params(sender, receiver)
        parts = tuple((q.start_s, q.end_s) for q in cfg.partitions if q.separates(sender, receiver))
        bucket = None
        if p.bandwidth_Bps > 0:
            bucket_key = (sender, p.bandwidth_Bps, p.queue_bytes)
            bucket = self._buckets.setdefault(bucket_key, _Bucket(p.bandwidth_Bps, p.queue_bytes))
        key = f"netem\x1f{cfg.seed}\x1f{sender}\x1f{receiver}\x1f".encode()
        cuts, sender_down = parts + _down(cfg, receiver), _down(cfg, sender)
        fixed = None if p.random or bucket else Decision(True, None, p.delay_s, 1)
        link = _Link(p, key, p.random, cuts, sender_down, bucket, self._counters.tally(sender, receiver), fixed,
                     latency_bucket(p.delay_s))
        self._links[(sender, receiver)] = link
        return link

    def forget_receiver(self, receiver: str) -> None:
        """The receiver's process died: its links' state and tallies go with it
        (a restarted one starts them afresh, as a new process does)."""
        for sender, r in [k for k in self._links if k[1] == receiver]:
            del self._links[(sender, r)]
            self._counters.links.pop(f"{sender}->{r}", None)

    @property
    def counters(self) -> LinkCounters:
        """Every decision's counts (a fixed link's deliveries are counted when
        this is read: at 64 UAVs a step decides 4032 of them)."""
        for link in self._links.values():
            link.settle()
        return self._counters

    def decide(self, sender: str, receiver: str, seq: int, t_s: float, size_bytes: int, distance_m: float) -> Decision:
        link = self._links.get((sender, receiver)) or self._link(sender, receiver)
        if link.last_seq is not None and seq <= link.last_seq:
            if seq == link.last_seq:
                return link.last  # type: ignore[return-value]
            raise ValueError(f"{sender}->{receiver}: seq {seq} after {link.last_seq}")
        decision = self._evaluate(link, seq, t_s, size_bytes, distance_m)
        link.last_seq, link.last = seq, decision
        link.tally.record(decision, size_bytes)
        return decision

    def decide_many(self, sender: str, receivers: list[str], seq: int, t_s: float, size_bytes: int,
                    distances_m: list[float]) -> list[Decision]:
        """:meth:`decide` for each receiver in turn, with the same decisions
        and counts: a link that always delivers the same way (no draws, no
        bucket, no partition or outage, in range) is decided and counted
        inline, the others by :meth:`decide` (a broadcast reaches a swarm's
        every link: at 64 UAVs the calls cost more than the decisions)."""
        out: list[Decision] = []
        links = self._links
        for r, d in zip(receivers, distances_m):
            link = links.get((sender, r)) or self._link(sender, r)
            fixed, last = link.fixed, link.last_seq
            if (fixed is None or link.cuts or link.sender_down or (last is not None and seq <= last)
                    or not (link.p.range_m <= 0 or d <= link.p.range_m)):
                out.append(self.decide(sender, r, seq, t_s, size_bytes, d))
                continue
            link.last_seq, link.last = seq, fixed
            link.pending += 1
            link.pending_bytes += size_bytes
            out.append(fixed)
        return out

    def _evaluate(self, link: _Link, seq: int, t_s: float, size_bytes: int, distance_m: float) -> Decision:
        p = link.p
        w = link.words(seq) if link.random else _ZEROS
        sender_up = not (link.sender_down and _within(link.sender_down, t_s))
        departure_s: float | None = t_s
        if link.bucket is not None and sender_up:
            departure_s = link.bucket.charge(seq, t_s, size_bytes)
        bad = p.burst_enter > 0 and link.step_burst(_u(w[_R_STATE]))
        if not sender_up or (link.cuts and _within(link.cuts, t_s)):
            return _DROPS["partition"]
        if p.range_m > 0 and not self._in_range(p, distance_m, w[_R_RANGE]):
            return _DROPS["range"]
        if link.fixed is not None:
            return link.fixed
        if _u(w[_R_BURST]) < (p.burst_loss_bad if bad else p.burst_loss_good):
            return _DROPS["burst"]
        if _u(w[_R_LOSS]) < p.loss:
            return _DROPS["loss"]
        if departure_s is None:
            return _DROPS["bandwidth"]
        base_s = p.delay_s + (departure_s - t_s)
        latency_s = (base_s + link.jitter_s(_u(w[_R_JITTER]))) if p.jitter_s > 0 else base_s
        if p.duplicate > 0 and _u(w[_R_DUP]) < p.duplicate:
            return Decision(True, None, latency_s, 2, base_s + link.jitter_s(_u(w[_R_DUP_JITTER])))
        return Decision(True, None, latency_s, 1)

    @staticmethod
    def _in_range(p: LinkParams, distance_m: float, word: int) -> bool:
        if not distance_m <= p.range_m:  # NaN is out of range too
            return False
        if p.soft_range and distance_m > p.range_soft_m:
            return _u(word) >= (distance_m - p.range_soft_m) / (p.range_m - p.range_soft_m)
        return True
