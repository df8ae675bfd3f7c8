"""How a searching UAV picks its heading (``guidance.search``), behind one interface.

Every strategy is pure and deterministic: it gets the step, the UAV's pose,
its probability map and what it knows of its peers (:class:`Peers`), and
returns the heading to command; random draws come from the run's seed and
the UAV's id. The brain calls :meth:`Search.note` every step, searching or
tracking, with the newest poses it knows, so a strategy with a memory keeps
it up to date.

- ``chapter``: eq. 14.6 as the chapter gives it (our reconstruction of its
  goal vector, PAPER.md section 7): the best of five segments ahead on the
  probability map, repulsion from peers, containment, momentum.
- ``lawnmower``: the classic map-free baseline. The UAV's search area is cut
  into lanes one footprint wide along its longer side; the UAVs sharing an
  area take contiguous blocks of lanes; each flies its block back and forth.
- ``random``: the floor. Straight legs; at the area's edge a new heading is
  drawn, uniform over the directions pointing back inside.
- ``coverage``: ours (see :class:`Coverage`). The chapter's map forgets a
  seen cell within seconds (its refill, eq. 14.5, is the chapter's law and
  stays); this strategy also remembers when each cell was last seen by any
  UAV it knows of and steers along the straight swath with the most
  long-unseen cells, nearer to it than to any other searching UAV.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import numpy as np

from swarm.config.rng import rng_for
from swarm.config.types import Scenario, SearchArea, UavSpec
from swarm.config.vocab import Search as SearchName
from swarm.core import guidance as gd
from swarm.core.diffusion import Diffusion
from swarm.core.grid import Grid
from swarm.protocol.records import Pose


@dataclass(frozen=True, eq=False)
class Peers:
    """What a UAV knows of the others: newest positions, and which of them
    search. Those searching are ``find_searching()``, worked out when first
    asked for: the chapter's strategy never asks (at 64 UAVs the filter
    cost a sixth of its step). A step's view: read it within the step."""

    positions: np.ndarray  # (n, 2): every peer's newest known position
    find_searching: Callable[[], tuple[tuple[str, Pose], ...]] = tuple  # those last heard searching, recently

    @cached_property
    def searching_poses(self) -> tuple[tuple[str, Pose], ...]:
        """(id, newest pose) of each peer searching, ids sorted."""
        return self.find_searching()

    @cached_property
    def searching(self) -> np.ndarray:
        """(m, 2): their positions."""
        out = np.empty((len(self.searching_poses), 2))
        out[:, 0] = [p.x_m for _, p in self.searching_poses]
        out[:, 1] = [p.y_m for _, p in self.searching_poses]
        return out

    @cached_property
    def searching_ids(self) -> frozenset[str]:
        return frozenset(u for u, _ in self.searching_poses)


@dataclass(frozen=True)
class Where:
    """The UAV's search area, the flying zone and its share of the area."""

    area: SearchArea
    zone: SearchArea
    rank: int  # among the UAVs sharing the area (ids sorted)
    sharers: int
    sharer_ids: tuple[str, ...] = ()  # the ids of the UAVs sharing the area, sorted (this one's included)


class Search(Protocol):
    name: SearchName

    def note(self, step: int, poses: list[tuple[str, int, Pose]]) -> None:
        """Every step: the newest (id, step, pose) of this UAV and of each peer (for a memory)."""
        ...

    def heading(self, step: int, pose: Pose, q: np.ndarray, peers: Peers) -> float:
        """The heading to command at ``step``."""
        ...


def footprint_width_m(uav: UavSpec) -> float:
    """The side of the nadir footprint square (PAPER.md section 6)."""
    return 2.0 * uav.altitude_m * math.tan(math.radians(uav.camera.fov_deg) / 2.0)


def containment(xy: np.ndarray, where: Where, comfort_m: float) -> np.ndarray:
    """``v_c`` of eq. 14.6: back into the area and the flying zone, inward near their edges."""
    a, z = where.area, where.zone
    return gd.unit(
        gd.containment_vector(xy, a.distance_inside, a.nearest_point, comfort_m)
        + gd.containment_vector(xy, z.distance_inside, z.nearest_point, comfort_m)
    )


