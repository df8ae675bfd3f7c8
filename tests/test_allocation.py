"""Target groups and their assignment to UAVs."""

from __future__ import annotations

import numpy as np

from swarm.core.allocation import assign_groups, group_targets


def test_groups_merge_the_closest_first() -> None:
    pos = np.array([[0.0, 0.0], [50.0, 0.0], [1000.0, 0.0]])
    groups = group_targets(pos, 2)
    assert sorted(g.members for g in groups) == [(0, 1), (2,)]
    centres = {g.members: g.centre for g in groups}
    assert centres[(0, 1)] == (25.0, 0.0)


def test_no_more_groups_than_targets_or_uavs() -> None:
    pos = np.array([[0.0, 0.0], [500.0, 0.0]])
    assert len(group_targets(pos, 5)) == 2
    assert len(group_targets(pos, 1)) == 1
    assert group_targets(np.zeros((0, 2)), 3) == []


def test_each_group_goes_to_the_nearest_uav_by_total_distance() -> None:
    pos = np.array([[0.0, 0.0], [1000.0, 0.0]])
    groups = group_targets(pos, 2)
    uavs = np.array([[900.0, 100.0], [100.0, 100.0], [5000.0, 5000.0]])
    got = assign_groups(uavs, groups)
    assert len(got) == 2 and 2 not in got  # the far UAV keeps searching
    assert groups[got[0]].centre == (1000.0, 0.0)
    assert groups[got[1]].centre == (0.0, 0.0)
    assert len(set(got.values())) == 2  # no group chased twice
