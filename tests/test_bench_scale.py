"""``swarm bench``'s scale figures (swarm.bench.scale) on small fleets: the
figures are there for every size, positive, and hang together."""

from __future__ import annotations

import pytest

from swarm.bench.scale import scale_figures


def test_scale_figures_hang_together() -> None:
    got = scale_figures(sizes=(2, 4), steps=6)
    assert set(got["scale_inproc_step_ms"]) == set(got["scale_cpu_per_agent_step_ms"]) == {"2", "4"}
    for n, ms in got["scale_inproc_step_ms"].items():
        assert ms > 0.0 and got["scale_cpu_per_agent_step_ms"][n] > 0.0
        assert got["scale_inproc_realtime_factor"][n] == pytest.approx(300.0 / ms)  # dt 0.3 s
    cpu = got["scale_cpu_per_agent_step_ms"]
    assert got["scale_cpu_per_agent_step_4_vs_2"] == pytest.approx(cpu["4"] / cpu["2"])


def test_the_cpu_ratio_is_between_the_issues_sizes_when_measured(monkeypatch: pytest.MonkeyPatch) -> None:
    """With a size beyond them (the bench's 128), the ratio keeps its key's
    sizes (the bench's 64 vs 4; here 3 vs 2, 4 also measured)."""
    from swarm.bench import scale

    monkeypatch.setattr(scale, "RATIO", (2, 3))
    got = scale.scale_figures(sizes=(2, 3, 4), steps=4)
    cpu = got["scale_cpu_per_agent_step_ms"]
    assert set(cpu) == {"2", "3", "4"}
    assert got["scale_cpu_per_agent_step_3_vs_2"] == pytest.approx(cpu["3"] / cpu["2"])
    assert "scale_cpu_per_agent_step_4_vs_2" not in got


def test_zenoh_scale_figures_come_from_real_runs() -> None:
    """Two small fleets as processes over Zenoh: each lockstep run's speed
    and start-up, the agents' memory, and a realtime run that keeps most of
    its ticks (bounds generous: this machine is shared)."""
    from swarm.bench.scale_zenoh import zenoh_scale_figures

    got = zenoh_scale_figures(sizes=(2, 3), lockstep_s=3.0, realtime_s=3.0, hosted=2)
    assert set(got["scale_zenoh_lockstep_realtime_factor"]) == set(got["scale_zenoh_startup_s"]) == {"2", "3"}
    for n in ("2", "3"):
        assert got["scale_zenoh_lockstep_realtime_factor"][n] > 0.0 and 0.0 < got["scale_zenoh_startup_s"][n] < 60.0
    assert got["scale_zenoh_lockstep_realtime_factor_hosted"] > 0.0 and 0.0 < got["scale_zenoh_startup_s_hosted"] < 60.0
    agent, total = got["scale_zenoh_agent_max_rss_mib"], got["scale_zenoh_total_max_rss_mib"]
    assert 20.0 < agent < 2000.0  # an interpreter with numpy and zenoh
    assert total > 3 * agent * 0.8  # 3 agent processes and the world
    hosted, hosted_total = got["scale_zenoh_agent_max_rss_mib_hosted"], got["scale_zenoh_total_max_rss_mib_hosted"]
    assert 20.0 < hosted and hosted_total < total  # 2 processes (2 + 1 agents) and the world: less than 4
    assert got["scale_realtime_ticks_due"] == 10 and 8 <= got["scale_realtime_ticks"] <= 10
    assert 0.0 <= got["scale_realtime_tick_lateness_p99_ms"] < 3000.0
    assert 0.0 < got["scale_realtime_radio_latency_p50_ms"] <= got["scale_realtime_radio_latency_p99_ms"]
    assert 0.0 <= got["scale_realtime_radio_wait_p50_ms"] <= got["scale_realtime_radio_wait_p99_ms"]
    assert got["scale_realtime_radio_netem_dropped"] == 0  # ideal links
    assert got["scale_realtime_radio_unheard"] == 0  # and the bus loses nothing: every put reached each peer's netem
