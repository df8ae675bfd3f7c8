"""Target groups and their assignment to UAVs (chapter section 14.4.2).

Confirmed tracks are split into at most ``N_u`` groups by their distances
(agglomerative: merge the two groups whose centres are closest until no more
than ``N_u`` are left; ties broken by index, so the result is deterministic),
then the groups are assigned to the UAVs by minimum total distance from each
UAV to its group's centre (``scipy.optimize.linear_sum_assignment``). UAVs
left without a group keep searching.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from swarm.core.lsap import linear_sum_assignment


@dataclass(frozen=True)
class Group:
    members: tuple[int, ...]  # indices into the positions given to group_targets
    centre: tuple[float, float]


def group_targets(positions: np.ndarray, max_groups: int) -> list[Group]:
    """Split (N, 2) positions into at most ``max_groups`` groups."""
    if len(positions) <= max(max_groups, 1):  # one group per point: its centre is the point
        return [Group((i,), (float(positions[i, 0]), float(positions[i, 1]))) for i in range(len(positions))]
    groups: list[list[int]] = [[i] for i in range(len(positions))]
    while len(groups) > max(max_groups, 1):
        centres = np.array([positions[g].mean(axis=0) for g in groups])
        d = np.hypot(*(centres[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))
        d[np.tril_indices(len(groups))] = np.inf
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)
        groups[i] = sorted(groups[i] + groups[j])
        del groups[j]
    return [
        Group(tuple(g), (float(positions[g, 0].mean()), float(positions[g, 1].mean())))
        for g in groups
    ]


def assign_groups(uav_positions: np.ndarray, groups: Sequence[Group]) -> dict[int, int]:
    """Map UAV index -> group index minimising the total UAV-to-centre distance."""
    if len(groups) == 0 or len(uav_positions) == 0:
        return {}
    centres = np.array([g.centre for g in groups])
    cost = np.hypot(*(uav_positions[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))
    rows, cols = linear_sum_assignment(cost)
    return {int(r): int(c) for r, c in zip(rows, cols)}
