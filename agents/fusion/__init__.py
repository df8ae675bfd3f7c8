"""Fusion strategies: how a UAV's map and tracks come from what it saw and heard.

Every strategy is pure and implements :class:`agents.fusion.base.Fusion`;
the scenario's ``[fusion] strategy`` picks one (DESIGN.md section 4).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from agents.belief import BeliefModel
    from agents.fusion.base import Fusion
    from swarm.scenario import Scenario

STRATEGIES = ("none", "broadcast", "consensus", "replay")


def make_fusion(sc: "Scenario", uav_id: str, model: "BeliefModel") -> "Fusion":
    """The scenario's strategy for one UAV."""
    from agents.fusion.base import Broadcast, OwnOnly

    f, ids = sc.fusion, [u.id for u in sc.uavs]
    if f.strategy == "none":
        return OwnOnly(model, uav_id)
    if f.strategy == "broadcast":
        return Broadcast(model, uav_id)
    if f.strategy == "consensus":
        from agents.fusion.consensus import Consensus

        return Consensus(model, uav_id, ids, cells=f.consensus_cells, full_every=f.consensus_full_every)
    from agents.fusion.replay import Replay

    return Replay(model, uav_id, ids, budget_bytes=f.budget_bytes_per_step)
