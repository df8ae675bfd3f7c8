"""The search strategies (agents/search.py, ``guidance.search``) and the
switch rule (``tracking.switch``), checked by their principles, not by their
trajectories: bounds are loose enough for tuning, tight enough that a broken
strategy (one circling in place, ignoring its area, or flying with its twin)
fails. Every run is seeded by its scenario; "seen" is the camera's nadir
footprint along the flown track (tests/helpers_search.py).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import helpers_search as h
import numpy as np
import pytest

from agents.belief import BeliefModel
from agents.brain import AgentBrain
from agents.search import Coverage, Lawnmower, Peers, Where, footprint_width_m, lanes
from swarm.config.types import SearchArea, UavSpec
from swarm.drivers.lockstep import RunResult, run_inproc
from swarm.protocol.records import Pose

BASE = h.scenario(h.ONE_UAV, h.NO_TARGETS, h.SMALL_RECT)
ZONE = h.zone_of(BASE)  # [100, 100] - [2460, 1420]
R_TURN = BASE.uavs[0].min_turn_radius_m


def _uav(altitude_m: float) -> UavSpec:
    return dataclasses.replace(BASE.uavs[0], altitude_m=altitude_m)


# --- 1. lawnmower lanes ------------------------------------------------------

AREAS = {
    "rect in the zone's corner": SearchArea("rect", min_m=(100.0, 100.0), max_m=(1100.0, 700.0)),
    "tall rect (lanes along y)": SearchArea("rect", min_m=(1500.0, 200.0), max_m=(2000.0, 1400.0)),
    "rect cut by the zone": SearchArea("rect", min_m=(0.0, 0.0), max_m=(900.0, 500.0)),
    "circle": SearchArea("circle", center_m=(620.0, 760.0), radius_m=500.0),
    "circle cut by the zone": SearchArea("circle", center_m=(300.0, 300.0), radius_m=400.0),
}
ALTITUDES = [239.0, 150.0]  # footprints about 254 m and 160 m wide


def _chebyshev_to_segment(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Max-norm distance from points to an axis-parallel segment: a point is
    in the footprint swept along the lane iff this is <= half its width."""
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    return np.asarray(np.maximum(np.maximum(lo - points, points - hi), 0.0).max(axis=1))


def _inside(area: SearchArea, xy: np.ndarray, tol: float = 1e-6) -> bool:
    return area.distance_inside(float(xy[0]), float(xy[1])) >= -tol


@pytest.mark.parametrize("altitude_m", ALTITUDES)
@pytest.mark.parametrize("name", list(AREAS))
def test_lawnmower_lanes_cover_the_area(name: str, altitude_m: float) -> None:
    """Lanes are parallel, in order across the area, at most a footprint
    apart, end inside the zone and within half a footprint of the area (a
    circle's lane is the widest chord of its band, so its ends may stand
    outside the circle by less than that), and the footprint swept along
    them covers every point of the area (within the zone). A planner that cut
    lanes wider than the footprint, left a strip along an edge, cut a
    circle's chords too short, or ignored the zone fails."""
    area, width = AREAS[name], footprint_width_m(_uav(altitude_m))
    ls = lanes(Where(area, ZONE, 0, 1), width)
    assert ls, "no lanes"
    along_x = all(abs(a[1] - b[1]) < 1e-9 for a, b in ls)
    assert along_x or all(abs(a[0] - b[0]) < 1e-9 for a, b in ls), "lanes are not parallel to an axis"
    across = np.array([a[1] if along_x else a[0] for a, _ in ls])
    assert np.all(np.diff(across) > 0), "lanes are not in order across the area"
    assert np.all(np.diff(across) <= width * (1 + 1e-9)), f"lanes {np.diff(across).max():.1f} m apart, footprint {width:.1f} m"
    for a, b in ls:
        for end in (a, b):
            assert _inside(area, end, width / 2) and _inside(ZONE, end), f"lane end {end} outside the area or the zone"
    xs, ys = np.meshgrid(np.arange(0.0, 2561.0, 5.0), np.arange(0.0, 1521.0, 5.0))
    inside = area.contains(xs, ys) & ZONE.contains(xs, ys)
    points = np.c_[xs[inside], ys[inside]]
    d = np.min([_chebyshev_to_segment(points, a, b) for a, b in ls], axis=0)
    worst = int(np.argmax(d))
    assert d[worst] <= width / 2 * 1.02, (
        f"{np.mean(d > width / 2 * 1.02):.1%} of the area out of the lanes' footprint; "
        f"worst {tuple(points[worst])}, {d[worst]:.0f} m from every lane (half footprint {width / 2:.0f} m)"
    )


