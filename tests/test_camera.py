"""Pan-tilt camera footprint (chapter section 14.2, Fig. 14.3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.bench.transcription import transcription_footprint_update
from swarm.core.camera import (
    CameraPose,
    footprint_cells,
    footprint_polygon,
    ground_radius_m,
    look_angles,
    seen,
    wrap_pi,
)
from swarm.core.grid import Grid
from swarm.core.probmap import bayes_no_detection

FOV = math.radians(56.0)  # Table 14.1
RANGE = 300.0  # Table 14.1
GRID = Grid((2560.0, 1520.0), 20.0)  # the chapter's 128 x 76 map
HALF = 150.0 * math.tan(FOV / 2)  # half side of the nadir square at h = 150


def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _centroid(poly: np.ndarray) -> np.ndarray:
    x, y = poly[:, 0], poly[:, 1]
    c = x * np.roll(y, -1) - np.roll(x, -1) * y
    a = 0.5 * c.sum()
    return np.array([((x + np.roll(x, -1)) * c).sum(), ((y + np.roll(y, -1)) * c).sum()]) / (6 * a)


def _rot(theta: float) -> np.ndarray:
    return np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])


def _sorted_rows(a: np.ndarray) -> np.ndarray:
    return a[np.lexsort((a[:, 1], a[:, 0]))]


# --- nadir -------------------------------------------------------------------


def test_ground_radius() -> None:
    assert ground_radius_m(150.0, 300.0) == pytest.approx(math.sqrt(300**2 - 150**2))
    assert ground_radius_m(300.0, 300.0) == 0.0
    assert ground_radius_m(400.0, 300.0) == 0.0


@pytest.mark.parametrize("heading_deg", [0.0, 30.0, -110.0])
def test_nadir_footprint_is_the_square(heading_deg: float) -> None:
    heading = math.radians(heading_deg)
    pose = CameraPose(1000.0, 700.0, 150.0, heading, 0.0, 0.0)
    poly = footprint_polygon(pose, FOV, RANGE)
    assert poly.shape == (4, 2)
    corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float) * HALF
    expected = corners @ _rot(heading).T + np.array([1000.0, 700.0])
    np.testing.assert_allclose(_sorted_rows(poly), _sorted_rows(expected), atol=1e-9)
    assert _signed_area(poly) == pytest.approx((2 * HALF) ** 2)  # > 0: counter-clockwise


@pytest.mark.parametrize(
    "xy, heading_deg",
    [((1000.0, 700.0), 0.0), ((1013.0, 707.0), 0.0), ((1000.0, 700.0), 30.0), ((1291.0, 433.0), 75.0)],
)
def test_nadir_cell_count_matches_the_square_area(xy: tuple[float, float], heading_deg: float) -> None:
    pose = CameraPose(xy[0], xy[1], 150.0, math.radians(heading_deg), 0.0, 0.0)
    cells = footprint_cells(GRID, pose, FOV, RANGE)
    side = 2 * HALF
    expected = side * side / GRID.cell_m**2  # ~ 63.6 cells
    assert abs(len(cells) - expected) <= 4 * side / GRID.cell_m  # boundary cells
    assert len(np.unique(cells)) == len(cells)


def test_nadir_square_cut_by_the_range_circle() -> None:
    h = 250.0
    half = h * math.tan(FOV / 2)  # 132.9: the corners (188 m) lie beyond 165.8 m
    radius = ground_radius_m(h, RANGE)
    assert half < radius < half * math.sqrt(2)
    pose = CameraPose(800.0, 600.0, h, 0.0, 0.0, 0.0)
    poly = footprint_polygon(pose, FOV, RANGE)
    rel = poly - np.array([800.0, 600.0])
    dist = np.hypot(rel[:, 0], rel[:, 1])
    assert np.all(dist <= radius + 1e-6)
    assert np.sum(np.abs(dist - radius) < 1e-6) >= 8
    assert np.all(np.abs(rel) <= half + 1e-9)  # nothing outside the square
    # the exact crossings of the square's sides with the circle are vertices
    cross = math.sqrt(radius**2 - half**2)
    for sx, sy in [(1, 1), (1, -1), (-1, 1), (-1, -1)]:
        for p in [(sx * half, sy * cross), (sx * cross, sy * half)]:
            assert np.min(np.hypot(rel[:, 0] - p[0], rel[:, 1] - p[1])) < 1e-6
    assert _signed_area(poly) > 0.0
    assert _signed_area(poly) < (2 * half) ** 2


# --- tilted --------------------------------------------------------------------


@pytest.mark.parametrize("heading_deg, pan_deg", [(0.0, 0.0), (90.0, -45.0), (200.0, 30.0)])
def test_tilted_footprint_is_a_trapezoid_further_out(heading_deg: float, pan_deg: float) -> None:
    phi = math.radians(heading_deg + pan_deg)
    heading, pan = math.radians(heading_deg), math.radians(pan_deg)
    pose = CameraPose(1200.0, 700.0, 150.0, heading, pan, math.radians(30.0))
    poly = footprint_polygon(pose, FOV, 1000.0)  # range far enough not to cut it
    assert poly.shape == (4, 2)
    rel = poly - np.array([1200.0, 700.0])
    along = rel @ np.array([math.cos(phi), math.sin(phi)])
    order = np.argsort(along)
    near, far = rel[order[:2]], rel[order[2:]]
    assert along[order[1]] == pytest.approx(along[order[0]])  # edges across the azimuth
    assert np.linalg.norm(far[0] - far[1]) > np.linalg.norm(near[0] - near[1])
    assert along.min() == pytest.approx(150.0 * math.tan(math.radians(2.0)))
    assert along.max() == pytest.approx(150.0 * math.tan(math.radians(58.0)))
    c = _centroid(poly) - np.array([1200.0, 700.0])
    assert np.hypot(*c) > 50.0
    assert math.atan2(c[1], c[0]) == pytest.approx(wrap_pi(phi), abs=1e-9)


def test_points_behind_a_tilted_camera_are_not_seen() -> None:
    phi = math.radians(40.0)
    pose = CameraPose(500.0, 500.0, 150.0, phi, 0.0, math.radians(45.0))
    ahead = np.array([math.cos(phi), math.sin(phi)])
    behind = np.array([500.0, 500.0]) - np.outer([1.0, 20.0, 150.0, 250.0], ahead)
    assert not seen(behind, pose, FOV, RANGE).any()
    assert seen(np.array([500.0, 500.0]) + 150.0 * ahead[None, :], pose, FOV, RANGE).all()


def test_view_reaching_the_horizon_is_bounded_by_range() -> None:
    # tilt 80 deg + half fov 28 deg: the pyramid holds upward directions
    pose = CameraPose(1000.0, 700.0, 150.0, 0.0, 0.0, math.radians(80.0))
    poly = footprint_polygon(pose, FOV, RANGE)
    rel = poly - np.array([1000.0, 700.0])
    assert np.all(np.hypot(rel[:, 0], rel[:, 1]) <= ground_radius_m(150.0, RANGE) + 1e-6)
    assert rel[:, 0].min() > 0.0  # all ahead
    far = np.array([[1000.0 + 250.0, 700.0]])  # beyond the old 'far edge', within range
    assert seen(far, pose, FOV, RANGE).all()
    assert not seen(far + [[60.0, 0.0]], pose, FOV, RANGE).any()  # beyond range


def test_nothing_seen_gives_an_empty_polygon_and_no_cells() -> None:
    pose = CameraPose(1000.0, 700.0, 350.0, 0.0, 0.0, 0.0)  # range < altitude
    assert footprint_polygon(pose, FOV, RANGE).shape == (0, 2)
    assert footprint_cells(GRID, pose, FOV, RANGE).shape == (0,)


@pytest.mark.parametrize(
    "tilt_deg, pan_deg, h",
    [(0.0, 0.0, 150.0), (35.0, 60.0, 150.0), (60.0, -120.0, 180.0), (80.0, 10.0, 150.0)],
)
def test_polygon_area_matches_fine_sampling_of_seen(tilt_deg: float, pan_deg: float, h: float) -> None:
    pose = CameraPose(0.0, 0.0, h, 0.4, math.radians(pan_deg), math.radians(tilt_deg))
    poly = footprint_polygon(pose, FOV, RANGE, samples=720)
    r = ground_radius_m(h, RANGE)
    xs = np.arange(-r, r, 1.0) + 0.5
    xx, yy = np.meshgrid(xs, xs)
    n = int(seen(np.column_stack([xx.ravel(), yy.ravel()]), pose, FOV, RANGE).sum())
    assert _signed_area(poly) == pytest.approx(n, rel=0.01)


# --- pointing ------------------------------------------------------------------


@pytest.mark.parametrize(
    "heading_deg, target",
    [
        (0.0, (700.0, 500.0)),
        (45.0, (420.0, 650.0)),
        (170.0, (350.0, 340.0)),
        (-90.0, (540.0, 430.0)),
        (0.0, (500.0, 500.0)),  # straight below
    ],
)
def test_look_angles_point_the_axis_at_the_target(heading_deg: float, target: tuple[float, float]) -> None:
    heading = math.radians(heading_deg)
    pan, tilt = look_angles((500.0, 500.0, 150.0), heading, target)
    assert -math.pi < pan <= math.pi and 0.0 <= tilt < math.pi / 2
    pose = CameraPose(500.0, 500.0, 150.0, heading, pan, tilt)
    assert seen(np.array([target]), pose, FOV, RANGE).all()
    phi = heading + pan  # the axis meets the ground h tan(tilt) ahead along phi
    hit = np.array([500.0, 500.0]) + 150.0 * math.tan(tilt) * np.array([math.cos(phi), math.sin(phi)])
    np.testing.assert_allclose(hit, target, atol=1e-9)


@pytest.mark.parametrize(
    "angle, wrapped",
    [
        (0.0, 0.0),
        (math.pi, math.pi),
        (-math.pi, math.pi),
        (3 * math.pi, math.pi),
        (1.5 * math.pi, -0.5 * math.pi),
        (-0.25, -0.25),
        (7.0, 7.0 - 2 * math.pi),
    ],
)
def test_wrap_pi(angle: float, wrapped: float) -> None:
    assert wrap_pi(angle) == pytest.approx(wrapped, abs=1e-12)


# --- cells ---------------------------------------------------------------------

POSES = [
    CameraPose(1000.0, 700.0, 150.0, 0.0, 0.0, 0.0),
    CameraPose(1013.3, 707.7, 150.0, 0.5, 0.0, 0.0),
    CameraPose(1000.0, 700.0, 250.0, 1.0, 0.0, 0.0),  # cut by the range circle
    CameraPose(1000.0, 700.0, 150.0, 2.0, -0.7, math.radians(40.0)),
    CameraPose(1000.0, 700.0, 180.0, -2.5, 1.2, math.radians(70.0)),
    CameraPose(1000.0, 700.0, 150.0, 0.0, 0.0, math.radians(85.0)),  # horizon in view
    CameraPose(10.0, 15.0, 150.0, math.radians(45.0), 0.0, math.radians(30.0)),  # at the corner
    CameraPose(-100.0, 760.0, 150.0, 0.0, 0.0, math.radians(50.0)),  # outside, looking in
    CameraPose(2550.0, 1510.0, 150.0, math.radians(45.0), 0.0, math.radians(30.0)),  # looking out
    CameraPose(1000.0, 700.0, 350.0, 0.0, 0.0, 0.0),  # range < h
]


@pytest.mark.parametrize("pose", POSES)
def test_footprint_cells_equal_brute_force(pose: CameraPose) -> None:
    yy, xx = np.meshgrid(GRID.centres_y, GRID.centres_x, indexing="ij")
    every = np.column_stack([xx.ravel(), yy.ravel()])
    brute = np.flatnonzero(seen(every, pose, FOV, RANGE))
    cells = footprint_cells(GRID, pose, FOV, RANGE)
    assert cells.dtype == np.int64
    assert np.array_equal(cells, brute)
    assert np.array_equal(cells, footprint_cells(GRID, pose, FOV, RANGE))  # deterministic


@pytest.mark.parametrize("pose", POSES)
def test_footprint_update_equals_the_literal_transcription(pose: CameraPose) -> None:
    """footprint_cells + bayes_no_detection against a per-cell transcription
    of section 14.2's test (d.a > 0, |d.r|, |d.u| <= t d.a, |d| <= range)."""
    rng = np.random.default_rng(4)
    q = rng.random(GRID.shape)
    rows = q.tolist()
    transcription_footprint_update(rows, GRID, pose, FOV, RANGE, 0.9, 0.05)
    bayes_no_detection(q, footprint_cells(GRID, pose, FOV, RANGE), 0.9, 0.05)
    assert q.tobytes() == np.array(rows).tobytes()
