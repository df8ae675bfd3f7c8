"""``swarm bench``'s search figures (swarm.bench.search) on a tiny subset:
the figures hang together (a mean of capped times, shares of cases), and
two variants that resolve to one scenario share its run."""

from __future__ import annotations

import pytest

from swarm.bench import search
from swarm.config.vocab import SEARCHES


def test_search_quality_reports_capped_means_and_shares() -> None:
    seeds, horizon_s = range(1, 3), 90.0
    got = search.search_quality(workers=2, seeds=seeds, horizon_s=horizon_s)
    assert set(got["time_to_find_all_mean_s"]) == set(got["found_all_within_600_s"]) == set(SEARCHES)
    assert 0.0 < got["search_time_chapter_mean_s"] <= got["search_time_chapter_max_s"] <= horizon_s
    assert got["search_time_chapter_done"] in (0.0, 0.5, 1.0)
    for name in SEARCHES:
        mean, share = got["time_to_find_all_mean_s"][name], got["found_all_within_600_s"][name]
        assert share in (0.0, 0.5, 1.0) and 0.0 < mean <= horizon_s
        assert (mean == horizon_s) == (share == 0.0)  # a case not done counts as the horizon


def test_variants_of_one_scenario_share_a_run(monkeypatch: pytest.MonkeyPatch) -> None:
    variants = {"a": ["guidance.search=lawnmower"], "b": ["guidance.search=lawnmower"]}
    got = search._summaries(variants, range(1, 2), 30.0, workers=1)
    assert len(got["a"]) == len(got["b"]) == 1 and got["a"][0] == got["b"][0]
