"""Search guidance (chapter section 14.4.1, eq. 14.6) and tracking guidance.

Search: the heading command is the direction of

    psi_i = w_g v_g + w_UAV v_UAV + w_c v_c + w_m v_m        (14.6)

with four unit-or-zero vectors: ``v_g`` toward the best of five segments
ahead (our reconstruction, PAPER.md section 7), ``v_UAV`` away from UAVs
closer than a comfort range, ``v_c`` keeping the UAV in its search area,
``v_m`` the current heading. Tracking: a standoff orbit from a Lyapunov
guidance vector field (Frew, Lawrence and Morris 2008) around the predicted
centre of the UAV's target group. The physical turn limit
(``speed / min_turn_radius``) is applied by :func:`limit_turn`.

Angles are radians, mathematical (0 = +x, counter-clockwise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from swarm.core import kernels
from swarm.core.grid import Grid

Vec = np.ndarray
SEGMENT_BEARINGS_RAD = np.radians([-72.0, -36.0, 0.0, 36.0, 72.0])
TIE_TOLERANCE = 1e-9


def wrap_angle(a_rad: float) -> float:
    """Wrap to (-pi, pi]."""
    w = math.fmod(a_rad + math.pi, 2.0 * math.pi)
    if w <= 0.0:
        w += 2.0 * math.pi
    return w - math.pi


def limit_turn(heading_rad: float, desired_rad: float, max_rate_rps: float, dt_s: float) -> float:
    """Turn from ``heading_rad`` toward ``desired_rad`` by at most ``max_rate_rps * dt_s``."""
    max_step = max_rate_rps * dt_s
    delta = wrap_angle(desired_rad - heading_rad)
    return wrap_angle(heading_rad + min(max(delta, -max_step), max_step))


def unit(v: Vec) -> Vec:
    """``v / |v|``, or the zero vector when ``v`` is (almost) zero."""
    n = float(np.hypot(v[0], v[1]))
    return v / n if n > 1e-12 else np.zeros(2)


def heading_vector(heading_rad: float) -> Vec:
    return np.array([math.cos(heading_rad), math.sin(heading_rad)])


@dataclass(frozen=True)
class Segments:
    """Sample points of the five segments in the UAV's body frame (x ahead).

    ``points`` has shape (5, M, 2); a point is listed once in one segment.
    """

    points: np.ndarray

    @classmethod
    def build(cls, inner_m: float, outer_m: float, width_rad: float, spacing_m: float) -> "Segments":
        radii = np.arange(inner_m + spacing_m / 2, outer_m, spacing_m)
        mean_r = 0.5 * (inner_m + outer_m)
        n_ang = max(int(math.ceil(width_rad * mean_r / spacing_m)), 1)
        frac = (np.arange(n_ang) + 0.5) / n_ang - 0.5
        segs = []
        for bearing in SEGMENT_BEARINGS_RAD:
            ang = bearing + frac * width_rad
            r, a = np.meshgrid(radii, ang, indexing="ij")
            segs.append(np.stack([r * np.cos(a), r * np.sin(a)], axis=-1).reshape(-1, 2))
        return cls(points=np.stack(segs))


def goal_vector(
    position: Vec,
    heading_rad: float,
    segments: Segments,
    grid: Grid,
    score_map: np.ndarray,
    mask: np.ndarray | None = None,
) -> tuple[Vec, int]:
    """``v_g``: toward the centroid of the segment with the largest mean score.

    ``score_map`` is the probability map, times ``mask`` if given (1 in the
    UAV's search area, 0 outside; multiplied at the sampled cells only, the
    same products as on the whole map); points off the map score 0. Ties (within 1e-9) go to the
    segment nearest the current heading. Returns (vector, segment index).
    """
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    rot = np.array([[c, s], [-s, c]])
    world = segments.points @ rot + position  # (5, M, 2)
    n = world.shape[1]
    sums, xy_sums = np.empty(len(world)), np.empty((len(world), 2))
    kernels.segment_sums(world, score_map, mask, grid.cell_m, grid.size_m[0], grid.size_m[1], sums, xy_sums)
    scores = sums / n  # means as np.mean computes them (a sum, then a division by the count)
    best = float(scores.max())
    candidates = (scores >= best - TIE_TOLERANCE).nonzero()[0]
    pick = int(candidates[np.abs(SEGMENT_BEARINGS_RAD[candidates]).argmin()])
    if best <= 0.0:
        return np.zeros(2), pick
    return unit(xy_sums[pick] / n - position), pick


def repulsion_vector(position: Vec, others: Sequence[Vec] | np.ndarray, comfort_m: float) -> Vec:
    """``v_UAV``: away from the UAVs closer than ``comfort_m``, nearer ones weigh more.

    The distances to every other UAV at once; the near ones' terms then
    summed one by one from zero in the order given (``np.add.accumulate``:
    the bits of a loop), so the sum's bits do not depend on how many are far."""
    if not len(others):
        return np.zeros(2)
    away_all = position - np.asarray(others, dtype=float).reshape(-1, 2)
    d_all = np.hypot(away_all[:, 0], away_all[:, 1])
    near = np.flatnonzero(d_all < comfort_m)
    if not near.size:
        return np.zeros(2)
    d, away = d_all[near], away_all[near]
    apart = d > 1e-9  # else straight +x
    terms = np.empty((near.size + 1, 2))
    terms[0] = 0.0
    terms[1:] = np.where(apart[:, None], away / np.where(apart, d, 1.0)[:, None], np.array([1.0, 0.0]))  # unit()
    terms[1:] *= (1.0 - d / comfort_m)[:, None]
    return unit(np.add.accumulate(terms, axis=0)[-1])  # summed one by one from zero, in order


