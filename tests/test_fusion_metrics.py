"""The fusion strategies side by side, with numbers: map disagreement between
the UAVs and error to the oracle (the fold of every observation)."""

from __future__ import annotations

import pytest

from swarm import scenario as scn
from swarm.lockstep import run_inproc


def _metrics(strategy: str, *overrides: str) -> dict:
    sc = scn.load(None, ["mission.duration_s=150", f"fusion.strategy={strategy}", *overrides])
    return run_inproc(sc).summary()["metrics"]


@pytest.fixture(scope="module")
def table() -> dict[tuple[str, float], dict]:
    return {(s, loss): _metrics(s, f"network.loss={loss}") for s in ("none", "broadcast") for loss in (0.0, 0.5)}


def test_own_observations_only_disagree_far_more_than_broadcast(table: dict) -> None:
    assert table[("none", 0.0)]["map_disagreement_mean"] > 5 * table[("broadcast", 0.0)]["map_disagreement_mean"]
    assert table[("none", 0.0)]["map_oracle_error_mean"] > 5 * table[("broadcast", 0.0)]["map_oracle_error_mean"]


def test_broadcast_diverges_under_loss(table: dict) -> None:
    perfect, lossy = table[("broadcast", 0.0)], table[("broadcast", 0.5)]
    assert lossy["map_disagreement_mean"] > 1.5 * perfect["map_disagreement_mean"]
    assert lossy["map_oracle_error_mean"] > 1.5 * perfect["map_oracle_error_mean"]


def test_broadcast_over_perfect_links_is_close_to_the_oracle_but_not_on_it(table: dict) -> None:
    """Peers' records arrive a step late and are applied after the receiver's
    own: the maps differ from the oracle's a little, never by much."""
    m = table[("broadcast", 0.0)]
    assert 0.0 < m["map_oracle_error_mean"] < 0.002


def test_own_only_maps_gain_nothing_from_good_links(table: dict) -> None:
    """Loss changes only the peers' poses a UAV knows (so its path), not what
    its map is made of."""
    a, b = table[("none", 0.0)]["map_oracle_error_mean"], table[("none", 0.5)]["map_oracle_error_mean"]
    assert 1 / 1.5 < a / b < 1.5


def test_bytes_per_uav_step_are_counted(table: dict) -> None:
    assert table[("none", 0.0)]["bytes_per_uav_step_median"] < table[("broadcast", 0.0)]["bytes_per_uav_step_median"]
    assert 50 < table[("broadcast", 0.0)]["bytes_per_uav_step_median"] < 400
