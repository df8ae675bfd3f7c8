"""Fusion strategies: how a UAV's map and tracks come from what it saw and heard.

Every strategy is pure and implements :class:`agents.fusion.base.Fusion`;
the scenario's ``[fusion] strategy`` picks one (DESIGN.md section 4). The
names are the scenario vocabulary's (``swarm.config.vocab.Strategy``):
:data:`FACTORIES` has one entry per name (``tests/test_vocab.py``).
"""

from __future__ import annotations

from collections.abc import Callable

from agents.belief import BeliefModel
from agents.fusion.base import Broadcast, Fusion, OwnOnly
from agents.fusion.consensus import Consensus
from agents.fusion.replay import Replay
from swarm.config.types import Scenario
from swarm.config.vocab import Strategy

Factory = Callable[[Scenario, str, BeliefModel], Fusion]


def _consensus(sc: Scenario, uav_id: str, model: BeliefModel) -> Fusion:
    ids = [u.id for u in sc.uavs]
    return Consensus(model, uav_id, ids, cells=sc.fusion.consensus_cells, full_every=sc.fusion.consensus_full_every)


def _replay(sc: Scenario, uav_id: str, model: BeliefModel) -> Fusion:
    return Replay(model, uav_id, [u.id for u in sc.uavs], budget_bytes=sc.fusion.budget_bytes_per_step)


FACTORIES: dict[Strategy, Factory] = {
    "none": lambda sc, uav_id, model: OwnOnly(model, uav_id),
    "broadcast": lambda sc, uav_id, model: Broadcast(model, uav_id),
    "consensus": _consensus,
    "replay": _replay,
}


def make_fusion(sc: Scenario, uav_id: str, model: BeliefModel) -> Fusion:
    """The scenario's strategy for one UAV."""
    return FACTORIES[sc.fusion.strategy](sc, uav_id, model)
