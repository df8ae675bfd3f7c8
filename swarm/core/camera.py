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

import numpy as np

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


def _seen_dxdy(
    dx: np.ndarray, dy: np.ndarray, pose: CameraPose, fov_rad: float, range_m: float
) -> np.ndarray:
    """The seen test on offsets from the camera (any broadcastable shapes)."""
    a, u, r = _axes(pose)
    t = math.tan(0.5 * fov_rad)
    h = pose.h_m
    da = a[0] * dx + a[1] * dy - a[2] * h
    du = u[0] * dx + u[1] * dy - u[2] * h
    dr = r[0] * dx + r[1] * dy
    lim = t * da
    ok = (da > 0.0) & (np.abs(dr) <= lim) & (np.abs(du) <= lim)
    return ok & (dx * dx + dy * dy + h * h <= range_m * range_m)


def seen(
    points_xy: np.ndarray, pose: CameraPose, fov_rad: float, range_m: float
) -> np.ndarray:
    """(N, 2) ground points -> (N,) bool, True where the camera sees them."""
    p = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    return _seen_dxdy(p[:, 0] - pose.x_m, p[:, 1] - pose.y_m, pose, fov_rad, range_m)


def footprint_cells(
    grid: Grid, pose: CameraPose, fov_rad: float, range_m: float
) -> np.ndarray:
    """Sorted int64 flat indices of the cells whose centre is seen.

    Only the cells of ``grid.window`` around the camera's ground point, with
    the ground radius, are evaluated."""
    radius = ground_radius_m(pose.h_m, range_m)
    if radius <= 0.0:
        return np.empty(0, dtype=np.int64)
    sy, sx = grid.window((pose.x_m, pose.y_m), radius)
    dx = grid.centres_x[sx] - pose.x_m
    dy = grid.centres_y[sy] - pose.y_m
    ok = _seen_dxdy(dx[None, :], dy[:, None], pose, fov_rad, range_m)
    iy, ix = np.nonzero(ok)
    return (iy + sy.start).astype(np.int64) * grid.nx + (ix + sx.start)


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
    """The four pyramid faces as ground half-planes in camera-relative
    coordinates; None when a face excludes the whole ground."""
    a, u, r = _axes(pose)
    t = math.tan(0.5 * fov_rad)
    lines: list[Line] = []
    for v in (r, u):
        for s in (1.0, -1.0):
            w = [t * a[k] - s * v[k] for k in range(3)]  # t d.a -+ d.v >= 0
            A, B, C = w[0], w[1], -w[2] * pose.h_m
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
    return np.asarray(hull) + np.array([pose.x_m, pose.y_m])