def containment_vector(
    position: Vec,
    distance_inside: Callable[[float, float], float],
    nearest_point: Callable[[float, float], tuple[float, float]],
    comfort_m: float,
) -> Vec:
    """``v_c``: back to the area when outside, inward within ``comfort_m`` of its edge."""
    x, y = float(position[0]), float(position[1])
    depth = distance_inside(x, y)
    if depth < 0.0:
        return unit(np.asarray(nearest_point(x, y)) - position)
    if depth >= comfort_m:
        return np.zeros(2)
    h = 1.0  # central difference of the signed distance: the inward normal
    grad = np.array(
        [
            distance_inside(x + h, y) - distance_inside(x - h, y),
            distance_inside(x, y + h) - distance_inside(x, y - h),
        ]
    )
    return unit(grad)


def search_heading(
    weights: Sequence[float], v_g: Vec, v_uav: Vec, v_c: Vec, heading_rad: float
) -> float:
    """The direction of eq. 14.6's weighted sum; the current heading if it vanishes."""
    w_g, w_uav, w_c, w_m = weights
    psi = w_g * v_g + w_uav * v_uav + w_c * v_c + w_m * heading_vector(heading_rad)  # (14.6)
    if float(np.hypot(psi[0], psi[1])) < 1e-12:
        return heading_rad
    return math.atan2(psi[1], psi[0])


def orbit_radius_m(
    min_turn_radius_m: float, target_speed_mps: float, uav_speed_mps: float, max_radius_m: float
) -> float:
    """Standoff radius ``1.25 R_min (1 + v_t / V)^2`` (PAPER.md section 8),
    capped at ``max_radius_m`` so the camera still reaches the centre."""
    wanted = 1.25 * min_turn_radius_m * (1.0 + target_speed_mps / uav_speed_mps) ** 2
    return float(min(max(wanted, 1.25 * min_turn_radius_m), max_radius_m))


def orbit_heading(position: Vec, centre: Vec, centre_velocity: Vec, radius_m: float, speed_mps: float) -> float:
    """Lyapunov guidance vector field for a counter-clockwise standoff orbit.

    For r = position - centre, rho = |r|, r_d the radius:
    v = -V / (rho (rho^2 + r_d^2)) [x (rho^2 - r_d^2) + y 2 rho r_d,
                                    y (rho^2 - r_d^2) - x 2 rho r_d]
    plus the centre's velocity (a moving orbit).
    """
    rx, ry = float(position[0] - centre[0]), float(position[1] - centre[1])
    rho = math.hypot(rx, ry)
    if rho < 1e-6:
        return 0.0
    k = -speed_mps / (rho * (rho * rho + radius_m * radius_m))
    d2 = rho * rho - radius_m * radius_m
    vx = k * (rx * d2 + ry * 2.0 * rho * radius_m) + float(centre_velocity[0])
    vy = k * (ry * d2 - rx * 2.0 * rho * radius_m) + float(centre_velocity[1])
    return math.atan2(vy, vx)
