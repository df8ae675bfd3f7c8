"""A byzantine UAV: one that lies in what it sends (``[[faults]]`` kind
``byzantine``, swarm/config/faults.py), so users can study what a
compromised member does to the others' maps.

The lie is told at the radio boundary: the UAV's own belief folds its true
observations, its bundles carry the lie (each own record of a step from the
fault's step on, and the bundle's pose), told the same way every time a
record is sent again, so peers relaying it relay the same lie.

- ``wrong_pose``: every position it reports (pose and detections) is shifted
  by one offset, drawn from the seed: 300 to 600 m in a uniform direction
  (a spoofed or drifting GPS).
- ``false_detections``: every own record also reports a phantom target, which
  starts at a point of the flying zone drawn from the seed and moves at half
  the targets' top speed in a drawn direction, reflecting at the zone's
  edges (a consistent ghost, which confirms as a track, not noise).

Pure: a function of the scenario, the UAV and the step.
"""

from __future__ import annotations

import dataclasses
import math
import struct

import numpy as np

from swarm.config.faults import FaultPlan
from swarm.config.rng import rng_for
from swarm.config.types import Scenario
from swarm.config.vocab import Lie
from swarm.protocol.records import ObsRecord, Pose, RadioBundle, own_record

OFFSET_M = (300.0, 600.0)  # wrong_pose: the shift's length, uniform in this range


def _reflect(x: float, lo: float, hi: float) -> float:
    """``x`` folded into [lo, hi] as a point bouncing between the two."""
    span = hi - lo
    t = (x - lo) % (2 * span)
    return lo + (t if t <= span else 2 * span - t)


class Liar:
    def __init__(self, sc: Scenario, uav_id: str) -> None:
        got = FaultPlan(sc).lies.get(uav_id)
        self.id = uav_id
        self.from_step: int = got[0] if got is not None else 1 << 62
        self.what: Lie | None = got[1] if got is not None else None
        self.dt_s = sc.mission.dt_s
        rng = rng_for(sc.seed, "byzantine", uav_id)
        angle = rng.uniform(0.0, 2 * math.pi)
        length = rng.uniform(*OFFSET_M)
        self.offset = np.array([length * math.cos(angle), length * math.sin(angle)])
        m = sc.mission
        self.lo, self.hi = np.array(m.flying_zone_min_m, float), np.array(m.flying_zone_max_m, float)
        self.ghost0 = rng.uniform(self.lo, self.hi)
        heading = rng.uniform(0.0, 2 * math.pi)
        self.ghost_v = 0.5 * m.target_max_speed_mps * np.array([math.cos(heading), math.sin(heading)])

    def active(self, step: int) -> bool:
        return self.what is not None and step >= self.from_step

    def ghost(self, step: int) -> np.ndarray:
        """The phantom target's position at ``step``."""
        raw = self.ghost0 + self.ghost_v * (step - self.from_step) * self.dt_s
        return np.array([_reflect(float(raw[i]), float(self.lo[i]), float(self.hi[i])) for i in range(2)])

    def lie(self, step: int, bundle: RadioBundle) -> RadioBundle:
        """``bundle`` as this UAV sends it at ``step``."""
        if not self.active(step):
            return bundle
        records = tuple(self._record(r) if r.origin == self.id and self.active(r.step) else r for r in bundle.records)
        pose = self._pose(bundle.pose) if self.what == "wrong_pose" else bundle.pose
        return dataclasses.replace(bundle, pose=pose, records=records)

    def _pose(self, pose: Pose) -> Pose:
        """Shifted, and rounded to float32 as every record's numbers are (own_record)."""
        x, y = struct.unpack("<2f", struct.pack("<2f", pose.x_m + float(self.offset[0]), pose.y_m + float(self.offset[1])))
        return dataclasses.replace(pose, x_m=x, y_m=y)

    def _record(self, rec: ObsRecord) -> ObsRecord:
        """The record as told: built as the UAV's own records are (own_record), its seq kept."""
        if self.what == "wrong_pose":
            pose, dets = self._pose(rec.pose), rec.detections + self.offset
        else:
            pose, dets = rec.pose, np.vstack([rec.detections.reshape(-1, 2), self.ghost(rec.step)[None, :]])
        told = own_record(rec.origin, rec.step, pose, rec.gimbal, dets)
        return dataclasses.replace(told, seq=rec.seq, pose=pose if self.what == "wrong_pose" else rec.pose)
