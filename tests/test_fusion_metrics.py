"""The fusion strategies side by side, with numbers: map disagreement between
the UAVs and error to the oracle (the fold of every observation)."""

from __future__ import annotations

import pytest

from swarm.config import loader as scn
from swarm.drivers.lockstep import run_inproc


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


@pytest.fixture(scope="module")
def lossy() -> dict[str, dict]:
    """Every strategy on the default mission with 30 % loss and 1-4 steps of delay."""
    net = ["network.loss=0.3", "network.delay_s=0.3", "network.jitter_s=0.9"]
    return {s: _metrics(s, *net) for s in ("none", "broadcast", "consensus", "replay")}


def test_replay_and_broadcast_hold_the_closest_maps_to_the_oracle_under_loss(lossy: dict) -> None:
    """A finding, not only a check: with the chapter's fast refill (P_unit =
    0.075 a step: a seen cell is unknown again within ~8 s), a record lost for
    good matters only briefly, so replay's exact fold is barely closer to the
    oracle than broadcast's apply-when-it-arrives; both are far closer than
    consensus or own observations only. (Measured at 150 s: none 0.0060,
    consensus 0.0048, broadcast 0.00092, replay 0.00095.)"""
    err = {s: m["map_oracle_error_mean"] for s, m in lossy.items()}
    assert err["replay"] < 1.2 * err["broadcast"]
    assert max(err["replay"], err["broadcast"]) < 0.3 * min(err["consensus"], err["none"])


def test_consensus_agrees_but_stays_away_from_the_oracle(lossy: dict) -> None:
    c, n = lossy["consensus"], lossy["none"]
    assert c["map_disagreement_mean"] < 0.5 * n["map_disagreement_mean"]  # agreement
    assert c["map_oracle_error_mean"] > 2 * lossy["replay"]["map_oracle_error_mean"]  # not the posterior


def test_bytes_by_kind_say_what_each_strategy_sends(lossy: dict) -> None:
    kinds = ("header", "own_records", "relayed_records", "digest", "map_cells")
    by = {s: {k: m[f"bytes_per_uav_step_{k}"] for k in kinds} for s, m in lossy.items()}
    assert by["none"]["own_records"] == by["none"]["relayed_records"] == by["none"]["map_cells"] == 0
    assert by["broadcast"]["own_records"] > 30 and by["broadcast"]["relayed_records"] == by["broadcast"]["digest"] == 0
    # replay relays what the loss took and carries its digest; consensus sends map cells
    assert by["replay"]["relayed_records"] > 10 and by["replay"]["digest"] > 5
    assert by["consensus"]["map_cells"] > 10 * by["consensus"]["own_records"] > 0
    for strategy, parts in by.items():
        assert all(v >= 0 for v in parts.values()) and 10 < parts["header"] < 60, (strategy, parts)
