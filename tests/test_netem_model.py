"""The pure link model: statistics against the configured distributions, boundaries, determinism."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from netem.model import (
    CAUSES,
    Decision,
    LinkCounters,
    LinkModel,
    NetemConfig,
    steps_for,
)
from netem.profiles import PROFILES
from swarm.config.links import LinkParams, Outage, Partition

Z999 = stats.norm.ppf(0.9995)  # two-sided 99.9 %


def binomial_ci(n: int, p: float, level: float = 0.999) -> tuple[float, float]:
    lo, hi = stats.binom.interval(level, n, p)
    return lo / n, hi / n


def one_link(params: LinkParams, n: int, dt_s: float = 0.1, size_bytes: int = 100,
             distance_m: float = 0.0, seed: int = 7) -> list[Decision]:
    model = LinkModel(NetemConfig(seed=seed, default=params))
    return [model.decide("uav-1", "uav-2", k, k * dt_s, size_bytes, distance_m) for k in range(n)]


def runs_of(flags: list[bool]) -> list[int]:
    """Lengths of the maximal runs of True."""
    runs, n = [], 0
    for f in flags:
        if f:
            n += 1
        elif n:
            runs.append(n)
            n = 0
    return runs + ([n] if n else [])


# --- losses ---------------------------------------------------------------------------------


def test_independent_loss_rate_is_in_the_binomial_interval() -> None:
    n = 20000
    decisions = one_link(LinkParams(loss=0.3), n)
    lo, hi = binomial_ci(n, 0.3)
    assert not lo <= 0.25 <= hi and not lo <= 0.35 <= hi  # the interval tells 0.3 from its neighbours
    lost = [d for d in decisions if not d.delivered]
    assert lo <= len(lost) / n <= hi
    assert {d.cause for d in lost} == {"loss"}


def test_gilbert_elliott_burst_length_and_stationary_loss() -> None:
    n, enter, leave = 40000, 0.05, 0.25
    decisions = one_link(LinkParams(burst_enter=enter, burst_leave=leave), n)
    lost = [not d.delivered for d in decisions]
    assert {d.cause for d in decisions if not d.delivered} == {"burst"}
    runs = runs_of(lost)
    # bursts are geometric with success probability leave: mean 1/leave, variance (1-leave)/leave^2
    half = Z999 * math.sqrt((1 - leave) / leave**2 / len(runs))
    assert abs(np.mean(runs) - 1 / leave) < half
    assert half < 1 / leave - 1 / (1 - enter / (enter + leave))  # independent loss would fail
    # the fraction of a two-state chain: variance pi(1-pi)(1+lam)/(1-lam)/n, lam = 1 - enter - leave
    pi, lam = enter / (enter + leave), 1 - enter - leave
    half = Z999 * math.sqrt(pi * (1 - pi) * (1 + lam) / (1 - lam) / n)
    assert abs(np.mean(lost) - pi) < half


def test_good_state_loss_applies_without_bursts() -> None:
    n = 20000
    decisions = one_link(LinkParams(burst_loss_good=0.1), n)
    lo, hi = binomial_ci(n, 0.1)
    assert lo <= sum(not d.delivered for d in decisions) / n <= hi


# --- delay ----------------------------------------------------------------------------------

JITTER_DISTS = {"uniform": stats.uniform(0, 0.05), "exponential": stats.expon(scale=0.05),
                "normal": stats.halfnorm(scale=0.05)}


@pytest.mark.parametrize("kind", sorted(JITTER_DISTS))
def test_jitter_matches_its_distribution(kind: str) -> None:
    n, dist = 5000, JITTER_DISTS[kind]
    decisions = one_link(LinkParams(delay_s=0.2, jitter_s=0.05, jitter=kind), n)
    jitter = np.array([d.latency_s for d in decisions]) - 0.2
    assert jitter.min() >= -1e-12
    for q in (0.1, 0.5, 0.9):
        x_q = dist.ppf(q)
        tol = 5 * math.sqrt(q * (1 - q) / n) / dist.pdf(x_q)  # five standard errors of a sample quantile
        assert abs(np.quantile(jitter, q) - x_q) < tol, (kind, q)
    assert stats.kstest(jitter, dist.cdf).pvalue > 0.001
    for other, wrong in JITTER_DISTS.items():  # and the test tells the distributions apart
        if other != kind:
            assert stats.kstest(jitter, wrong.cdf).pvalue < 1e-6


def test_latency_is_never_negative_and_delay_is_fixed_without_jitter() -> None:
    decisions = one_link(PROFILES["contested"], 3000, distance_m=650.0)
    assert all(d.latency_s >= 0.3 and d.duplicate_latency_s >= 0 for d in decisions if d.delivered)
    assert {d.latency_s for d in one_link(LinkParams(delay_s=0.25), 100)} == {0.25}


# --- range ----------------------------------------------------------------------------------


def test_hard_range_is_exact_at_the_boundary() -> None:
    model = LinkModel(NetemConfig(seed=1, default=LinkParams(range_m=500.0)))
    assert model.decide("a", "b", 0, 0.0, 10, 500.0).delivered
    beyond = model.decide("a", "b", 1, 0.1, 10, math.nextafter(500.0, math.inf))
    assert (beyond.delivered, beyond.cause) == (False, "range")
    assert model.decide("a", "b", 2, 0.2, 10, 1e9).cause == "range"
    assert model.decide("a", "b", 3, 0.3, 10, math.nan).cause == "range"
    assert one_link(LinkParams(), 10, distance_m=1e12)[-1].delivered  # range 0 is unlimited


def test_soft_range_falls_linearly() -> None:
    soft = LinkParams(range_m=900.0, range_soft_m=600.0)
    n = 10000
    for distance_m, p_deliver in ((750.0, 0.5), (825.0, 0.25)):
        decisions = one_link(soft, n, distance_m=distance_m)
        lo, hi = binomial_ci(n, p_deliver)
        assert lo <= sum(d.delivered for d in decisions) / n <= hi
        assert {d.cause for d in decisions if not d.delivered} == {"range"}
    assert all(d.delivered for d in one_link(soft, 2000, distance_m=600.0))
    assert not any(d.delivered for d in one_link(soft, 2000, distance_m=900.0))


# --- bandwidth ------------------------------------------------------------------------------


def test_departures_never_exceed_the_rate() -> None:
    rate_Bps, size = 5000.0, 1000
    decisions = one_link(LinkParams(bandwidth_Bps=rate_Bps, queue_bytes=8000.0), 600, size_bytes=size)
    departures = np.sort([k * 0.1 + d.latency_s for k, d in enumerate(decisions) if d.delivered])
    for w in (0.05, 0.2, 0.5, 1.0, 3.0):
        in_window = np.searchsorted(departures, departures + w + 1e-9, side="right") - np.arange(len(departures))
        assert (in_window * size).max() <= rate_Bps * w + size + 1e-6
    span_s = departures[-1] - departures[0]
    assert abs(len(departures) * size / span_s - rate_Bps) < 0.02 * rate_Bps  # saturated: at capacity


def test_queueing_grows_with_load_and_the_tail_drops() -> None:
    def run(size_bytes: int) -> tuple[list[Decision], LinkCounters]:
        model = LinkModel(NetemConfig(seed=3, default=LinkParams(bandwidth_Bps=5000.0, queue_bytes=8000.0)))
        return [model.decide("a", "b", k, k * 0.1, size_bytes, 0.0) for k in range(500)], model.counters

    light, light_counts = run(200)  # 2000 B/s offered
    heavy, heavy_counts = run(1200)  # 12000 B/s offered
    assert all(d.delivered for d in light) and light_counts.totals()["dropped"]["bandwidth"] == 0
    assert all(d.latency_s == pytest.approx(200 / 5000.0) for d in light)
    heavy_ok = [d.latency_s for d in heavy if d.delivered]
    assert np.mean(heavy_ok) > np.mean([d.latency_s for d in light])
    assert max(heavy_ok) <= 8000.0 / 5000.0 + 1e-9  # never more than a full queue
    drops = sum(d.cause == "bandwidth" for d in heavy)
    assert drops > 0 and heavy_counts.totals()["dropped"]["bandwidth"] == drops
    assert abs(drops / 500 - (1 - 5000 / 12000)) < 0.05  # what exceeds capacity is dropped


def test_the_bucket_belongs_to_the_sender() -> None:
    params = LinkParams(bandwidth_Bps=1000.0, queue_bytes=3000.0)  # 4000 B/s offered below
    cfg = NetemConfig(seed=5, default=params, outages=(Outage(2.0, 6.0, "a"),))
    model, seen_by_c = LinkModel(cfg), []
    for k in range(80):
        fates = {r: model.decide("a", r, k, k * 0.1, 400, 0.0) for r in ("b", "c", "d")}
        assert len(set(fates.values())) == 1  # one transmission: one queue fate for every receiver
        seen_by_c.append(fates["c"])
    alone = LinkModel(cfg)  # c's own model, seeing only its link, charges the bucket the same
    mine = [alone.decide("a", "c", k, k * 0.1, 400, 0.0) for k in range(80)]
    assert mine == seen_by_c
    assert {d.cause for d in mine} == {None, "bandwidth", "partition"}
    # while a's radio is down it transmits nothing: the queue drains, the next message waits less
    assert max(d.latency_s for d in mine[:20]) > 2.5 and mine[60].latency_s == pytest.approx(0.4)
    late = LinkModel(cfg)  # a receiver that first hears a at seq 15 finds a's queue as loaded as b does
    for k in range(20):
        b_fate = late.decide("a", "b", k, k * 0.1, 400, 0.0)
        assert k < 15 or late.decide("a", "e", k, k * 0.1, 400, 0.0) == b_fate
    assert late.counters.links["a->e"].latency.quantiles({"min": 0.0})["min"] > 2.0


# --- partitions and outages -----------------------------------------------------------------


def test_partition_separates_the_sides_during_the_window() -> None:
    part = Partition(10.0, 20.0, frozenset({"u1", "u4"}), frozenset({"u2", "u3"}))
    model = LinkModel(NetemConfig(seed=2, default=LinkParams(), partitions=(part,)))
    for k, t_s in enumerate(np.arange(0.0, 30.0, 0.5)):
        for s, r in (("u1", "u2"), ("u3", "u4"), ("u2", "u1"), ("u1", "u4"), ("u2", "u3")):
            d = model.decide(s, r, k, float(t_s), 10, 0.0)
            across = {s, r} not in ({"u1", "u4"}, {"u2", "u3"})
            if across and 10.0 <= t_s < 20.0:
                assert (d.delivered, d.cause) == (False, "partition")
            else:
                assert d.delivered


def test_outage_silences_the_uav_both_ways() -> None:
    model = LinkModel(NetemConfig(seed=2, default=LinkParams(), outages=(Outage(5.0, 8.0, "u2"),)))
    for k, t_s in enumerate(np.arange(0.0, 12.0, 0.25)):
        down = 5.0 <= t_s < 8.0
        for s, r in (("u1", "u2"), ("u2", "u1"), ("u3", "u2"), ("u1", "u3")):
            d = model.decide(s, r, k, float(t_s), 10, 0.0)
            assert d.delivered == (not down or "u2" not in (s, r))
            assert d.delivered or d.cause == "partition"


# --- duplication ----------------------------------------------------------------------------


def test_duplicates_are_drawn_and_counted() -> None:
    n = 10000
    model = LinkModel(NetemConfig(seed=4, default=LinkParams(duplicate=0.2, jitter_s=0.1)))
    decisions = [model.decide("a", "b", k, k * 0.1, 50, 0.0) for k in range(n)]
    twice = [d for d in decisions if d.copies == 2]
    lo, hi = binomial_ci(n, 0.2)
    assert lo <= len(twice) / n <= hi
    assert {d.copies for d in decisions} == {1, 2}
    assert model.counters.totals()["duplicated"] == len(twice) == model.counters.as_dict()["duplicated"]
    assert sum(d.latency_s != d.duplicate_latency_s for d in twice) == len(twice)  # own jitter draws


# --- determinism ----------------------------------------------------------------------------

UAVS = ("uav-1", "uav-2", "uav-3")
MIXED = LinkParams(range_m=900.0, range_soft_m=500.0, loss=0.1, burst_enter=0.1, burst_leave=0.3,
                   delay_s=0.2, jitter_s=0.2, jitter="normal", duplicate=0.1, bandwidth_Bps=3000.0,
                   queue_bytes=4000.0)
MIXED_CFG = NetemConfig(seed=11, default=MIXED, links={("uav-1", "uav-3"): PROFILES["contested"]},
                        partitions=(Partition(3.0, 6.0, frozenset({"uav-1"}), frozenset({"uav-2"})),),
                        outages=(Outage(8.0, 9.0, "uav-3"),))
N_SEQ = 150


def message(s: str, r: str, k: int) -> tuple[str, str, int, float, int, float]:
    distance_m = 400.0 + 500.0 * abs(math.sin(k * 0.37 + UAVS.index(s) + UAVS.index(r)))
    return s, r, k, k * 0.1, 400 + 7 * (k % 5), distance_m


def test_two_models_make_the_same_decisions() -> None:
    calls = [message(s, r, k) for k in range(N_SEQ) for s in UAVS for r in UAVS if s != r]
    one, two = LinkModel(MIXED_CFG), LinkModel(MIXED_CFG)
    assert [one.decide(*c) for c in calls] == [two.decide(*c) for c in calls]
    assert one.counters == two.counters


def test_decisions_do_not_depend_on_evaluation_order_or_process() -> None:
    single = LinkModel(MIXED_CFG)
    reference = {}
    for k in range(N_SEQ):
        for s in UAVS:
            for r in UAVS:
                if s != r:
                    reference[(s, r, k)] = single.decide(*message(s, r, k))
    causes = {d.cause for d in reference.values()}
    assert set(CAUSES) | {None} == causes  # the scenario exercises every cause
    rng = np.random.default_rng(0)
    for trial in range(3):
        receivers = {r: LinkModel(MIXED_CFG) for r in UAVS}  # one per process, own incoming links only
        cursor = {(s, r): 0 for s in UAVS for r in UAVS if s != r}
        while cursor:  # a random interleaving of links, each in seq order
            links = sorted(cursor)
            s, r = links[rng.integers(len(links))]
            k = cursor[(s, r)]
            assert receivers[r].decide(*message(s, r, k)) == reference[(s, r, k)], (trial, s, r, k)
            cursor[(s, r)] = k + 1
            if k + 1 == N_SEQ:
                del cursor[(s, r)]
        merged = LinkCounters.merge(*(m.counters for m in receivers.values()))
        assert merged == single.counters
        assert merged.as_dict() == single.counters.as_dict()


def test_a_different_seed_gives_different_decisions() -> None:
    a = one_link(PROFILES["lossy"], 500, seed=1)
    b = one_link(PROFILES["lossy"], 500, seed=2)
    assert sum(x != y for x, y in zip(a, b, strict=True)) > 250


def test_decide_is_idempotent_and_seq_ordered() -> None:
    model = LinkModel(MIXED_CFG)
    first = model.decide(*message("uav-1", "uav-2", 5))
    assert model.decide(*message("uav-1", "uav-2", 5)) == first
    assert model.counters.totals()["sent"] == 1
    model.decide(*message("uav-1", "uav-2", 6))
    with pytest.raises(ValueError, match=r"uav-1->uav-2: seq 4 after 6"):
        model.decide(*message("uav-1", "uav-2", 4))
    # a new link (uav-4 is not in UAVS: message() cannot place it) shares uav-1's bucket, which has moved past seq 4
    _, _, seq, t_s, size_bytes, distance_m = message("uav-1", "uav-2", 4)
    with pytest.raises(ValueError, match=r"bucket at seq 6: seq 4 missed or older than"):
        model.decide("uav-1", "uav-4", seq, t_s, size_bytes, distance_m)
    assert model.counters.totals()["sent"] == 2


# --- configuration, counters, steps ---------------------------------------------------------


def test_ideal_links_deliver_everything_at_once() -> None:
    cfg = NetemConfig(seed=0, default=PROFILES["ideal"])
    assert cfg.ideal and not NetemConfig(seed=0, default=PROFILES["lossy"]).ideal
    assert not NetemConfig(seed=0, default=LinkParams(), outages=(Outage(0, 1, "a"),)).ideal
    assert all(d == Decision(True, None, 0.0, 1) for d in one_link(LinkParams(), 1000, distance_m=1e6))
    assert steps_for(0.0, 0.3) == 1 and steps_for(0.31, 0.3) == 2 and steps_for(0.3, 0.3) == 1
    assert steps_for(0.6, 0.3) == 2 and steps_for(0.9000001, 0.3) == 4


def test_link_overrides_apply_to_both_directions() -> None:
    cfg = NetemConfig(seed=0, default=LinkParams(), links={("a", "b"): PROFILES["lossy"]})
    assert cfg.params("a", "b") is cfg.params("b", "a") is PROFILES["lossy"]
    assert cfg.params("a", "c") == LinkParams() and not cfg.ideal
    with pytest.raises(ValueError, match=r"link keys are sorted pairs of distinct names, not \('b', 'a'\)"):
        NetemConfig(seed=0, default=LinkParams(), links={("b", "a"): LinkParams()})
    with pytest.raises(ValueError, match=r"probabilities in \[0, 1\], .*\bloss=1\.5\b"):
        LinkParams(loss=1.5)
    with pytest.raises(ValueError, match=r"jitter in \(.*\): .*\bjitter='pareto'"):
        LinkParams(jitter="pareto")


def test_counters_are_json_ready_with_every_cause() -> None:
    model = LinkModel(NetemConfig(seed=0, default=LinkParams(loss=1.0)))
    model.decide("uav-1", "uav-2", 0, 0.0, 120, 0.0)
    out = json.loads(json.dumps(model.counters.as_dict()))
    assert out["sent"] == 1 and out["bytes_sent"] == 120 and out["delivered"] == 0
    assert out["dropped"] == {c: int(c == "loss") for c in CAUSES}
    assert out["latency_s"] == {"p50": None, "p90": None, "p99": None, "max": None}
    assert set(out["links"]["uav-1->uav-2"]) == {"sent", "delivered", "duplicated", "bytes_sent", "dropped",
                                                  "latency_s"}
    lossy = LinkModel(NetemConfig(seed=0, default=LinkParams(delay_s=0.1, jitter_s=0.1)))
    lat = [lossy.decide("a", "b", k, 0.0, 1, 0.0).latency_s for k in range(1001)]
    summary = lossy.counters.as_dict()["latency_s"]
    assert summary["p50"] == pytest.approx(np.quantile(lat, 0.5), rel=0.0025)  # netem.latency's buckets
    assert summary["max"] == pytest.approx(max(lat), rel=0.0025)
    assert summary["p99"] == pytest.approx(np.quantile(lat, 0.99), rel=0.0025)


def test_decide_many_gives_the_decisions_and_counts_of_decide_one_by_one() -> None:
    """The broadcast path (fixed links inline and counted when read, the
    rest through decide) on a mix: fixed links in and out of a hard range, a lossy pair, a bandwidth
    cap, a partition and an outage; a repeated seq too."""
    names = [f"u{i}" for i in range(1, 7)]
    cfg = NetemConfig(
        seed=3,
        default=LinkParams(range_m=500.0, delay_s=0.05),
        links={("u1", "u2"): LinkParams(loss=0.4), ("u3", "u4"): LinkParams(bandwidth_Bps=2000.0)},
        partitions=(Partition(1.0, 2.0, frozenset({"u5"}), frozenset({"u1", "u2", "u3"})),),
        outages=(Outage(2.5, 3.0, "u6"),),
    )
    one, many = LinkModel(cfg), LinkModel(cfg)
    rng = np.random.default_rng(4)
    for seq in [*range(40), 39]:
        t_s = 0.1 * seq
        for sender in names:
            to = [r for r in names if r != sender]
            dist = [float(x) for x in rng.uniform(0.0, 800.0, len(to))]
            want = [one.decide(sender, r, seq, t_s, 300, d) for r, d in zip(to, dist)]
            assert many.decide_many(sender, to, seq, t_s, 300, dist) == want
        if seq == 20:  # read midway (a fixed link's deliveries are counted when read), then counted on
            assert many.counters.as_dict() == one.counters.as_dict()
    assert many.counters.as_dict() == one.counters.as_dict()
    got = one.counters.as_dict()
    assert got["dropped"]["range"] > 0 and got["dropped"]["loss"] > 0 and got["dropped"]["partition"] > 0
    assert got["delivered"] > 0