@pytest.mark.parametrize("name", ["rect in the zone's corner", "circle"])
def test_lawnmower_blocks_partition_the_lanes(name: str) -> None:
    """k UAVs sharing an area take contiguous blocks that together are the
    lanes, each lane in exactly one block; with more UAVs than lanes nobody is
    idle. A split that gave two UAVs the same lanes, or left lanes to nobody,
    fails."""
    area, uav = AREAS[name], _uav(150.0)
    grid = BeliefModel.from_scenario(BASE).grid

    def key(lane: tuple[np.ndarray, np.ndarray]) -> tuple[float, ...]:
        return tuple(np.round(np.r_[lane[0], lane[1]], 6))

    all_lanes = [key(lane) for lane in lanes(Where(area, ZONE, 0, 1), footprint_width_m(uav))]
    n = len(all_lanes)
    assert n >= 3
    for k in range(1, n + 3):
        blocks = [[key(lane) for lane in Lawnmower(BASE, uav, Where(area, ZONE, r, k), grid).block] for r in range(k)]
        assert all(blocks), f"{k} sharers: a UAV got no lane"
        if k <= n:
            assert [lane for b in blocks for lane in b] == all_lanes, f"{k} sharers: blocks are not a partition in order"
        else:
            assert {lane for b in blocks for lane in b} == set(all_lanes), f"{k} sharers: some lane left out"


# --- 2. lawnmower, one UAV ---------------------------------------------------

def _lawnmower_alone() -> tuple[str, ...]:
    passes = h.lawnmower_pass_s(BASE, BASE.uavs[0], BASE.search_areas[0])
    return ("guidance.search=lawnmower", h.ONE_UAV, h.NO_TARGETS, h.SMALL_RECT,
            f"mission.duration_s={math.ceil(2.0 * passes + 60.0)}")  # two passes and the flight in


def test_a_lone_lawnmower_sees_its_area_and_stays_in_it() -> None:
    """One UAV over a 1000 m x 600 m rect, for about two passes: its nadir
    footprint covers >= 95 % of the area's cells, the second half of the run
    alone >= 80 % (it keeps going back and forth), and once in the area it
    never goes more than 2 min turn radii out of the flying zone or the area.
    A UAV circling in place, stopping after one pass, or flying off fails."""
    overrides = _lawnmower_alone()
    sc, result = h.scenario(*overrides), h.run(*overrides)
    uav, area = sc.uavs[0], sc.search_areas[0]
    xyh = h.track(result, "uav-1")
    cells = h.area_cells(sc, area)
    first = h.first_seen_s(sc, uav, xyh, cells)
    assert np.isfinite(first).mean() >= 0.95, f"saw {np.isfinite(first).mean():.1%} of the area"
    half = len(xyh) // 2
    again = np.isfinite(h.first_seen_s(sc, uav, xyh[half:], cells)).mean()
    assert again >= 0.80, f"saw {again:.1%} of the area in the second half of the run"
    inside = xyh[h.entered_step(result, "uav-1"):, :2]
    assert h.outside_m(inside, h.zone_of(sc)) <= 2 * R_TURN, f"{h.outside_m(inside, h.zone_of(sc)):.0f} m out of the zone"
    assert h.outside_m(inside, area) <= 2 * R_TURN, f"{h.outside_m(inside, area):.0f} m out of the area"


# --- 3. random ---------------------------------------------------------------

RANDOM = ("guidance.search=random", h.ONE_UAV, h.NO_TARGETS, h.SMALL_RECT, "mission.duration_s=900")


