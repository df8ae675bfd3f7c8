"""Guidance: eq. 14.6's vectors, the turn limit and the standoff orbit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.core import guidance as gd
from swarm.core.grid import Grid

GRID = Grid((2000.0, 2000.0), 20.0)
SEGMENTS = gd.Segments.build(80.0, 380.0, math.radians(36.0), 20.0)


def _field_with_bright_bearing(position: np.ndarray, heading: float, bearing_deg: float) -> np.ndarray:
    """A map of 0.1 with one wedge of 0.9 at ``bearing_deg`` from the heading."""
    q = np.full(GRID.shape, 0.1)
    cx, cy = np.meshgrid(GRID.centres_x, GRID.centres_y)
    ang = np.arctan2(cy - position[1], cx - position[0]) - heading
    rel = np.degrees(np.angle(np.exp(1j * ang)))
    q[np.abs(rel - bearing_deg) < 18.0] = 0.9
    return q


@pytest.mark.parametrize("bearing_deg, index", [(-72, 0), (-36, 1), (0, 2), (36, 3), (72, 4)])
def test_goal_vector_picks_the_best_segment(bearing_deg: float, index: int) -> None:
    pos, heading = np.array([1000.0, 1000.0]), math.radians(30.0)
    q = _field_with_bright_bearing(pos, heading, bearing_deg)
    v, pick = gd.goal_vector(pos, heading, SEGMENTS, GRID, q)
    assert pick == index
    got = math.degrees(math.atan2(v[1], v[0]) - heading)
    assert got == pytest.approx(bearing_deg, abs=3.0)
    assert np.hypot(*v) == pytest.approx(1.0)


def test_goal_vector_breaks_ties_toward_the_heading() -> None:
    q = np.full(GRID.shape, 0.5)
    v, pick = gd.goal_vector(np.array([1000.0, 1000.0]), 0.4, SEGMENTS, GRID, q)
    assert pick == 2
    assert math.atan2(v[1], v[0]) == pytest.approx(0.4, abs=1e-6)


def test_goal_vector_is_zero_when_nothing_scores() -> None:
    v, _ = gd.goal_vector(np.array([1000.0, 1000.0]), 0.0, SEGMENTS, GRID, np.zeros(GRID.shape))
    assert np.array_equal(v, np.zeros(2))


def test_segments_are_five_disjoint_wedges_of_the_right_size() -> None:
    pts = SEGMENTS.points
    assert pts.shape[0] == 5
    r = np.hypot(pts[..., 0], pts[..., 1])
    assert r.min() >= 80.0 and r.max() <= 380.0
    bearings = np.degrees(np.arctan2(pts[..., 1], pts[..., 0]))
    for i, centre in enumerate([-72, -36, 0, 36, 72]):
        assert np.all(np.abs(bearings[i] - centre) <= 18.0 + 1e-9)


@pytest.mark.parametrize(
    "heading, desired, expected",
    [
        (0.0, 1.0, 0.06),  # limited: 0.2 rad/s * 0.3 s
        (0.0, -1.0, -0.06),
        (0.0, 0.05, 0.05),  # within the limit: reached
        (3.1, -3.1, 3.1 + 0.06 - 2 * math.pi),  # turns the short way across +-pi
    ],
)
def test_limit_turn(heading: float, desired: float, expected: float) -> None:
    assert gd.limit_turn(heading, desired, 0.2, 0.3) == pytest.approx(expected, abs=1e-12)


def test_no_turn_exceeds_the_rate_limit() -> None:
    rng = np.random.default_rng(3)
    heading = 0.0
    for desired in rng.uniform(-math.pi, math.pi, 2000):
        new = gd.limit_turn(heading, float(desired), 0.2, 0.3)
        assert abs(gd.wrap_angle(new - heading)) <= 0.06 + 1e-12
        heading = new


def test_repulsion_points_away_and_ignores_far_uavs() -> None:
    me = np.array([0.0, 0.0])
    v = gd.repulsion_vector(me, [np.array([100.0, 0.0])], 400.0)
    assert v == pytest.approx([-1.0, 0.0])
    assert np.array_equal(gd.repulsion_vector(me, [np.array([500.0, 0.0])], 400.0), np.zeros(2))


def _circle(cx: float, cy: float, r: float):
    def inside(x: float, y: float) -> float:
        return r - math.hypot(x - cx, y - cy)

    def nearest(x: float, y: float) -> tuple[float, float]:
        d = math.hypot(x - cx, y - cy)
        if d <= r:
            return x, y
        return cx + (x - cx) * r / d, cy + (y - cy) * r / d

    return inside, nearest


def test_containment_points_back_inside_and_inward_near_the_edge() -> None:
    inside, nearest = _circle(0.0, 0.0, 500.0)
    outside = gd.containment_vector(np.array([800.0, 0.0]), inside, nearest, 200.0)
    assert outside == pytest.approx([-1.0, 0.0])
    near_edge = gd.containment_vector(np.array([0.0, 450.0]), inside, nearest, 200.0)
    assert near_edge == pytest.approx([0.0, -1.0], abs=1e-6)
    deep = gd.containment_vector(np.array([0.0, 0.0]), inside, nearest, 200.0)
    assert np.array_equal(deep, np.zeros(2))


def test_search_heading_is_the_weighted_sum_direction() -> None:
    w = (0.63, 0.26, 0.27, 0.03)
    psi = gd.search_heading(w, np.array([0.0, 1.0]), np.zeros(2), np.array([1.0, 0.0]), 0.0)
    assert psi == pytest.approx(math.atan2(0.63, 0.27 + 0.03))


def test_orbit_radius_formula_and_cap() -> None:
    assert gd.orbit_radius_m(100.0, 10.0, 20.0, 1e9) == pytest.approx(1.25 * 100 * 1.5**2)
    assert gd.orbit_radius_m(100.0, 10.0, 20.0, 200.0) == 200.0


def test_orbit_field_converges_to_the_circle() -> None:
    """Flying the field with the real turn limit ends on the standoff circle."""
    pos, heading, centre = np.array([900.0, 0.0]), math.pi, np.zeros(2)
    for _ in range(3000):
        desired = gd.orbit_heading(pos, centre, np.zeros(2), 200.0, 20.0)
        heading = gd.limit_turn(heading, desired, 0.2, 0.3)
        pos = pos + 6.0 * np.array([math.cos(heading), math.sin(heading)])
    radii = []
    for _ in range(300):
        desired = gd.orbit_heading(pos, centre, np.zeros(2), 200.0, 20.0)
        heading = gd.limit_turn(heading, desired, 0.2, 0.3)
        pos = pos + 6.0 * np.array([math.cos(heading), math.sin(heading)])
        radii.append(float(np.hypot(*pos)))
    assert abs(np.mean(radii) - 200.0) < 5.0
    assert max(abs(r - 200.0) for r in radii) < 15.0


def _repulsion_loop(position: np.ndarray, others: np.ndarray, comfort_m: float) -> np.ndarray:
    """v_UAV as a plain loop: each near UAV's term added to the total in turn."""
    total = np.zeros(2)
    for other in others:
        away = position - other
        d = float(np.hypot(away[0], away[1]))
        if d < comfort_m:
            direction = gd.unit(away) if d > 1e-9 else np.array([1.0, 0.0])
            total += direction * (1.0 - d / comfort_m)
    return gd.unit(total)


def test_repulsion_has_the_bits_of_a_loop_over_the_near_uavs() -> None:
    """Random swarms, clustered and spread, with UAVs on top of this one or
    nearly: the vectorised sum is the loop's, bit for bit."""
    rng = np.random.default_rng(17)
    for i in range(3000):
        n = int(rng.integers(0, 40))
        me = rng.uniform(0, 2000, 2)
        others = rng.uniform(0, 2000, (n, 2)) if i % 3 else me + rng.normal(0, 150, (n, 2))
        if n and i % 7 == 0:
            others[0] = me
        if n > 1 and i % 11 == 0:
            others[1] = me + [1e-10, 0.0]
        comfort_m = float(rng.choice([100.0, 400.0, 1000.0]))
        got = gd.repulsion_vector(me, others, comfort_m)
        assert got.tobytes() == _repulsion_loop(me, others, comfort_m).tobytes(), i