class Chapter:
    """Eq. 14.6 with the reconstructed goal vector (``swarm.core.guidance``).

    Under the chapter's own switch rule (``tracking.switch=on_detection``) a
    cell whose probability is above 0.5 (a target is there, PAPER.md section
    2) is the area with the largest probability of finding a target: while
    the UAV's area holds one, ``v_g`` points at the most probable such cell,
    so a UAV flies to a target another UAV tracks and tracks it too, as the
    chapter's UAVs do. Under ``by_assignment`` the tracked targets are the
    assignment's, and ``v_g`` is the five segments' alone."""

    name: SearchName = "chapter"

    def __init__(self, sc: Scenario, uav: UavSpec, where: Where, grid: Grid) -> None:
        self.sc, self.where, self.grid = sc, where, grid
        cx, cy = np.meshgrid(grid.centres_x, grid.centres_y)
        self.area_mask = where.area.contains(cx, cy).astype(float)
        inner_m = footprint_width_m(uav) / 2.0
        g = sc.guidance
        self.segments = gd.Segments.build(
            inner_m, inner_m + uav.speed_mps * g.lookahead_s, math.radians(g.segment_width_deg), grid.cell_m
        )
        self.to_targets = sc.tracking.switch == "on_detection"

    def note(self, step: int, poses: list[tuple[str, int, Pose]]) -> None:
        return None

    def heading(self, step: int, pose: Pose, q: np.ndarray, peers: Peers) -> float:
        g, xy = self.sc.guidance, pose.xy
        v_g, _ = gd.goal_vector(xy, pose.heading_rad, self.segments, self.grid, q, self.area_mask)
        if self.to_targets:
            v_g = self._to_a_target(xy, q, v_g)
        v_uav = gd.repulsion_vector(xy, peers.positions, g.uav_comfort_m)
        v_c = containment(xy, self.where, g.boundary_comfort_m)
        return gd.search_heading(g.weights, v_g, v_uav, v_c, pose.heading_rad)  # (14.6)


    def _to_a_target(self, xy: np.ndarray, q: np.ndarray, v_g: np.ndarray) -> np.ndarray:
        """``v_g`` toward the area's most probable cell if a target is there (q > 0.5)."""
        hot = q * self.area_mask
        k = int(np.argmax(hot))
        if not hot.flat[k] > 0.5:
            return v_g
        iy, ix = divmod(k, q.shape[1])
        return gd.unit(np.array([self.grid.centres_x[ix], self.grid.centres_y[iy]]) - xy)


def bounding_box(where: Where) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1): the area's bounding box within the flying zone."""
    a, (zx0, zy0), (zx1, zy1) = where.area, *where.zone.rect()
    if a.kind == "circle":
        cx, cy, r = a.circle()
        x0, y0, x1, y1 = cx - r, cy - r, cx + r, cy + r
    else:
        (x0, y0), (x1, y1) = a.rect()
    return max(x0, zx0), max(y0, zy0), min(x1, zx1), min(y1, zy1)