def test_random_legs_stay_in_the_area_fly_straight_and_cover_it() -> None:
    """Over 15 minutes in the 1000 m x 600 m rect, once in it: never more than
    3 min turn radii out of the area nor 2 out of the flying zone; flying
    straight much of the time (>= 30 % of steps with no heading change: legs are short in 600 m), on
    legs of many headings (>= 6 distinct); seeing >= 80 % of the area. A
    strategy ignoring the area, circling, or bouncing on one line fails."""
    sc, result = h.scenario(*RANDOM), h.run(*RANDOM)
    xyh = h.track(result, "uav-1")[h.entered_step(result, "uav-1"):]
    area = sc.search_areas[0]
    assert h.outside_m(xyh[:, :2], area) <= 3 * R_TURN, f"{h.outside_m(xyh[:, :2], area):.0f} m out of the area"
    out_zone = h.outside_m(xyh[:, :2], h.zone_of(sc))
    assert out_zone <= 2 * R_TURN, f"{out_zone:.0f} m out of the zone"
    turn = np.abs(np.angle(np.exp(1j * np.diff(xyh[:, 2]))))
    straight = turn < 1e-3
    assert straight.mean() >= 0.3, f"straight on {straight.mean():.0%} of the steps"
    legs = {round(float(hd) / 0.2) for hd, s in zip(np.angle(np.exp(1j * xyh[1:, 2])), straight) if s}
    assert len(legs) >= 6, f"legs on {len(legs)} headings only"
    seen = np.isfinite(h.first_seen_s(sc, sc.uavs[0], xyh, h.area_cells(sc, area))).mean()
    assert seen >= 0.80, f"saw {seen:.1%} of the area"


def test_random_legs_follow_the_seed() -> None:
    """The same seed gives the same track; another seed another one (apart by
    more than a footprint somewhere). A strategy drawing from global state, or
    not from the run's seed, fails."""
    short = (*RANDOM[:-1], "mission.duration_s=300")
    a = h.track(run_inproc(h.scenario(*short)), "uav-1")
    b = h.track(run_inproc(h.scenario(*short)), "uav-1")
    c = h.track(run_inproc(h.scenario(*short, "seed=2")), "uav-1")
    assert np.array_equal(a, b)
    assert np.hypot(*(a[:, :2] - c[:, :2]).T).max() > footprint_width_m(BASE.uavs[0])


# --- 4. coverage -------------------------------------------------------------

def _rotated(points: np.ndarray, pose: Pose) -> np.ndarray:
    """Points in the UAV's frame: (along the heading, across it)."""
    d = points - pose.xy
    c, s = math.cos(pose.heading_rad), math.sin(pose.heading_rad)
    return np.c_[d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c]


@pytest.mark.parametrize("heading_deg", [0.0, 45.0])
def test_coverage_note_clears_the_footprint_and_the_mass_refills_from_its_edge(heading_deg: float) -> None:
    """``Coverage.note`` of a pose at step k: the cells well inside its nadir
    footprint are worth ~0 at k; no cell beyond the footprint (by more than
    a cell) is touched; noting the pose again, or an older pose of the same
    UAV, changes nothing. Then, step by step with nothing seen, the mass
    flows back in: the footprint's rim refills before its centre, every
    cell rises, none above 1, and the blur loses no mass. A memory that
    marks the wrong cells, cells never under the camera, refills everywhere
    at once, loses mass, or lets a stale pose clear a cell again fails."""
    sc = h.scenario("guidance.search=coverage", h.ONE_UAV, h.NO_TARGETS, h.SMALL_RECT)
    uav, grid = sc.uavs[0], BeliefModel.from_scenario(sc).grid
    cov = Coverage(sc, uav, Where(sc.search_areas[0], h.zone_of(sc), 0, 1), grid)
    nobody = Peers(np.zeros((0, 2)))
    cx, cy = np.meshgrid(grid.centres_x, grid.centres_y)
    centres = np.c_[cx.ravel(), cy.ravel()]
    pose, k, width = Pose(600.0, 400.0, uav.altitude_m, math.radians(heading_deg)), 50, footprint_width_m(uav)
    before = cov._values(k, pose, nobody).ravel().copy()
    rel = np.abs(_rotated(centres, pose)).max(axis=1)
    dist = np.hypot(*(centres - pose.xy).T)
    core, beyond = rel <= 0.3 * width, rel > width / 2 + grid.cell_m
    centre, rim = dist <= 2 * grid.cell_m, (dist > 0.3 * width) & (dist <= 0.35 * width)
    assert np.all(before[core] == 1.0), "never-seen cells in the area are not worth 1"
    cov.note(k, [("uav-1", k, pose)])
    now = cov._values(k, pose, nobody).ravel().copy()
    assert now[core].max() < 1e-9
    touched = np.flatnonzero(beyond & (np.abs(now - before) > 1e-12))
    assert len(touched) == 0, (
        f"{len(touched)} cells beyond the footprint marked seen, up to "
        f"{rel[touched].max():.0f} m from the UAV in its frame (half footprint {width / 2:.0f} m)"
    )
    marked = cov.mass.copy()
    cov.note(k, [("uav-1", k, pose), ("uav-1", k - 20, pose)])
    assert np.array_equal(cov.mass, marked), "noting the same or an older pose changed the memory"
    values, total = [now], cov.mass.sum()
    for dk in range(1, 101):
        cov.note(k + dk, [("uav-1", k, pose)])  # the same stale pose: it must not clear again
        if dk in (1, 10, 100):
            values.append(cov._values(k + dk, pose, nobody).ravel().copy())
    assert cov.mass.sum() == pytest.approx(total, rel=1e-9), "the spread lost or made mass"
    for older, newer in zip(values, values[1:]):
        assert np.all(newer[core] > older[core])
    assert values[1][rim].mean() > 2 * values[1][centre].mean() > 0.0, "the rim does not refill first"
    assert values[-1].max() <= 1.0 + 1e-12 and values[-1][core].min() > 0.2


