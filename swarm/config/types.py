"""The scenario as frozen values: what :mod:`swarm.config.loader` builds from TOML.

Units are in the field names; sequences are tuples. The schema (types,
bounds) lives in :mod:`swarm.config.schema`, the default values only in
``default_scenario.toml``, the link parameters in :mod:`swarm.config.links`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarm.config.links import LinkOverrides, Outage, PairLink, Partition
from swarm.config.vocab import (
    AreaKind,
    ConsensusCells,
    DrawWithin,
    FaultKind,
    Lie,
    Motion,
    Profile,
    Search,
    Stop,
    Strategy,
    Switch,
)

Vec2 = tuple[float, float]

@dataclass(frozen=True)
class Mission:
    size_m: Vec2
    cell_m: float
    dt_s: float
    duration_s: float
    stop: Stop
    target_max_speed_mps: float
    flying_zone_min_m: Vec2
    flying_zone_max_m: Vec2

    @property
    def steps(self) -> int:
        return round(self.duration_s / self.dt_s)


@dataclass(frozen=True)
class SearchArea:
    kind: AreaKind
    center_m: Vec2 | None = None
    radius_m: float | None = None
    min_m: Vec2 | None = None
    max_m: Vec2 | None = None

    def circle(self) -> tuple[float, float, float]:
        assert self.center_m is not None and self.radius_m is not None, "not a circle"
        return self.center_m[0], self.center_m[1], self.radius_m

    def rect(self) -> tuple[Vec2, Vec2]:
        assert self.min_m is not None and self.max_m is not None, "not a rect"
        return self.min_m, self.max_m

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Which points lie in the area, boundary included (boolean array)."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if self.kind == "circle":
            cx, cy, r = self.circle()
            return np.asarray((x - cx) ** 2 + (y - cy) ** 2 <= r * r)
        (x0, y0), (x1, y1) = self.rect()
        return (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)

    def distance_inside(self, x: float, y: float) -> float:
        """Signed distance to the boundary: positive inside, negative outside."""
        if self.kind == "circle":
            cx, cy, r = self.circle()
            return r - math.hypot(x - cx, y - cy)
        (x0, y0), (x1, y1) = self.rect()
        dx, dy = max(x0 - x, x - x1), max(y0 - y, y - y1)  # > 0 past an edge
        return -max(dx, dy) if dx <= 0 and dy <= 0 else -math.hypot(max(dx, 0), max(dy, 0))

    def nearest_point(self, x: float, y: float) -> Vec2:
        """The area's nearest point to (x, y): the point itself if inside."""
        if self.kind == "circle":
            cx, cy, r = self.circle()
            d = math.hypot(x - cx, y - cy)
            return (x, y) if d <= r else (cx + r * (x - cx) / d, cy + r * (y - cy) / d)
        (x0, y0), (x1, y1) = self.rect()
        return (min(max(x, x0), x1), min(max(y, y0), y1))

    @property
    def area_m2(self) -> float:
        if self.kind == "circle":
            return math.pi * self.circle()[2] ** 2
        (x0, y0), (x1, y1) = self.rect()
        return (x1 - x0) * (y1 - y0)


@dataclass(frozen=True)
class CameraSpec:
    fov_deg: float
    range_m: float
    slew_dps: float
    max_tilt_deg: float


@dataclass(frozen=True)
class UavSpec:
    id: str
    position_m: Vec2
    heading_deg: float
    altitude_m: float
    speed_mps: float
    min_turn_radius_m: float
    camera: CameraSpec

    @property
    def max_turn_rate_rps(self) -> float:
        return self.speed_mps / self.min_turn_radius_m


@dataclass(frozen=True)
class TargetSpec:
    id: str
    position_m: Vec2
    velocity_mps: Vec2
    motion: Motion
    accel_sigma_mps2: float
    velocity_tau_s: float
    max_speed_mps: float


@dataclass(frozen=True)
class TargetDrawSpec:
    """``[target_draw]``: ``count`` more targets drawn from the seed
    (``swarm.world.targets``), ids ``d1``, ``d2``, ... after ``[[targets]]``."""

    count: int
    motion: Motion
    speed_mps: tuple[float, float]  # [lo, hi]: the start speed is uniform in it
    within: DrawWithin  # the starts: uniform over the flying zone or the search areas' union
    accel_sigma_mps2: float  # random_walk
    velocity_tau_s: float  # random_walk


@dataclass(frozen=True)
class SensorSpec:
    alpha: float
    beta: float
    position_sigma_m: float


@dataclass(frozen=True)
class GuidanceSpec:
    search: Search
    coverage_diffusion_m2ps: float
    weights: tuple[float, float, float, float]
    segment_width_deg: float
    lookahead_s: float
    uav_comfort_m: float
    boundary_comfort_m: float


@dataclass(frozen=True)
class TrackingSpec:
    switch: Switch
    min_searchers: int
    accel_psd_m2ps3: float
    gate_chi2: float
    confirm_hits: int
    confirm_window: int
    lost_sigma_m: float
    imprint_min_sigma_m: float
    dwell_s: float


@dataclass(frozen=True)
class NetworkSpec:
    """``[network]``: a profile, the link parameters set over it, per-pair
    overrides, and scheduled partitions and outages (``netem.profiles``)."""

    profile: Profile = "ideal"
    params: LinkOverrides = LinkOverrides()
    links: tuple[PairLink, ...] = ()
    partitions: tuple[Partition, ...] = ()
    outages: tuple[Outage, ...] = ()


@dataclass(frozen=True)
class MetricsSpec:
    every_steps: int


@dataclass(frozen=True)
class FusionSpec:
    strategy: Strategy
    budget_bytes_per_step: int
    consensus_cells: ConsensusCells
    consensus_full_every: int


@dataclass(frozen=True)
class FaultSpec:
    """One ``[[faults]]`` entry (swarm/config/faults.py): what happens to which UAV, when."""

    at_s: float
    kind: FaultKind
    uav: str
    for_s: float | None = None  # freeze: how long
    what: Lie | None = None  # byzantine: how it lies


@dataclass(frozen=True)
class Scenario:
    seed: int
    name: str
    mission: Mission
    search_areas: tuple[SearchArea, ...]
    uavs: tuple[UavSpec, ...]
    targets: tuple[TargetSpec, ...]  # the explicit [[targets]]; swarm.world.targets adds the drawn ones
    target_draw: TargetDrawSpec
    sensor: SensorSpec
    guidance: GuidanceSpec
    tracking: TrackingSpec
    fusion: FusionSpec
    metrics: MetricsSpec
    network: NetworkSpec = NetworkSpec()
    faults: tuple[FaultSpec, ...] = ()