def lanes(where: Where, width_m: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The lanes of the area along its longer side, in order across it, at most
    a footprint apart; a circle's lanes are its chords. The outer lanes and the
    lane ends lie on the area's edge (within the flying zone), so the footprint
    also sees half its width beyond it: targets cross the edge both ways."""
    x0, y0, x1, y1 = bounding_box(where)
    along_x = (x1 - x0) >= (y1 - y0)
    lo, hi = (y0, y1) if along_x else (x0, x1)
    n = math.ceil((hi - lo) / width_m) + 1  # the first lane on one edge, the last on the other
    offsets = lo + (hi - lo) * np.arange(n) / (n - 1)
    out = []
    for c in offsets:
        a, b = _lane_span(where, float(c), along_x, (x0, x1) if along_x else (y0, y1), width_m)
        ends = [np.array([a, c]), np.array([b, c])] if along_x else [np.array([c, a]), np.array([c, b])]
        out.append((ends[0], ends[1]))
    return out


def _lane_span(where: Where, c: float, along_x: bool, span: tuple[float, float], width_m: float) -> tuple[float, float]:
    """The lane's extent along its axis: a rect's side; for a circle, the widest
    chord within the band a footprint wide around the lane (so the caps between
    the outer lanes and the edge are seen too)."""
    area = where.area
    if area.kind != "circle":
        return span
    cx, cy, r = area.circle()
    d = max(abs(c - (cy if along_x else cx)) - width_m / 2.0, 0.0)
    half = math.sqrt(max(r * r - d * d, 0.0))
    mid = cx if along_x else cy
    return max(span[0], mid - half), min(span[1], mid + half)


class Lawnmower:
    """Back and forth over a block of lanes one footprint apart.

    The lanes of an area are split into contiguous blocks among the UAVs
    sharing it that search; when one of them turns to tracking (or comes
    back), the others split the lanes again and start over from their
    nearest corner, so no part of the area is left to a UAV that is busy."""

    name: SearchName = "lawnmower"

    def __init__(self, sc: Scenario, uav: UavSpec, where: Where, grid: Grid) -> None:
        self.sc, self.where, self.id = sc, where, uav.id
        self.width_m = footprint_width_m(uav)
        self.capture_m = capture_m(uav)
        self.lanes = lanes(where, self.width_m)
        self.share = (where.rank, max(where.sharers, 1))
        self.block = self._block(*self.share)
        self.route: list[np.ndarray] = []
        self.next = 0

    def _block(self, k: int, m: int) -> list[tuple[np.ndarray, np.ndarray]]:
        n = len(self.lanes)
        return self.lanes[k * n // m : (k + 1) * n // m] or self.lanes[min(k, n - 1) : min(k, n - 1) + 1]

    def _searching_share(self, peers: Peers) -> tuple[int, int]:
        """This UAV's rank among the sharers that search, and their number."""
        ids = self.where.sharer_ids
        if not ids:
            return self.share
        searching = [u for u in ids if u == self.id or u in peers.searching_ids]
        return searching.index(self.id), len(searching)

    def note(self, step: int, poses: list[tuple[str, int, Pose]]) -> None:
        return None

    def _plan(self, xy: np.ndarray) -> None:
        """The boustrophedon over the block, from its corner nearest ``xy``."""
        starts = [(self.block, 0), (self.block, 1), (self.block[::-1], 0), (self.block[::-1], 1)]
        best = min(starts, key=lambda s: float(np.hypot(*(s[0][0][s[1]] - xy))))
        order, first = best
        route = []
        for i, (a, b) in enumerate(order):
            ends = (a, b) if (i + first) % 2 == 0 else (b, a)
            route += list(ends)
        self.route, self.next = route, 0

    def heading(self, step: int, pose: Pose, q: np.ndarray, peers: Peers) -> float:
        xy = pose.xy
        share = self._searching_share(peers)
        if share != self.share:
            self.share, self.block, self.route = share, self._block(*share), []
        if not self.route:
            self._plan(xy)
        heading, self.route, self.next = follow(self.route, self.next, xy, pose.heading_rad, self.capture_m)
        return heading


def capture_m(uav: UavSpec) -> float:
    """How near a lane's waypoint counts as reached: a turn radius, or half
    a footprint if that is more (the footprint has seen the lane's end)."""
    return max(uav.min_turn_radius_m, 0.5 * footprint_width_m(uav))


def follow(
    route: list[np.ndarray], i: int, xy: np.ndarray, heading_rad: float, capture: float
) -> tuple[float, list[np.ndarray], int]:
    """(heading, route, i): toward waypoint ``i`` of ``route``, the next one
    once within ``capture`` of it (or within twice that with it behind); past
    the last, the route is flown back."""
    to = route[i] - xy
    dist = float(np.hypot(to[0], to[1]))
    behind = float(np.dot(to, gd.heading_vector(heading_rad))) < 0.0
    if dist < capture or (behind and dist < 2.0 * capture):
        i += 1
        if i == len(route):  # the block is done: fly it back
            route, i = route[::-1], 1
        to = route[i] - xy
    return math.atan2(float(to[1]), float(to[0])), route, i


class RandomLegs:
    """Straight legs; a new heading back inside, drawn at the area's edge."""

    name: SearchName = "random"

    def __init__(self, sc: Scenario, uav: UavSpec, where: Where, grid: Grid) -> None:
        self.where, self.margin_m = where, 1.5 * uav.min_turn_radius_m
        self.rng = rng_for(sc.seed, "search", uav.id)
        self.wanted: float | None = None

    def note(self, step: int, poses: list[tuple[str, int, Pose]]) -> None:
        return None

    def heading(self, step: int, pose: Pose, q: np.ndarray, peers: Peers) -> float:
        xy, a = pose.xy, self.where.area
        x, y = float(xy[0]), float(xy[1])
        depth = min(a.distance_inside(x, y), self.where.zone.distance_inside(x, y))
        if depth < 0.0:  # outside: straight back in
            self.wanted = None
            return math.atan2(*reversed(tuple(containment(xy, self.where, self.margin_m))))
        if self.wanted is None:
            self.wanted = pose.heading_rad
        inward = containment(xy, self.where, self.margin_m)
        if depth < self.margin_m and float(np.dot(gd.heading_vector(self.wanted), inward)) <= 0.0:
            normal = math.atan2(float(inward[1]), float(inward[0]))
            self.wanted = gd.wrap_angle(normal + float(self.rng.uniform(-0.45, 0.45)) * math.pi)
        return self.wanted


class Coverage:
    """Ours: a map of where a target may be, searched swath by swath.

    Memory: ``mass[cell]``, how much of a target may be in the cell, 1
    everywhere at the start (nothing seen). Under the nadir footprint of any
    UAV this one knows of (its own pose every step; a peer's whenever a
    newer pose of it is known: the bundles carry them under every fusion
    strategy) the mass is multiplied by ``1 - alpha`` (0 with the chapter's
    sensor); every step it spreads as a diffusion of coefficient
    ``guidance.coverage_diffusion_m2ps`` (``swarm.core.diffusion``) within
    the region the UAV searches: its area and the flying zone, each grown
    by half a footprint (a UAV on their edge sees that far, and targets
    cross edges); none is outside, none crosses the region's edge. So a
    swept part refills from its unswept edges, as targets walk in, and not
    everywhere at once as the chapter's map does (its refill, eq. 14.5, is
    the chapter's law and stays). A peer's pose heard late is applied when
    it is heard.

    A cell's value is its mass, halved where a searching peer is nearer (a soft Voronoi
    split between the searchers) or ahead of a searching peer of a lower id
    (which breaks the tie of two UAVs at one point). A peer's footprint is
    taken with this UAV's camera angle. Each step the UAV scores sixteen
    straight swaths (a footprint wide, as long as the area's diagonal)
    around it: the sum of the values along each, every sample discounted by
    the distance flown to reach it, a turn counted as its arc; it heads for
    the best, blended with eq. 14.6's repulsion and containment.
    """

    name: SearchName = "coverage"
    DIRECTIONS = 16
    ACROSS = 5  # samples across a swath

    def __init__(self, sc: Scenario, uav: UavSpec, where: Where, grid: Grid) -> None:
        self.sc, self.where, self.grid, self.uav = sc, where, grid, uav
        self.width_m = footprint_width_m(uav)
        cx, cy = np.meshgrid(grid.centres_x, grid.centres_y)
        half = self.width_m / 2.0  # a UAV on the edge sees this far beyond it, and targets cross edges
        region = _grown(where.area, cx, cy, half) & _grown(where.zone, cx, cy, half)
        self.mass: np.ndarray = region.astype(float)
        self.diffusion = Diffusion(region, sc.guidance.coverage_diffusion_m2ps, sc.mission.dt_s, grid.cell_m)
        self.miss = 1.0 - sc.sensor.alpha  # what a look that sees nothing leaves of the mass
        self.spread_to = -1  # the last step the mass has spread to
        self.newest: dict[str, int] = {}  # uav id -> the step of its newest pose applied
        x0, y0, x1, y1 = bounding_box(where)
        self.reach_m = max(math.hypot(x1 - x0, y1 - y0), 4.0 * self.width_m)
        self.discount_m = max(0.5 * self.reach_m, 2.0 * self.width_m)
        along = np.arange(self.width_m / 2.0, self.reach_m, grid.cell_m)
        across = (np.arange(self.ACROSS) + 0.5) / self.ACROSS * self.width_m - self.width_m / 2.0
        self.along_m = np.repeat(along, self.ACROSS)
        self.across_m = np.tile(across, len(along))
        self.angles = np.arange(self.DIRECTIONS) * (2.0 * math.pi / self.DIRECTIONS)
        self.tan_half_fov = math.tan(math.radians(uav.camera.fov_deg) / 2.0)

    def note(self, step: int, poses: list[tuple[str, int, Pose]]) -> None:
        """Spread the mass to ``step``, then clear the circle inscribed in the
        nadir footprint (inside it whatever the heading) of each pose newer
        than the last applied of its UAV."""
        if step > self.spread_to:
            if self.spread_to >= 0:
                self.diffusion.spread(self.mass, step - self.spread_to)
            self.spread_to = step
        for uid, k, p in poses:
            if k <= self.newest.get(uid, -1):
                continue  # a pose applied already (or older): the same look again
            self.newest[uid] = k
            r = p.h_m * self.tan_half_fov
            rows, cols = self.grid.window((p.x_m, p.y_m), r)
            dx = self.grid.centres_x[cols] - p.x_m
            dy = self.grid.centres_y[rows] - p.y_m
            inside = dy[:, None] ** 2 + dx[None, :] ** 2 <= r * r
            view = self.mass[rows, cols]
            view[inside] *= self.miss

    def _values(self, step: int, pose: Pose, peers: Peers) -> np.ndarray:
        return self.mass

    def _ahead_of(self, p: Pose, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        """The samples in the swath a footprint wide straight ahead of pose ``p``."""
        c, s = math.cos(p.heading_rad), math.sin(p.heading_rad)
        along = (px - p.x_m) * c + (py - p.y_m) * s
        across = -(px - p.x_m) * s + (py - p.y_m) * c
        return np.asarray((along > 0.0) & (np.abs(across) <= self.width_m / 2.0))

    def _halvings(self, xy: np.ndarray, px: np.ndarray, py: np.ndarray, peers: Peers) -> np.ndarray:
        """How many times each sample's value is halved: once for each
        searching peer nearer to it (a soft split between the searchers), and
        once for each searching peer of a lower id whose swath ahead holds it
        (what it flies over next is its to see: the tie-break of two UAVs at
        one point)."""
        count = np.zeros(px.shape, dtype=np.int64)
        if len(peers.searching):
            own = np.hypot(px - xy[0], py - xy[1])
            others = np.asarray(peers.searching, dtype=float).reshape(-1, 2)
            d = np.hypot(px[None] - others[:, 0, None, None], py[None] - others[:, 1, None, None])
            count += (d < own[None]).sum(axis=0)
        for uid, p in peers.searching_poses:
            if uid < self.uav.id:
                count += self._ahead_of(p, px, py)
        return count

    def heading(self, step: int, pose: Pose, q: np.ndarray, peers: Peers) -> float:
        xy, g = pose.xy, self.sc.guidance
        value = self._values(step, pose, peers)
        c, s = np.cos(self.angles)[:, None], np.sin(self.angles)[:, None]
        px = xy[0] + c * self.along_m - s * self.across_m  # (directions, samples)
        py = xy[1] + s * self.along_m + c * self.across_m
        on_map = (px >= 0) & (py >= 0) & (px < self.grid.size_m[0]) & (py < self.grid.size_m[1])
        iy, ix = self.grid.index_of(px, py)
        v = np.where(on_map, value[iy, ix], 0.0)
        v = v * 0.5 ** self._halvings(xy, px, py, peers)  # halving by a power of two: exact
        turn = np.abs(np.array([gd.wrap_angle(a - pose.heading_rad) for a in self.angles]))
        flown = self.along_m[None, :] + self.uav.min_turn_radius_m * turn[:, None]
        scores = (v * np.exp(-flown / self.discount_m)).sum(axis=1)
        best = int(np.argmax(scores))
        v_g = gd.heading_vector(float(self.angles[best])) if scores[best] > 0.0 else np.zeros(2)
        v_uav = gd.repulsion_vector(xy, peers.positions, g.uav_comfort_m)
        v_c = containment(xy, self.where, g.boundary_comfort_m)
        return gd.search_heading(g.weights, v_g, v_uav, v_c, pose.heading_rad)


def _grown(area: SearchArea, x: np.ndarray, y: np.ndarray, grow_m: float) -> np.ndarray:
    """Which points lie within ``grow_m`` of the area (boolean array)."""
    if area.kind == "circle":
        cx, cy, r = area.circle()
        return np.asarray((x - cx) ** 2 + (y - cy) ** 2 <= (r + grow_m) ** 2)
    (x0, y0), (x1, y1) = area.rect()
    dx, dy = np.maximum(np.maximum(x0 - x, x - x1), 0.0), np.maximum(np.maximum(y0 - y, y - y1), 0.0)
    return np.asarray(np.hypot(dx, dy) <= grow_m)


STRATEGIES: dict[SearchName, type[Chapter] | type[Lawnmower] | type[RandomLegs] | type[Coverage]] = {
    "chapter": Chapter,
    "lawnmower": Lawnmower,
    "random": RandomLegs,
    "coverage": Coverage,
}


def make_search(sc: Scenario, uav: UavSpec, where: Where, grid: Grid) -> Search:
    """The scenario's search strategy for one UAV."""
    return STRATEGIES[sc.guidance.search](sc, uav, where, grid)