def _coverage_alone() -> tuple[tuple[str, ...], float]:
    budget = 1.5 * h.lawnmower_pass_s(BASE, BASE.uavs[0], BASE.search_areas[0])
    overrides = ("guidance.search=coverage", h.ONE_UAV, h.NO_TARGETS, h.SMALL_RECT,
                 f"mission.duration_s={math.ceil(budget + 60.0)}")
    return overrides, budget


def test_a_lone_coverage_uav_sees_its_area_in_one_and_a_half_lawnmower_passes() -> None:
    """One UAV over the 1000 m x 600 m rect: from the step it enters the area,
    its nadir footprint covers >= 90 % of the area's cells within 1.5 times
    the time one lawnmower pass takes (lanes flown at speed, U-turns at the
    minimum radius). A strategy that circles, revisits what it saw, or keeps
    off the area's edges fails."""
    overrides, budget = _coverage_alone()
    sc, result = h.scenario(*overrides), h.run(*overrides)
    xyh = h.track(result, "uav-1")
    first = h.first_seen_s(sc, sc.uavs[0], xyh, h.area_cells(sc, sc.search_areas[0]))
    t_in = h.entered_step(result, "uav-1") * sc.mission.dt_s
    t90 = h.time_to_fraction_s(first, 0.9) - t_in
    assert t90 <= budget, (
        f"90 % seen {t90:.0f} s after entering (budget {budget:.0f} s); "
        f"{np.mean(first - t_in <= budget):.1%} by the budget, {np.isfinite(first).mean():.1%} by the end"
    )


@pytest.mark.parametrize("altitudes", [(150, 180), (239, 239)], ids=["default altitudes", "identical twins"])
def test_two_coverage_uavs_from_one_start_split_up(altitudes: tuple[int, int]) -> None:
    """Two UAVs launched from the same point with the same heading into one
    1600 m x 900 m area: over the second half of a 300 s run their mean
    distance is at least 1.5 footprint widths. Identical twins (same altitude
    too) are the hard case: only their ids tell them apart. Two UAVs flying
    the same swaths together fail."""
    uavs = ", ".join(f'{{id="uav-{i}", position_m=[0, 0], heading_deg=45, altitude_m={a}}}' for i, a in enumerate(altitudes, 1))
    overrides = ("guidance.search=coverage", f"uavs=[{uavs}]", h.NO_TARGETS, h.WIDE_RECT, "mission.duration_s=300")
    sc, result = h.scenario(*overrides), h.run(*overrides)
    a, b = h.track(result, "uav-1")[:, :2], h.track(result, "uav-2")[:, :2]
    half = len(a) // 2
    mean = float(np.hypot(*(a[half:] - b[half:]).T).mean())
    width = max(footprint_width_m(u) for u in sc.uavs)
    assert mean >= 1.5 * width, f"mean distance {mean:.0f} m over the second half, footprint {width:.0f} m"


# --- 5. determinism ------------------------------------------------------------

