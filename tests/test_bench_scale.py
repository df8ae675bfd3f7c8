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
