"""A UAV's belief: its probability map and its tracks, as a pure step machine.

Theory of operation. A belief is at a step ``k``. ``advance(k + 1)``
propagates the map's uncertainty one step (eq. 14.2 or 14.5) and predicts
the tracks to ``k + 1``. ``apply(record)`` folds one observation record in:
the Bayes no-detection update over the record's footprint (recomputed from
its pose and gimbal), the record's detections into the tracker (associated,
updated, initiated), and each updated track's Gaussian imprint on the map.

A record of the belief's own step is exact. A record of an earlier step
(a late radio message) is applied at the belief's current step, as the
chapter's broadcast scheme does: what arrives is used when it arrives.
Everything is deterministic: the same records in the same order give the
same bits. ``copy()`` is deep, so a belief can be checkpointed.

Each operation has a tracker half and a map half (:func:`advance_tracks`,
:func:`track_record`; :func:`advance_map`, :func:`map_record`). The tracks
never depend on the map, and the map depends on the tracks only through the
imprint keys the tracker half returns, so a fold over many steps may run the
tracker halves first and the map halves after (as ``replay`` does): the same
operations in the same order on each side, so the same bits.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from swarm.config.types import Scenario
from swarm.core import kernels, probmap
from swarm.core.camera import CameraPose, footprint_cells
from swarm.core.grid import Grid
from swarm.core.memo import keep
from swarm.core.tracker import Tracker, TrackerParams, TrackerState
from swarm.protocol.records import ObsRecord

FOOTPRINT_CACHE = 256  # recent footprints kept (a step makes one per UAV; replays reuse them)
FOOTPRINTS_PER_UAV = 96  # with many UAVs: enough for a replay of 90 steps
IMPRINT_CACHE = 1024  # recent track imprints kept (the UAVs, the oracle and replays repeat them)


@dataclass(frozen=True)
class BeliefModel:
    """Everything a belief needs that does not change during a run."""

    grid: Grid
    propagation: probmap.Propagation
    tracker: Tracker
    alpha: float
    beta: float
    imprint_min_sigma_m: float
    cameras: dict[str, tuple[float, float]]  # uav id -> (fov_rad, range_m)
    _footprints: OrderedDict[tuple[object, ...], np.ndarray] = field(default_factory=OrderedDict, compare=False, repr=False)
    _by_record: OrderedDict[ObsRecord, np.ndarray] = field(default_factory=OrderedDict, compare=False, repr=False)  # by identity
    _imprints: dict[tuple[float, float, float], probmap.Imprint] = field(default_factory=dict, compare=False, repr=False)

    @classmethod
    def from_scenario(cls, sc: Scenario) -> "BeliefModel":
        m, t = sc.mission, sc.tracking
        params = TrackerParams(
            dt_s=m.dt_s,
            process_noise_mps2=t.accel_psd_m2ps3,
            meas_sigma_m=max(sc.sensor.position_sigma_m, 0.5),
            gate_chi2=t.gate_chi2,
            confirm_hits=t.confirm_hits,
            confirm_window=t.confirm_window,
            lost_sigma_m=t.lost_sigma_m,
            init_speed_sigma_mps=m.target_max_speed_mps,
        )
        return cls(
            grid=Grid(m.size_m, m.cell_m),
            propagation=probmap.Propagation.for_mission(m.target_max_speed_mps, m.dt_s, m.cell_m),
            tracker=Tracker(params),
            alpha=sc.sensor.alpha,
            beta=sc.sensor.beta,
            imprint_min_sigma_m=t.imprint_min_sigma_m,
            cameras={u.id: (math.radians(u.camera.fov_deg), u.camera.range_m) for u in sc.uavs},
        )

    def footprint(self, rec: ObsRecord) -> np.ndarray:
        """The record's footprint cells (read-only). A pure function of the
        record's pose and gimbal, memoised: UAVs sharing a model (the
        in-process driver) compute each footprint once."""
        cells = self._by_record.get(rec)  # in process, every receiver holds the same record object
        if cells is not None:
            return cells
        p, g = rec.pose, rec.gimbal
        key = (rec.origin, p.x_m, p.y_m, p.h_m, p.heading_rad, g.pan_rad, g.tilt_rad)
        cells = self._footprints.get(key)
        if cells is not None:
            self._footprints.move_to_end(key)  # the most recently used is evicted last
        else:
            fov_rad, range_m = self.cameras[rec.origin]
            cam = CameraPose(p.x_m, p.y_m, p.h_m, p.heading_rad, g.pan_rad, g.tilt_rad)
            cells = footprint_cells(self.grid, cam, fov_rad, range_m)
            cells.setflags(write=False)
            keep(self._footprints, key, cells, max(FOOTPRINT_CACHE, FOOTPRINTS_PER_UAV * len(self.cameras)))
        return keep(self._by_record, rec, cells, max(FOOTPRINT_CACHE, FOOTPRINTS_PER_UAV * len(self.cameras)))

    def imprint(self, q: np.ndarray, centre_xy: tuple[float, float], sigma_m: float) -> None:
        """:func:`probmap.imprint`, its values memoised on (centre, sigma) (oldest out first)."""
        key = (centre_xy[0], centre_xy[1], sigma_m)
        values = self._imprints.get(key)
        if values is None:
            values = keep(self._imprints, key, probmap.imprint_values(self.grid, centre_xy, sigma_m), IMPRINT_CACHE)
        probmap.apply_imprint(q, values)


ImprintKey = tuple[float, float, float]  # centre x, centre y, sigma (m)


@dataclass
class Belief:
    step: int
    q: np.ndarray
    tracks: TrackerState
    imprints: tuple[ImprintKey, ...] = ()  # those of the last record applied (none since an advance)

    @classmethod
    def initial(cls, model: BeliefModel) -> "Belief":
        return cls(step=0, q=probmap.new_map(model.grid), tracks=TrackerState([]))

    def copy(self) -> "Belief":
        return Belief(self.step, self.q.copy(), self.tracks.copy(), self.imprints)

    def advance(self, model: BeliefModel, step: int) -> list[str]:
        """Propagate to ``step``; return the ids of confirmed tracks lost on the way."""
        while self.step < step:
            advance_map(model, self.q)
            self.step += 1
            self.imprints = ()
        return advance_tracks(model, self.tracks, self.step)

    def apply(self, model: BeliefModel, rec: ObsRecord) -> None:
        """Fold one record in: its Bayes update and its tracks' imprints on
        the map, its detections into the tracker."""
        self.imprints = track_record(model, self.tracks, self.step, rec)
        map_record(model, self.q, rec, self.imprints)

    def apply_tracks(self, model: BeliefModel, rec: ObsRecord) -> None:
        """:meth:`apply` without the Bayes update: detections associated,
        updated, initiated; each updated track imprinted on the map."""
        self.imprints = track_record(model, self.tracks, self.step, rec)
        imprint_keys(model, self.q, self.imprints)

    def apply_before_last(self, model: BeliefModel, rec: ObsRecord) -> None:
        """Fold in, as if it came before the records already applied at this
        step, a record without detections, when none of those carries
        detections but the last: its Bayes update commutes with theirs (one
        per-cell function), and the last record's imprints, which overwrite
        their cells whatever they held, are written again after it."""
        if len(rec.detections):
            raise ValueError("a record with detections cannot be folded out of order")
        map_record(model, self.q, rec, self.imprints)


def advance_map(model: BeliefModel, q: np.ndarray) -> None:
    """The map half of :meth:`Belief.advance`, one step: the unknown spreads."""
    probmap.propagate(q, model.propagation)  # (14.2) / (14.5)


def advance_tracks(model: BeliefModel, tracks: TrackerState, step: int) -> list[str]:
    """The tracker half of :meth:`Belief.advance`: every track predicted to
    ``step``; returns the ids of the confirmed tracks lost on the way."""
    return [t.id for t in model.tracker.predict_to(tracks, step)]


def track_record(model: BeliefModel, tracks: TrackerState, step: int, rec: ObsRecord) -> tuple[ImprintKey, ...]:
    """The tracker half of :meth:`Belief.apply`: the record's detections
    associated, updated, initiated (``tracks`` at ``step``). Returns the
    imprint keys of the tracks it updated, in id order. The tracks never
    depend on the map, so a fold may run this half over many steps first."""
    if len(rec.detections) == 0:
        return ()
    updated = model.tracker.update_tracks(tracks, step, rec.detections, rec.origin)
    floor = model.imprint_min_sigma_m
    return tuple((t.x.item(0), t.x.item(1), max(t.sigma_m, floor)) for t in updated)


def map_record(model: BeliefModel, q: np.ndarray, rec: ObsRecord, keys: tuple[ImprintKey, ...]) -> None:
    """The map half of :meth:`Belief.apply`: the Bayes no-detection update
    over the record's footprint, then the imprints ``keys`` (those
    :func:`track_record` returned for it)."""
    kernels.bayes_no_detection(q, model.footprint(rec), model.alpha, model.beta)  # (probmap's, unchecked: q is ours)
    if keys:
        imprint_keys(model, q, keys)


def imprint_keys(model: BeliefModel, q: np.ndarray, keys: tuple[ImprintKey, ...]) -> None:
    """Each track's imprint on the map, in order (later ones overwrite)."""
    for cx, cy, sigma in keys:
        model.imprint(q, (cx, cy), sigma)