@pytest.mark.parametrize("search", ["chapter", "lawnmower", "random", "coverage"])
def test_every_strategy_gives_the_same_timeline_twice(search: str) -> None:
    """Two in-process runs of one scenario (two UAVs sharing an area, a target
    on their path, three drawn from the seed) give equal timeline rows and
    summaries. A strategy with hidden state across runs, global randomness or
    iteration over unordered sets fails."""
    sc = h.scenario(f"guidance.search={search}", h.WIDE_RECT, "mission.duration_s=90", "target_draw.count=3",
                    'targets=[{id="t1", position_m=[130, 130], motion="constant_velocity", velocity_mps=[0, 0]}]')
    a, b = run_inproc(sc), run_inproc(sc)
    assert h.first_difference(a.recorder.rows, b.recorder.rows) is None, h.first_difference(a.recorder.rows, b.recorder.rows)
    sa, sb = a.summary(), b.summary()
    del sa["wall_time_s"], sb["wall_time_s"]
    assert sa == sb


# --- 6. the switch rule ----------------------------------------------------------

STILL = 'motion="constant_velocity", velocity_mps=[0, 0]'
T_NEAR = (130.0, 130.0)  # on the 45 deg line from the origin: under the footprint within seconds, whatever the strategy
SEARCHES = ["chapter", "lawnmower", "random", "coverage"]


def _detections(result: RunResult, uid: str, tid: str) -> list[float]:
    return [row["t_s"] for row in result.recorder.rows if tid in row["detected"].get(uid, [])]


def _track_near(brain: AgentBrain, track_ids: Sequence[str], xy: tuple[float, float]) -> bool:
    """Some of ``track_ids`` is a confirmed track of ``brain`` within 30 m of ``xy``."""
    tracks = {t.id: t for t in brain.confirmed_tracks()}
    return any(tid in tracks and math.dist(tracks[tid].x[:2], xy) < 30.0 for tid in track_ids)


@pytest.mark.parametrize("search", SEARCHES)
def test_on_detection_the_detecting_uav_turns_to_tracking_at_once(search: str) -> None:
    """on_detection, one still target in front of uav-1, uav-2 far away: uav-1
    is in target_tracking within 3 s of its first detection and stays there to
    the end, ``brain.tracked`` holding the target's track; uav-2, which never
    detects it, keeps searching although it hears of the track. A rule that
    waited, dropped the track, or made every UAV that hears of a track chase
    it fails."""
    overrides = (f"guidance.search={search}", "tracking.switch=on_detection", "mission.duration_s=60",
                 'uavs=[{id="uav-1", position_m=[0, 0], heading_deg=45, altitude_m=150},'
                 ' {id="uav-2", position_m=[2560, 1520], heading_deg=225, altitude_m=180}]',
                 f'targets=[{{id="t1", position_m=[{T_NEAR[0]}, {T_NEAR[1]}], {STILL}}}]')
    result, log = h.run_watched(*overrides)
    dt = result.recorder.scenario.mission.dt_s
    seen_at = _detections(result, "uav-1", "t1")
    assert seen_at, "uav-1 never detected the target"
    assert not _detections(result, "uav-2", "t1")
    tracking = [k for k, step in enumerate(log) if step["uav-1"][0] == "target_tracking"]
    assert tracking and tracking[0] * dt <= seen_at[0] + 3.0, f"detected at {seen_at[0]} s, tracking from {tracking[:1]}"
    assert all(step["uav-1"][0] == "target_tracking" for step in log[tracking[0]:])
    brain = result.brains["uav-1"]
    assert brain.tracked and _track_near(brain, brain.tracked, T_NEAR)
    assert all(step["uav-2"][0] != "target_tracking" for step in log)


