"""Pan-tilt camera footprint on flat ground (chapter section 14.2, Fig. 14.3).

Angles are mathematical, in radians: 0 = +x, counter-clockwise positive.
The camera is at ``(x, y, h)``, ``h > 0``, above the ground ``z = 0``. The
camera's world azimuth is ``phi = heading + pan``; the tilt ``tau`` is the
optical axis' angle from nadir, leaning toward ``phi``. With
``t = tan(fov / 2)`` and ``d = p - camera``, a ground point ``p`` is seen iff

    d.a > 0,  |d.r| <= t d.a,  |d.u| <= t d.a,  |d| <= range

with the optical axis ``a = (sin tau cos phi, sin tau sin phi, -cos tau)``,
image up ``u = (cos tau cos phi, cos tau sin phi, sin tau)`` and image right
``r = (sin phi, -cos phi, 0)``. Each pyramid condition is a half-plane on the
ground, so the seen region is convex: a quadrilateral (or an unbounded
region, when the view reaches the horizon) cut by the range disc of radius
``sqrt(range^2 - h^2)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np

from . import kernels
from .grid import Grid

_EPS_M = 1e-6  # slack, in metres, when testing candidate polygon vertices


@dataclass(frozen=True)
class CameraPose:
    x_m: float
    y_m: float
    h_m: float
    heading_rad: float
    pan_rad: float
    tilt_rad: float


def ground_radius_m(h_m: float, range_m: float) -> float:
    """Radius on the ground of the sensing range (0 if range <= h)."""
    return math.sqrt(range_m * range_m - h_m * h_m) if range_m > h_m else 0.0


def _axes(pose: CameraPose) -> tuple[tuple[float, float, float], ...]:
    """(a, u, r): optical axis, image up, image right (section 14.2)."""
    phi = pose.heading_rad + pose.pan_rad
    cp, sp = math.cos(phi), math.sin(phi)
    ct, st = math.cos(pose.tilt_rad), math.sin(pose.tilt_rad)
    return (st * cp, st * sp, -ct), (ct * cp, ct * sp, st), (sp, -cp, 0.0)


def _faces(pose: CameraPose, fov_rad: float) -> list[tuple[float, float, float]]:
    """The pyramid's four faces as ground half-planes ``A dx + B dy + C >= 0``
    in offsets from the camera, as (A, B, C).

    ``|d.v| <= t d.a`` for v in (r, u) is ``(t a -+ v).d >= 0`` twice; with
    ``d = (dx, dy, -h)`` that is linear in (dx, dy). These four imply
    ``d.a >= 0``, and ``d.a = 0`` would need ``d = 0``, so ``d.a > 0`` holds."""
    a, u, r = _axes(pose)
    t, h = math.tan(0.5 * fov_rad), pose.h_m
    faces = []
    for v in (r, u):
        for sgn in (1.0, -1.0):
            faces.append((t * a[0] - sgn * v[0], t * a[1] - sgn * v[1], -(t * a[2] - sgn * v[2]) * h))
    return faces


def _coefficients(pose: CameraPose, fov_rad: float, range_m: float) -> np.ndarray:
    """(3, 5, 1): per condition of ``L(dx) <= R(dy)`` (see ``kernels.footprint_terms``), the factor
    of dx in L, the factor of dy in R and the constant in R."""
    g2 = range_m * range_m - pose.h_m * pose.h_m  # ground radius squared
    (a0, b0, c0), (a1, b1, c1), (a2, b2, c2), (a3, b3, c3) = _faces(pose, fov_rad)
    flat = [-a0, -a1, -a2, -a3, 1.0, b0, b1, b2, b3, -1.0, c0, c1, c2, c3, g2]
    return np.array(flat).reshape(3, 5, 1)


def seen(
    points_xy: np.ndarray, pose: CameraPose, fov_rad: float, range_m: float
) -> np.ndarray:
    """(N, 2) ground points -> (N,) bool, True where the camera sees them
    (inside the view pyramid and within ``range_m`` of the camera)."""
    p = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    coef = _coefficients(pose, fov_rad, range_m)
    lhs, rhs = kernels.footprint_terms(coef, p[:, 0] - pose.x_m, p[:, 1] - pose.y_m)
    return cast(np.ndarray, np.logical_and.reduce(lhs <= rhs, axis=0))


def footprint_cells(
    grid: Grid, pose: CameraPose, fov_rad: float, range_m: float
) -> np.ndarray:
    """Sorted int64 flat indices of the cells whose centre is seen.

    Only the cells of ``grid.window`` around the camera's ground point, with
    the ground radius, are evaluated, in one compiled pass
    (``kernels.footprint_window``: the same float operations as ``seen``);
    where the extension is built, window, coefficients and pass are one call
    (``kernels.footprint_cells_compiled``, the same bits)."""
    radius = ground_radius_m(pose.h_m, range_m)
    if radius <= 0.0:
        return np.empty(0, dtype=np.int64)
    if kernels.footprint_cells_compiled is not None:  # the below in one call (an agent computes one per peer a step)
        pose6 = (pose.x_m, pose.y_m, pose.h_m, pose.heading_rad, pose.pan_rad, pose.tilt_rad)
        return kernels.footprint_cells_compiled(pose6, fov_rad, range_m, radius, grid.cell_m, grid.centres_x, grid.centres_y)
    sy, sx = grid.window((pose.x_m, pose.y_m), radius)
    coef = _coefficients(pose, fov_rad, range_m)
    dx, dy = grid.centres_x[sx] - pose.x_m, grid.centres_y[sy] - pose.y_m
    return kernels.footprint_indices(coef, dx, dy, sy.start * grid.nx + sx.start, grid.nx)


def look_angles(
    pose_xy_h: tuple[float, float, float], heading_rad: float, target_xy: tuple[float, float]
) -> tuple[float, float]:
    """(pan relative to the heading in (-pi, pi], tilt from nadir) that put the
    optical axis on a ground point. Straight below: pan 0, tilt 0."""
    x, y, h = pose_xy_h
    dx, dy = target_xy[0] - x, target_xy[1] - y
    dist = math.hypot(dx, dy)
    if dist == 0.0:
        return 0.0, 0.0
    return wrap_pi(math.atan2(dy, dx) - heading_rad), math.atan2(dist, h)


def wrap_pi(angle_rad: float) -> float:
    """An angle wrapped into (-pi, pi]."""
    w = math.fmod(angle_rad + math.pi, 2.0 * math.pi)
    w = w + 2.0 * math.pi if w < 0.0 else w
    return math.pi if w == 0.0 else w - math.pi


# --- footprint polygon -------------------------------------------------------

Line = tuple[float, float, float]  # A dx + B dy + C >= 0, (A, B) a unit normal


def _half_planes(pose: CameraPose, fov_rad: float) -> list[Line] | None:
    """The pyramid's faces as normalised ground half-planes in
    camera-relative coordinates; None when a face excludes the whole ground."""
    lines: list[Line] = []
    for A, B, C in _faces(pose, fov_rad):
        n = math.hypot(A, B)
        if n < 1e-12:
            if C < 0.0:
                return None
            continue
        lines.append((A / n, B / n, C / n))
    return lines


def _inside(p: tuple[float, float], lines: list[Line], radius: float) -> bool:
    if math.hypot(p[0], p[1]) > radius + _EPS_M:
        return False
    return all(A * p[0] + B * p[1] + C >= -_EPS_M for A, B, C in lines)


def _line_line(l1: Line, l2: Line) -> list[tuple[float, float]]:
    det = l1[0] * l2[1] - l1[1] * l2[0]
    if abs(det) < 1e-12:
        return []
    x = (-l1[2] * l2[1] + l2[2] * l1[1]) / det
    y = (-l1[0] * l2[2] + l2[0] * l1[2]) / det
    return [(x, y)]


def _line_circle(line: Line, radius: float) -> list[tuple[float, float]]:
    A, B, C = line
    # the foot of the perpendicular from the origin is -C (A, B)
    half2 = radius * radius - C * C
    if half2 < 0.0:
        return []
    s = math.sqrt(half2)
    fx, fy = -C * A, -C * B
    return [(fx - s * B, fy + s * A), (fx + s * B, fy - s * A)]


def _candidates(lines: list[Line], radius: float, samples: int) -> list[tuple[float, float]]:
    """Vertices of the region (line/line and line/circle crossings) and
    samples of the range circle, before filtering."""
    pts: list[tuple[float, float]] = []
    for i, li in enumerate(lines):
        pts += _line_circle(li, radius)
        for lj in lines[i + 1 :]:
            pts += _line_line(li, lj)
    for k in range(samples):
        ang = 2.0 * math.pi * k / samples
        pts.append((radius * math.cos(ang), radius * math.sin(ang)))
    return pts


def _cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def convex_hull(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Monotone-chain convex hull, counter-clockwise, collinear points dropped."""
    pts = sorted(set(points))
    if len(pts) < 3:
        return pts

    def chain(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2 and _cross(out[-2], out[-1], p) <= 0.0:
                out.pop()
            out.append(p)
        return out

    lower, upper = chain(pts), chain(pts[::-1])
    return lower[:-1] + upper[:-1]


def footprint_polygon(
    pose: CameraPose, fov_rad: float, range_m: float, samples: int = 48
) -> np.ndarray:
    """(M, 2) counter-clockwise vertices of the seen ground region; (0, 2)
    when nothing is seen. Corners and edge/circle crossings are exact; arcs
    of the range circle are sampled ``samples`` times per full turn."""
    radius = ground_radius_m(pose.h_m, range_m)
    lines = _half_planes(pose, fov_rad)
    if radius <= 0.0 or lines is None:
        return np.empty((0, 2))
    kept = [p for p in _candidates(lines, radius, samples) if _inside(p, lines, radius)]
    hull = convex_hull(kept)
    if len(hull) < 3:
        return np.empty((0, 2))
    return cast(np.ndarray, np.asarray(hull) + np.array([pose.x_m, pose.y_m]))
