"""The agent's brain and belief as sans-IO step machines."""

from __future__ import annotations

import math

import numpy as np

from agents.belief import Belief, BeliefModel
from agents.brain import AgentBrain
from swarm.config import loader as scn
from swarm.protocol.records import Gimbal, ObsRecord, Pose, RadioBundle

SC = scn.load(None)
DOWN = Gimbal(0.0, 0.0)


def _pose(x: float, y: float, heading: float = 0.0) -> Pose:
    return Pose(x, y, 150.0, heading)


def test_a_detection_turns_the_uav_to_tracking_and_a_lost_track_back_to_search() -> None:
    brain = AgentBrain(SC, "uav-1")
    target = np.array([[620.0, 760.0]])
    modes = []
    for k in range(3):
        cmd, _ = brain.step(k, _pose(620.0, 760.0), DOWN, target, [])
        modes.append(brain.mode)
    assert modes[0] == "global_search" and modes[-1] == "target_tracking"  # 2 hits confirm
    assert len(brain.confirmed_tracks()) == 1
    k = 3
    while brain.mode == "target_tracking" and k < 400:
        brain.step(k, _pose(620.0, 760.0), DOWN, np.zeros((0, 2)), [])
        k += 1
    assert brain.mode == "global_search"
    assert brain.confirmed_tracks() == []
    assert [tid for _, tid in brain.lost] == ["uav-1:0:0"]
    # lost when the position sigma passed 60 m: well after the last detection
    assert 30 < brain.lost[0][0] < 400


def test_tracking_points_the_gimbal_at_the_target() -> None:
    brain = AgentBrain(SC, "uav-1")
    target = np.array([[800.0, 760.0]])  # 180 m ahead of the UAV
    for k in range(3):
        cmd, _ = brain.step(k, _pose(620.0, 760.0), DOWN, target, [])
    assert brain.mode == "target_tracking"
    assert abs(cmd.pan_rad) < 0.05  # straight ahead
    assert math.tan(cmd.tilt_rad) * 150.0 == __import__("pytest").approx(180.0, abs=15.0)


def test_peer_records_update_the_map_like_own_ones() -> None:
    model = BeliefModel.from_scenario(SC)
    rec = ObsRecord("uav-2", 0, 0, _pose(1500.0, 700.0), DOWN, np.zeros((0, 2)))
    own = Belief.initial(model)
    own.apply(model, rec)
    seen = own.q < 0.5
    assert seen.sum() > 50 and np.all(own.q[seen] == 0.0)  # alpha = 1, beta = 0
    brain = AgentBrain(SC, "uav-1")
    bundle = RadioBundle("uav-2", 0, rec.pose, "global_search", (rec,))
    brain.step(0, _pose(0.0, 0.0, 0.7), DOWN, np.zeros((0, 2)), [])
    brain.step(1, _pose(4.0, 4.0, 0.7), DOWN, np.zeros((0, 2)), [bundle])
    # the peer's footprint of step 0 went in, then one step of propagation
    assert np.all(brain.belief.q[seen] <= model.propagation.p_unit + 1e-12)


def test_the_same_records_in_the_same_order_give_the_same_bits() -> None:
    model = BeliefModel.from_scenario(SC)
    rng = np.random.default_rng(11)
    records = [
        ObsRecord("uav-1", k, k, _pose(600 + 6 * k, 700.0), DOWN, rng.normal([640 + 6 * k, 700], 3, (1, 2)))
        for k in range(30)
    ]
    beliefs = []
    for _ in range(2):
        b = Belief.initial(model)
        for r in records:
            b.advance(model, r.step)
            b.apply(model, r)
        beliefs.append(b)
    assert np.array_equal(beliefs[0].q, beliefs[1].q)
    assert [t.id for t in beliefs[0].tracks.tracks] == [t.id for t in beliefs[1].tracks.tracks]
    assert all(np.array_equal(a.P, b.P) for a, b in zip(beliefs[0].tracks.tracks, beliefs[1].tracks.tracks))
    copy = beliefs[0].copy()
    copy.q[0, 0] = 0.123
    assert beliefs[0].q[0, 0] != 0.123
