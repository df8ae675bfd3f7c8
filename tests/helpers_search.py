"""Shared pieces of tests/test_search.py: scenarios, in-process runs (cached,
so a test reading one run twice pays for it once) and the geometry that
measures what a search saw.

"Seen" is what the world's camera sees: a ground point counts as seen at a
step when it lies in the UAV's nadir footprint (``swarm.core.camera.seen``
with the gimbal straight down, as a searching UAV holds it), the square one
footprint wide that turns with the heading.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from agents.belief import BeliefModel
from agents.search import Where, footprint_width_m, lanes
from swarm.config import loader
from swarm.config.types import Scenario, SearchArea, UavSpec
from swarm.core.camera import CameraPose, seen
from swarm.drivers.lockstep import RunResult, run_inproc

ONE_UAV = 'uavs=[{id="uav-1", position_m=[0, 0], heading_deg=45, altitude_m=239}]'
# a 1000 m x 600 m rect in the flying zone's lower-left corner: two of its edges are the zone's
SMALL_RECT = 'search_areas=[{kind="rect", min_m=[100, 100], max_m=[1100, 700]}]'
# a 1600 m x 900 m rect well inside the flying zone, room for two UAVs
WIDE_RECT = 'search_areas=[{kind="rect", min_m=[300, 300], max_m=[1900, 1200]}]'
NO_TARGETS = "targets=[]"


def scenario(*overrides: str) -> Scenario:
    return loader.load(None, list(overrides))


@functools.lru_cache(maxsize=32)
def run(*overrides: str) -> RunResult:
    """The in-process run of the default scenario with ``overrides`` (cached)."""
    return run_inproc(scenario(*overrides))


@functools.lru_cache(maxsize=8)
def run_watched(*overrides: str) -> tuple[RunResult, list[dict[str, tuple[str, tuple[str, ...]]]]]:
    """The run, and each step's (mode, tracked) of every brain, seen by ``watch``."""
    log: list[dict[str, tuple[str, tuple[str, ...]]]] = []

    def watch(k: int, brains: Any) -> None:
        log.append({uid: (b.mode, tuple(b.tracked)) for uid, b in sorted(brains.items())})

    return run_inproc(scenario(*overrides), watch=watch), log


def zone_of(sc: Scenario) -> SearchArea:
    m = sc.mission
    return SearchArea("rect", min_m=m.flying_zone_min_m, max_m=m.flying_zone_max_m)


def track(result: RunResult, uid: str) -> np.ndarray:
    """(steps, 3): x, y, heading of ``uid`` at every step of the timeline."""
    return np.array([row["uavs"][uid] for row in result.recorder.rows], dtype=float)


def modes(result: RunResult, uid: str) -> list[str]:
    return [row["agents"][uid]["mode"] for row in result.recorder.rows]


def entered_step(result: RunResult, uid: str) -> int:
    """The first step the UAV was searching inside its area (mode global_search)."""
    seq = modes(result, uid)
    assert "global_search" in seq, f"{uid} never reached its search area"
    return seq.index("global_search")


def area_cells(sc: Scenario, area: SearchArea) -> np.ndarray:
    """(N, 2) centres of the map's cells that lie in the area and the flying zone."""
    grid = BeliefModel.from_scenario(sc).grid
    cx, cy = np.meshgrid(grid.centres_x, grid.centres_y)
    zone = zone_of(sc)
    inside = area.contains(cx, cy) & zone.contains(cx, cy)
    return np.c_[cx[inside], cy[inside]]


def first_seen_s(sc: Scenario, uav: UavSpec, xyh: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Per point, the first time (s) it was in the nadir footprint along the
    track ``xyh`` (one row per step); inf if never."""
    fov, rng = math.radians(uav.camera.fov_deg), uav.camera.range_m
    reach = footprint_width_m(uav)  # farther than this from the UAV, nothing is in the nadir square
    first = np.full(len(points), np.inf)
    for k, (x, y, heading) in enumerate(xyh):
        near = (np.abs(points[:, 0] - x) <= reach) & (np.abs(points[:, 1] - y) <= reach) & np.isinf(first)
        if not near.any():
            continue
        idx = np.flatnonzero(near)
        hit = seen(points[idx], CameraPose(float(x), float(y), uav.altitude_m, float(heading), 0.0, 0.0), fov, rng)
        first[idx[hit]] = k * sc.mission.dt_s
    return first


def time_to_fraction_s(first: np.ndarray, fraction: float) -> float:
    """When ``fraction`` of the points had been seen (inf if never)."""
    ordered = np.sort(first)
    return float(ordered[max(math.ceil(fraction * len(ordered)) - 1, 0)])


def outside_m(xy: np.ndarray, area: SearchArea) -> float:
    """How far the track went outside the area at most (0 if it never left)."""
    return max(0.0, max(-area.distance_inside(float(x), float(y)) for x, y in xy))


def lawnmower_pass_s(sc: Scenario, uav: UavSpec, area: SearchArea) -> float:
    """The time one lawnmower pass over the area takes: every lane flown at
    the UAV's speed, and between lanes a U-turn at the minimum turn radius
    (half a circle) or the lane spacing, whichever is longer."""
    width = footprint_width_m(uav)
    ls = lanes(Where(area, zone_of(sc), 0, 1), width)
    length = sum(float(np.hypot(*(b - a))) for a, b in ls)
    gaps = [float(np.hypot(*(ls[i + 1][0] - ls[i][0]))) for i in range(len(ls) - 1)]
    turns = sum(max(g, math.pi * uav.min_turn_radius_m) for g in gaps)
    return (length + turns) / uav.speed_mps


def first_difference(rows_a: list[dict[str, Any]], rows_b: list[dict[str, Any]]) -> str | None:
    """None if the timelines are equal, else where they first differ (short)."""
    if len(rows_a) != len(rows_b):
        return f"{len(rows_a)} rows against {len(rows_b)}"
    for ra, rb in zip(rows_a, rows_b):
        if ra != rb:
            keys = sorted(k for k in set(ra) | set(rb) if ra.get(k) != rb.get(k))
            return f"step {ra.get('step')}: {keys} differ"
    return None
