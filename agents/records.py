"""Values that pass between the world and the UAVs, and between UAVs.

Frozen and plain, so that the in-process driver and (later) the wire carry
exactly the same things. Angles in radians; positions in metres in the map
frame (origin at the lower-left corner).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MODES = ("fly_to_search_area", "global_search", "target_tracking")


@dataclass(frozen=True)
class Pose:
    x_m: float
    y_m: float
    h_m: float
    heading_rad: float

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m])


@dataclass(frozen=True)
class Gimbal:
    pan_rad: float  # relative to the heading
    tilt_rad: float  # from nadir


@dataclass(frozen=True, eq=False)
class ObsRecord:
    """One UAV's observation of one step: what its camera saw.

    The footprint is not stored: it is recomputed from pose and gimbal, so a
    record is small and every receiver derives the same cells.
    ``detections`` has shape (N, 2) and carries no target identity.
    """

    origin: str
    seq: int
    step: int
    pose: Pose
    gimbal: Gimbal
    detections: np.ndarray


@dataclass(frozen=True, eq=False)
class MapCells:
    """Cells of a map in log-odds: flat indices (int64) and values (float64)."""

    shape: tuple[int, int]
    index: np.ndarray
    log_odds: np.ndarray
    degree: int = -1  # consensus: the neighbours the sender averaged with at this step (-1: unknown)


@dataclass(frozen=True, eq=False)
class RadioBundle:
    """The one radio message a UAV sends each step (DESIGN.md section 2).

    What it carries depends on the fusion strategy: observation ``records``
    (its own, or relayed), a ``digest`` of the records it holds (per origin,
    the highest contiguous sequence number), and ``cells`` of its map.
    """

    sender: str
    step: int
    pose: Pose
    mode: str
    records: tuple[ObsRecord, ...]
    digest: tuple[tuple[str, int], ...] = ()
    cells: MapCells | None = None

    @property
    def own(self) -> ObsRecord | None:
        """The sender's own record of the bundle's step, if it carries it."""
        return sender_record(self.sender, self.step, self.records)

    @property
    def carries_pose(self) -> bool:
        """Its own record is at its pose: the wire leaves the pose out."""
        own = self.own
        return own is not None and own.pose == self.pose


def sender_record(sender: str, step: int, records: tuple[ObsRecord, ...]) -> ObsRecord | None:
    """Among ``records``, the one ``sender`` made at ``step`` (None if absent)."""
    return next((r for r in records if r.origin == sender and r.step == step), None)


@dataclass(frozen=True)
class Command:
    """A UAV's command to its autopilot and gimbal for one step."""

    uav: str
    step: int
    heading_rad: float  # desired; the airframe turns toward it at its limit
    pan_rad: float
    tilt_rad: float
