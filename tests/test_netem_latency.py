"""A link's latencies in bounded memory (netem/latency.py): quantiles within
a quarter of a per cent of the exact ones, zero kept exact, at most a few
thousand buckets whatever the number of messages, merges that add up."""

from __future__ import annotations

import numpy as np
import pytest

from netem.latency import RATIO, LatencyTally

QS = {"p50": 0.5, "p90": 0.9, "p99": 0.99, "max": 1.0, "min": 0.0}


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_quantiles_are_within_the_buckets_resolution(seed: int) -> None:
    rng = np.random.default_rng(seed)
    xs = np.concatenate([rng.uniform(0.05, 0.25, 5000), rng.exponential(2.0, 500) + 0.3])  # jitter, then queueing
    tally = LatencyTally()
    for x in xs:
        tally.add(float(x))
    got = tally.quantiles(QS)
    for name, q in QS.items():
        exact = float(np.quantile(xs, q))
        assert got[name] == pytest.approx(exact, rel=(RATIO - 1) / 2 + 1e-9), name
    # a wrong bucketing (say, a ratio of 1.05) would be off by more than 0.25 % somewhere
    assert len(tally) == len(xs)


def test_zero_is_exact_and_nothing_is_none() -> None:
    tally = LatencyTally()
    assert tally.quantiles({"p50": 0.5}) == {"p50": None}
    for _ in range(10):
        tally.add(0.0)
    assert tally.quantiles(QS) == dict.fromkeys(QS, 0.0)


def test_a_million_latencies_take_a_few_thousand_buckets() -> None:
    rng = np.random.default_rng(4)
    tally = LatencyTally()
    for x in rng.uniform(0.0, 60.0, 1_000_000) ** 2:  # 0 to an hour
        tally.add(float(x))
    assert len(tally) == 1_000_000 and len(tally.counts) < 4000


def test_merged_tallies_count_as_one() -> None:
    rng = np.random.default_rng(5)
    xs = rng.uniform(0.0, 3.0, 3000)
    one, a, b = LatencyTally(), LatencyTally(), LatencyTally()
    for i, x in enumerate(xs):
        one.add(float(x))
        (a if i % 3 else b).add(float(x))
    a.merge(b)
    assert a.counts == one.counts and a.quantiles(QS) == one.quantiles(QS)
