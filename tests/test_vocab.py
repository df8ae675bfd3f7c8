"""The scenario's vocabulary (swarm.config.vocab) and the implementations'
tables name the same things: a name added on one side only fails here."""

from __future__ import annotations

import math

import pytest

from agents.belief import BeliefModel
from agents.fusion import FACTORIES, make_fusion
from netem.model import LinkCounters, LinkModel, NetemConfig
from netem.profiles import PROFILES
from swarm.config import loader, vocab
from swarm.config.links import LINK_KEYS, LinkParams
from swarm.config.schema import SCHEMA
from swarm.sweep.jobs import DEFAULT_EXECUTE


def test_every_strategy_has_a_factory_and_each_makes_its_own() -> None:
    assert tuple(FACTORIES) == vocab.STRATEGIES
    sc = loader.load(None)
    model = BeliefModel.from_scenario(sc)
    for name in vocab.STRATEGIES:
        fusion = make_fusion(loader.with_overrides(sc, f"fusion.strategy={name}"), "uav-1", model)
        assert fusion.name == name


def test_every_profile_is_defined_and_the_schema_offers_exactly_those() -> None:
    assert tuple(PROFILES) == vocab.PROFILES
    assert SCHEMA["network.profile"].choices == vocab.PROFILES


@pytest.mark.parametrize("jitter", vocab.JITTERS)
def test_every_jitter_draws_a_finite_positive_delay(jitter: str) -> None:
    model = LinkModel(NetemConfig(seed=1, default=LinkParams(jitter_s=0.2, jitter=jitter)))  # type: ignore[arg-type]
    extra = [model.decide("a", "b", seq, 0.0, 100, 0.0).latency_s for seq in range(200)]
    assert all(math.isfinite(x) and x >= 0 for x in extra) and max(extra) > 0


def test_an_unknown_jitter_is_refused() -> None:
    with pytest.raises(ValueError, match="jitter"):
        LinkParams(jitter="gamma")  # type: ignore[arg-type]


def test_every_cause_is_counted() -> None:
    assert tuple(LinkCounters().tally("a", "b").dropped) == vocab.CAUSES


def test_every_runner_has_an_executor() -> None:
    assert tuple(DEFAULT_EXECUTE) == vocab.RUNNERS


def test_the_link_keys_of_the_schema_are_the_link_parameters() -> None:
    for table in ("network", "network.links[]"):
        keys = {k.removeprefix(table + ".") for k in SCHEMA if k.startswith(table + ".") and "[" not in k[len(table):]}
        assert set(LINK_KEYS) <= keys, table
    assert set(LINK_KEYS) == {f for f in LinkParams.__dataclass_fields__}
