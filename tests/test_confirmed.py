"""The realtime world's check of the agents' maps (swarm/drivers/runtime/
confirmed.py): a map that is the fold of the records its agent got passes,
one that is not fails, and past MAX_RECORDS nothing more is kept."""

from __future__ import annotations

import numpy as np
import pytest

from agents.belief import BeliefModel
from agents.fusion.replay import fold
from swarm.config import loader as scn
from swarm.drivers.runtime import confirmed as cf
from swarm.protocol.messages import FinalMessage
from swarm.protocol.records import Gimbal, Pose
from swarm.world.model import UavObservation


def _feed(c: cf.Confirmed, steps: int) -> None:
    for k in range(steps):
        obs = {u: UavObservation(k, Pose(300.0 + 20 * k, 400.0 + 100 * i, 200.0, 0.0), Gimbal(0.0, 0.6),
                                 np.zeros((0, 2)), ()) for i, u in enumerate(("uav-1", "uav-2"))}
        c.gave(k, obs)
        for u in obs:
            c.commanded(u, k, k)


def test_the_fold_of_what_it_got_passes_and_another_map_fails() -> None:
    model = BeliefModel.from_scenario(scn.load(None))
    c = cf.Confirmed(model)
    _feed(c, 10)
    got = {"uav-1": [(0, 9)], "uav-2": [(0, 9)]}
    right = fold(model, list(c.records.values()), 9).q
    finals = {"uav-1": FinalMessage("uav-1", 9, right, {}, {}, held=got),
              "uav-2": FinalMessage("uav-2", 9, np.full_like(right, 0.5), {}, {}, held=got)}
    out = c.check(finals)
    assert out["uav-1"]["equals_fold_of_held"] is True and out["uav-1"]["records"] == 20
    assert out["uav-2"]["equals_fold_of_held"] is False


def test_past_the_limit_nothing_more_is_kept(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cf, "MAX_RECORDS", 11)
    c = cf.Confirmed(BeliefModel.from_scenario(scn.load(None)))
    _feed(c, 10)  # 20 records
    assert c.overflowed and c.records == {} and c.given == {}
    _feed(c, 3)
    assert c.records == {} and c.check({}) == {}
