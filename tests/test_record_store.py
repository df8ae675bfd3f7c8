"""``replay``'s record store: what a restart's floor counts as held
(``adopt``) is told apart from what was really received (``got``)."""

from __future__ import annotations

import numpy as np

from agents.fusion.store import RecordStore
from swarm.protocol.records import Digest, Gimbal, Pose, own_record


def _rec(origin: str, seq: int):  # type: ignore[no-untyped-def]
    return own_record(origin, seq, Pose(100.0, 100.0, 200.0, 0.0), Gimbal(0.0, 0.5), np.zeros((0, 2)), seq)


def test_a_floor_counts_the_gaps_between_what_was_received_as_adopted() -> None:
    store = RecordStore()
    for seq in (3, 4, 9, 15):
        store.put(_rec("uav-1", seq))  # received before the floor, above a watermark of -1
    store.adopt(Digest(("uav-1",), np.array([12], dtype=np.int64)))  # a peer holds 0..12
    assert store.adopted["uav-1"] == [(0, 2), (5, 8), (10, 12)]
    assert store.got()["uav-1"] == [(3, 4), (9, 9), (15, 15)]
    store.put(_rec("uav-1", 13))
    store.adopt(Digest(("uav-1",), np.array([20], dtype=np.int64)))  # the watermark is 13 now: 14..20 less 15
    assert store.adopted["uav-1"][3:] == [(14, 14), (16, 20)]
    assert store.got()["uav-1"] == [(3, 4), (9, 9), (13, 13), (15, 15)]
