"""Snapshots of a run at its events, for the chapter's Figs. 14.6-14.8 strip (pure).

Events: the first detection of any target, and each mode switch of any UAV
(from its reports' ``mode``). The UAVs' maps reach the recorder only on
metric steps (``metrics.every_steps``), so an event's snapshot is taken at
the first metric step at or after it; events that wait for the same metric
step share one snapshot. The first ``max_events`` snapshots are kept; later
events are only named (``dropped``), but for the first detection, which
always gets its snapshot. :meth:`SnapshotStrip.close` adds the
end, with the final maps the drivers hold.

A snapshot keeps copies of the maps and the truth of its step (targets,
poses, the cameras' footprints); the UAV trails are in the timeline.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from swarm.config.ids import natural_sorted
from swarm.config.types import Scenario, UavSpec
from swarm.core.camera import CameraPose, footprint_polygon
from swarm.protocol.messages import AgentReport
from swarm.world.truth import Truth

MAX_EVENT_SNAPSHOTS = 7  # and the end: at most 8 columns


@dataclass(frozen=True, eq=False)
class Snapshot:
    step: int
    t_s: float
    events: tuple[str, ...]  # what happened since the previous snapshot, each with its time
    end: bool  # the run's last step (with the final maps)
    target_xy: np.ndarray  # (T, 2) the true targets
    uavs: dict[str, tuple[float, float, float]]  # id -> (x_m, y_m, heading_rad), natural id order
    footprints: dict[str, np.ndarray]  # id -> (M, 2) the seen ground region
    maps: dict[str, np.ndarray]  # id -> the UAV's probability map, natural id order
    modes: dict[str, str]  # id -> its mode


@dataclass
class SnapshotStrip:
    scenario: Scenario
    enabled: bool = True
    max_events: int = MAX_EVENT_SNAPSHOTS
    taken: list[Snapshot] = field(default_factory=list)
    dropped: list[str] = field(default_factory=list)  # events past the first max_events snapshots
    pending: list[str] = field(default_factory=list)  # events waiting for a metric step
    _modes: dict[str, str] = field(default_factory=dict)
    _detection: str | None = None  # the first detection's event
    _last: Truth | None = None

    def see(self, truth: Truth, reports: Mapping[str, AgentReport]) -> None:
        """Step k's truth and reports (after the recorder's note of the step)."""
        if not self.enabled:
            return
        self._last = truth
        events = self._events(truth, reports)
        if self._full():  # past the cap, only the first detection still gets its column
            self.dropped += [e for e in events if e != self._detection]
            events = [e for e in events if e == self._detection]
        self.pending += events
        maps = {u: r.q for u, r in reports.items() if r.q is not None}
        if self.pending and maps:
            modes = {u: r.mode for u, r in reports.items()}
            self.taken.append(self._snapshot(truth, maps, modes, end=False))
            self.pending = []

    def close(self, final_maps: Mapping[str, np.ndarray], modes: Mapping[str, str]) -> None:
        """Add the end: the last truth seen and each UAV's final map (again
        if called again: the end is replaced)."""
        if not self.enabled or self._last is None:
            return
        if self.taken and self.taken[-1].end:
            self.taken.pop()
        self.taken.append(self._snapshot(self._last, final_maps, modes, end=True))

    def _full(self) -> bool:
        return sum(not s.end for s in self.taken) >= self.max_events

    def _events(self, truth: Truth, reports: Mapping[str, AgentReport]) -> list[str]:
        t_s = truth.step * self.scenario.mission.dt_s
        out = []
        seen = [(uav, tid) for uav in natural_sorted(truth.detected) for tid in truth.detected[uav]]
        if seen and self._detection is None:
            self._detection = f"{seen[0][1]} first detected by {seen[0][0]} at {t_s:.1f} s"
            out.append(self._detection)
        for uid in natural_sorted(reports):
            mode, before = reports[uid].mode, self._modes.get(uid)
            if before is not None and mode != before:
                out.append(f"{uid}: {mode} at {t_s:.1f} s")
            self._modes[uid] = mode
        return out

    def _snapshot(self, truth: Truth, maps: Mapping[str, np.ndarray], modes: Mapping[str, str], end: bool) -> Snapshot:
        events = (*self.pending, "end") if end else tuple(self.pending)
        return Snapshot(
            step=truth.step,
            t_s=round(truth.step * self.scenario.mission.dt_s, 9),
            events=events,
            end=end,
            target_xy=np.array(truth.target_xy, dtype=float, copy=True),
            uavs={u: truth.uavs[u] for u in natural_sorted(truth.uavs)},
            footprints=self._footprints(truth),
            maps={u: np.array(maps[u], dtype=float, copy=True) for u in natural_sorted(maps)},
            modes={u: modes[u] for u in natural_sorted(modes)},
        )

    def _footprints(self, truth: Truth) -> dict[str, np.ndarray]:
        return footprints_of({u.id: u for u in self.scenario.uavs}, truth)


def footprints_of(specs: Mapping[str, UavSpec], truth: Truth) -> dict[str, np.ndarray]:
    """Each UAV's camera footprint at the truth's step: id -> (M, 2) polygon (``specs``: the UAVs by id)."""
    out = {}
    for uid, (x_m, y_m, heading_rad) in truth.uavs.items():
        if uid in truth.gimbals and uid in specs:
            spec, (pan_rad, tilt_rad) = specs[uid], truth.gimbals[uid]
            pose = CameraPose(x_m, y_m, spec.altitude_m, heading_rad, pan_rad, tilt_rad)
            out[uid] = footprint_polygon(pose, math.radians(spec.camera.fov_deg), spec.camera.range_m)
    return out