@pytest.mark.parametrize("search", SEARCHES)
@pytest.mark.parametrize("switch", ["on_detection", "by_assignment"])
def test_one_target_under_both_uavs(switch: str, search: str) -> None:
    """Both UAVs leave the origin at 45 deg (the default altitudes) over one
    still target on their common path, and both detect it. on_detection:
    both end in target_tracking, each holding the target's track (two UAVs
    on one target, the chapter's rule). by_assignment: never more than one
    UAV tracks (one target, one group), and one does at the end; the other
    searches. A by_assignment that let both chase it, or an on_detection that
    let only one, fails."""
    overrides = (f"guidance.search={search}", f"tracking.switch={switch}", "mission.duration_s=60",
                 f'targets=[{{id="t1", position_m=[{T_NEAR[0]}, {T_NEAR[1]}], {STILL}}}]')
    result, log = h.run_watched(*overrides)
    ids = sorted(log[-1])
    assert len(ids) == 2 and all(_detections(result, uid, "t1") for uid in ids), "both UAVs should see the target"
    if switch == "on_detection":
        assert all(log[-1][uid][0] == "target_tracking" for uid in ids)
        for uid in ids:
            brain = result.brains[uid]
            assert brain.tracked and _track_near(brain, brain.tracked, T_NEAR), uid
    else:
        trackers = [sum(step[uid][0] == "target_tracking" for uid in ids) for step in log]
        assert max(trackers) == 1 and trackers[-1] == 1
        assert sorted(log[-1][uid][0] for uid in ids)[-1] == "target_tracking"  # one tracks, the other searches
        assert sorted(log[-1][uid][0] for uid in ids)[0] in ("fly_to_search_area", "global_search")


@pytest.mark.parametrize("switch", ["on_detection", "by_assignment"])
def test_two_targets_each_uav_tracks_its_own(switch: str) -> None:
    """uav-1 and uav-2 start at opposite lower corners, each over its own
    still target: under either rule each ends tracking the target it found,
    and only that one (its group under by_assignment, ``tracked`` under
    on_detection). A rule that sent both UAVs to one target, or made a UAV
    track one it never saw, fails."""
    t1, t2 = (130.0, 130.0), (2430.0, 130.0)
    overrides = (f"tracking.switch={switch}", "tracking.min_searchers=0", "mission.duration_s=60",  # every UAV may track
                 'uavs=[{id="uav-1", position_m=[0, 0], heading_deg=45, altitude_m=150},'
                 ' {id="uav-2", position_m=[2560, 0], heading_deg=135, altitude_m=180}]',
                 f'targets=[{{id="t1", position_m=[{t1[0]}, {t1[1]}], {STILL}}},'
                 f' {{id="t2", position_m=[{t2[0]}, {t2[1]}], {STILL}}}]')
    result, log = h.run_watched(*overrides)
    assert _detections(result, "uav-1", "t1") and _detections(result, "uav-2", "t2")
    for uid, own, other in (("uav-1", t1, t2), ("uav-2", t2, t1)):
        brain = result.brains[uid]
        assert log[-1][uid][0] == "target_tracking", uid
        held = brain.tracked if switch == "on_detection" else brain.assignment.get(uid, ())
        assert _track_near(brain, held, own) and not _track_near(brain, held, other), (uid, held)


@pytest.mark.parametrize("switch", ["on_detection", "by_assignment"])
def test_the_chapter_joins_a_target_another_uav_tracks_under_its_own_rule(switch: str) -> None:
    """uav-1 starts over a still target and tracks it at once; uav-2 starts in
    the far corner of their one search area. Under on_detection the chapter's goal vector points at the
    target (the map says a target is there, q > 0.5), so uav-2 flies to it and
    tracks it too; under by_assignment the target is uav-1's group and uav-2
    keeps searching elsewhere. A chapter strategy blind to the imprint (uav-2
    never comes), or one pulled to it under by_assignment, fails."""
    t1 = (130.0, 130.0)
    overrides = ("guidance.search=chapter", f"tracking.switch={switch}", "mission.duration_s=150",
                 'search_areas=[{kind="rect", min_m=[100, 100], max_m=[2460, 1420]}]',  # one area: the target is in both
                 'uavs=[{id="uav-1", position_m=[0, 0], heading_deg=45, altitude_m=150},'
                 ' {id="uav-2", position_m=[2460, 1420], heading_deg=225, altitude_m=180}]',
                 f'targets=[{{id="t1", position_m=[{t1[0]}, {t1[1]}], {STILL}}}]')
    result, log = h.run_watched(*overrides)
    xy2 = h.track(result, "uav-2")
    closest_m = float(np.min(np.hypot(xy2[:, 0] - t1[0], xy2[:, 1] - t1[1])))
    if switch == "on_detection":
        assert closest_m < 300.0 and log[-1]["uav-2"][0] == "target_tracking"
    else:
        assert all(step["uav-2"][0] != "target_tracking" for step in log)
